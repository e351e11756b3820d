#include "skystitch/offline/scene_frames.h"

#include <algorithm>
#include <cmath>

#include <spdlog/spdlog.h>

#include "skystitch/util/statistics.h"
#include "skystitch/util/timer.h"

namespace skystitch {

OptionProblems SceneFramesOptions::check() const {
  return OptionProblems()
      .nested("uav", uav.check())
      .at_least("telemetry_hold_s", telemetry_hold_s, 0.0)
      .at_least("sync_tolerance_ms", sync_tolerance_ms, 0.0)
      .at_least("max_frames", max_frames, int64_t{0});
}

Result<std::unique_ptr<SceneFrames>> SceneFrames::open(const RecordedScene& scene, const SceneFramesOptions& o,
                                                      ThreadPool* pool) {
  if (Status s = o.check().status("scene frames"); !s) return s;
  std::unique_ptr<SceneFrames> f(new SceneFrames(scene, pool));
  UavNodeOptions node = o.uav;
  for (const RecordedUav& u : scene.uavs()) {
    auto reader = UavRecordingReader::open(u);
    if (!reader.ok()) return reader.status();
    node.lens = u.calibration.intrinsics;  // a distorting lens is corrected on the node
    f->uavs_.push_back(Uav{std::move(*reader), UavNode(node), FramePacket{}});
  }
  // One instant per nominal period, from the median first capture time to the median last.
  f->period_us_ = static_cast<int64_t>(std::llround(1e6 / scene.fps()));
  std::vector<double> firsts, lasts;
  for (const RecordedUav& u : scene.uavs()) {
    firsts.push_back(static_cast<double>(u.telemetry.front().t_us));
    lasts.push_back(static_cast<double>(u.telemetry.back().t_us));
  }
  f->t_first_ = static_cast<int64_t>(median(firsts));
  const int64_t t_last = static_cast<int64_t>(median(lasts));
  f->instants_ = std::max<int64_t>(1, (t_last - f->t_first_ + f->period_us_ / 2) / f->period_us_ + 1);
  if (o.max_frames > 0) f->instants_ = std::min(f->instants_, o.max_frames);
  f->hold_us_ = static_cast<int64_t>(o.telemetry_hold_s * 1e6);
  f->tolerance_us_ =
      o.sync_tolerance_ms > 0 ? static_cast<int64_t>(o.sync_tolerance_ms * 1000.0) : f->period_us_ / 2;
  return f;
}

bool SceneFrames::read_uav(size_t s, int64_t t) {
  Uav& u = uavs_[s];
  RecordedFrame f;
  if (u.reader->frame_at(t, tolerance_us_, hold_us_, &f) != UavRecordingReader::At::kFrame) return false;
  try {
    u.packet = u.node.process(f.frame, f.image, f.telemetry);
  } catch (const std::exception& e) {
    spdlog::error("{}: frame {}: feature extraction failed ({}); the frame is skipped", u.reader->uav().id, f.frame,
                  e.what());
    return false;
  }
  u.packet.telemetry_held = f.telemetry_held;
  return true;
}

bool SceneFrames::next(FrameSet* set, double* work_ms) {
  if (next_ >= instants_) return false;
  const int64_t t = t_first_ + next_ * period_us_;
  std::vector<char> present(uavs_.size(), 0);
  {
    ScopedTimer timer(work_ms);
    parallel_for(pool_, uavs_.size(), [&](size_t s) { present[s] = read_uav(s, t); });
  }
  std::vector<const FramePacket*> current(uavs_.size(), nullptr), last(uavs_.size(), nullptr);
  for (size_t s = 0; s < uavs_.size(); ++s) {
    if (present[s]) {
      current[s] = &uavs_[s].packet;
      ++source_frames_;
    } else if (uavs_[s].packet.frame >= 0) {
      last[s] = &uavs_[s].packet;  // its last frame, for extrapolation
    }
    log_gaps(s, present[s], t);
  }
  *set = make_frame_set(t, next_, std::move(current), last);
  ++next_;
  return true;
}

// What the recording lacks, once per UAV and kind.
void SceneFrames::log_gaps(size_t s, bool present, int64_t t) {
  Uav& u = uavs_[s];
  const UavRecordingReader& r = *u.reader;
  const RecordedUav& uav = r.uav();
  if (r.damaged_frames() > 0 && !u.warned_damaged) {
    spdlog::warn("{}: {}: corrupt video data; frames decoded with concealed errors are skipped until the next key "
                 "frame (counted in the summary)",
                 uav.id, uav.video_path);
    u.warned_damaged = true;
  }
  if (present) {
    if (u.packet.telemetry_held && !u.warned_hold) {
      spdlog::warn("{}: {} row {}: telemetry not finite; holding the row of {:.0f} ms before (logged once)", uav.id,
                   uav.telemetry_path, r.row() + 2, r.held_age_ms());
      u.warned_hold = true;
    }
    if (!u.packet.telemetry.is_finite() && !u.warned_unusable) {
      spdlog::warn("{}: {} row {}: telemetry not finite and no recent good row: frame placed by its pairs only, or "
                   "skipped (logged once)",
                   uav.id, uav.telemetry_path, r.row() + 2);
      u.warned_unusable = true;
    }
  } else if (r.ended() && !u.warned_short && r.frames_decoded() < static_cast<int64_t>(uav.telemetry.size())) {
    spdlog::warn("{}: {} ended after {} frames but its telemetry has {} rows: later frames are missing", uav.id,
                 uav.video_path, r.frames_decoded(), uav.telemetry.size());
    u.warned_short = true;
  } else if (!r.ended() && !u.warned_short && t > uav.telemetry.back().t_us + period_us_ / 2) {
    spdlog::warn("{}: {} has {} rows; video frames after frame {} have no capture time and are skipped", uav.id,
                 uav.telemetry_path, uav.telemetry.size(), uav.telemetry.back().frame);
    u.warned_short = true;
  }
}

std::vector<int64_t> SceneFrames::damaged_frames() const {
  std::vector<int64_t> out;
  for (const Uav& u : uavs_) out.push_back(u.reader->damaged_frames());
  return out;
}

}  // namespace skystitch
