// A recorded scene as a source of frame sets, the way its UAVs would have sent them: one output
// instant per nominal frame period from the median first capture time to the median last (UAV
// clocks differ by milliseconds; the median keeps every source within half a period); per instant
// and UAV the frame whose capture time is nearest, run through that UAV's on-board step (features
// and flow: one UavNode per UAV, as in the air), with telemetry held over NaN rows. What the
// recording lacks (damaged frames, rows without a finite fix, a video or telemetry that ends early)
// is logged once per UAV and counted.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "skystitch/io/recorded_scene.h"
#include "skystitch/station/frame_packet.h"
#include "skystitch/station/uav_node.h"
#include "skystitch/util/options.h"
#include "skystitch/util/thread_pool.h"

namespace skystitch {

struct SceneFramesOptions {
  UavNodeOptions uav;
  double telemetry_hold_s = 1.0;   // a NaN telemetry row reuses the last good one up to this old
  double sync_tolerance_ms = 0.0;  // a frame belongs to an instant when its capture time is this close
                                   //   (0: half the frame period); later or earlier ones count as missing there
  int64_t max_frames = 0;          // instants, 0: all
  OptionProblems check() const;
};

class SceneFrames {
 public:
  // Opens every UAV's video (each checked against its calibration). `pool` decodes the UAVs in
  // parallel; the scene must outlive this.
  static Result<std::unique_ptr<SceneFrames>> open(const RecordedScene& scene, const SceneFramesOptions& options,
                                                   ThreadPool* pool);

  int64_t instants() const { return instants_; }
  int64_t period_us() const { return period_us_; }
  int64_t tolerance_us() const { return tolerance_us_; }
  // The next instant's frame set; its packets stay valid until the next call. *work_ms receives the
  // time decoding and the on-board step took. False after the last instant.
  bool next(FrameSet* set, double* work_ms);
  // Source frames present in the frame sets so far.
  int64_t source_frames() const { return source_frames_; }
  // Per UAV: frames skipped because the decoder concealed errors in them.
  std::vector<int64_t> damaged_frames() const;

 private:
  struct Uav {
    std::unique_ptr<UavRecordingReader> reader;
    UavNode node;
    FramePacket packet;  // the last frame it sent (what an extrapolated source shows)
    bool warned_hold = false, warned_unusable = false, warned_short = false, warned_damaged = false;
  };
  SceneFrames(const RecordedScene& scene, ThreadPool* pool) : scene_(scene), pool_(pool) {}
  bool read_uav(size_t s, int64_t t);
  void log_gaps(size_t s, bool present, int64_t t);

  const RecordedScene& scene_;
  ThreadPool* pool_;
  std::vector<Uav> uavs_;
  int64_t instants_ = 0, next_ = 0;
  int64_t t_first_ = 0, period_us_ = 0, tolerance_us_ = 0, hold_us_ = 0;
  int64_t source_frames_ = 0;
};

}  // namespace skystitch
