#include "skystitch/exe/bench_runs.h"

#include <cmath>
#include <fstream>

#include <opencv2/core/utility.hpp>
#include <opencv2/stitching.hpp>
#include <spdlog/spdlog.h>

#include "skystitch/station/stitch_run.h"
#include "skystitch/util/statistics.h"
#include "skystitch/util/timer.h"

namespace skystitch::bench {

double memory_mb(const char* key) {
  std::ifstream f("/proc/self/status");
  std::string line;
  const std::string k = std::string(key) + ":";
  while (std::getline(f, line)) {
    if (line.rfind(k, 0) == 0) return std::atof(line.c_str() + k.size()) / 1024.0;
  }
  return 0.0;
}

void reset_peak_memory() {
  std::ofstream f("/proc/self/clear_refs");
  f << "5";  // resets VmHWM to the current RSS (Linux >= 4.0)
}

namespace {

const char* stitcher_status(cv::Stitcher::Status s) {
  switch (s) {
    case cv::Stitcher::OK: return "ok";
    case cv::Stitcher::ERR_NEED_MORE_IMGS: return "need more images";
    case cv::Stitcher::ERR_HOMOGRAPHY_EST_FAIL: return "homography estimation failed";
    case cv::Stitcher::ERR_CAMERA_PARAMS_ADJUST_FAIL: return "camera parameter adjustment failed";
  }
  return "failed";
}

std::vector<SourceSetup> setups_of(const std::vector<const Source*>& chosen) {
  std::vector<SourceSetup> out;
  for (const Source* s : chosen) out.push_back({s->uav->id, s->uav->calibration});
  return out;
}

// Frame set `index` of the bench: each chosen source's k-th packet, at their median capture time.
FrameSet frame_set_at(const std::vector<const Source*>& chosen, int k, int64_t index) {
  std::vector<const FramePacket*> packets;
  std::vector<double> times;
  for (const Source* s : chosen) {
    packets.push_back(&s->packets[k]);
    times.push_back(static_cast<double>(s->packets[k].t_us));
  }
  return make_frame_set(static_cast<int64_t>(median(times)), index, std::move(packets), {});
}

}  // namespace

Result<std::vector<Source>> load_sources(const RecordedScene& scene, int frames, std::vector<double>* decode_ms) {
  const LocalEnu enu(scene.info().reference);
  std::vector<Source> sources(scene.uavs().size());
  for (size_t s = 0; s < sources.size(); ++s) {
    Source& src = sources[s];
    src.uav = &scene.uavs()[s];
    auto reader = UavRecordingReader::open(*src.uav);
    if (!reader.ok()) return reader.status();
    RecordedFrame f;
    for (Stopwatch w; static_cast<int>(src.packets.size()) < frames && (*reader)->next(&f); w.restart()) {
      decode_ms->push_back(w.elapsed_ms());
      FramePacket p;
      p.frame = f.frame;
      p.image = f.image;
      p.telemetry = f.telemetry;
      src.packets.push_back(std::move(p));
      src.telemetry.push_back(f.telemetry);
    }
    if (static_cast<int>(src.packets.size()) < frames)
      return Status::error(src.uav->id + ": only " + std::to_string(src.packets.size()) +
                           " frames with telemetry, --frames " + std::to_string(frames) + " wanted");
    CameraPose pose;
    if (telemetry_pose(enu, src.uav->calibration, src.telemetry.front(), &pose)) src.east_m = pose.position.x();
  }
  return sources;
}

UavTimes run_uav_side(const UavNodeOptions& options, std::vector<Source>* sources) {
  UavNodeOptions uav_options = options;
  uav_options.compute_flow = true;
  UavTimes t;
  const int cv_threads = cv::getNumThreads();
  cv::setNumThreads(1);  // one core per UAV
  for (Source& src : *sources) {
    UavNode node(uav_options);
    for (FramePacket& p : src.packets) {
      Stopwatch w;
      FramePacket sent = node.process(p.frame, p.image, p.telemetry);
      t.uav_ms.push_back(w.elapsed_ms());
      p = std::move(sent);
    }
  }
  UavNodeOptions features_only = uav_options;
  features_only.compute_flow = false;
  UavNode node(features_only);
  for (const FramePacket& p : sources->front().packets) {
    Stopwatch w;
    (void)node.process(p.frame, p.image, p.telemetry);
    t.features_ms.push_back(w.elapsed_ms());
  }
  cv::setNumThreads(cv_threads);
  return t;
}

Result<GroundRun> run_ground(const RecordedScene& scene, const std::vector<const Source*>& chosen,
                             const GroundStationOptions& options, const CanvasOptions& canvas_options, int frames,
                             int reps, ThreadPool* pool) {
  const std::vector<SourceSetup> setups = setups_of(chosen);
  std::vector<std::vector<TelemetrySample>> telemetry;
  for (const Source* s : chosen) telemetry.push_back(s->telemetry);
  auto canvas = telemetry_canvas(LocalEnu(scene.info().reference), setups, telemetry, canvas_options);
  if (!canvas.ok()) return canvas.status();
  const GroundStation station(setups, scene.info().reference, *canvas, options, pool);
  GroundRun run;
  run.n = static_cast<int>(chosen.size());
  run.canvas = *canvas;
  spdlog::info("bench: ground station, {} sources, {}x{} canvas, {} x {} frame sets", run.n, canvas->width,
               canvas->height, reps, frames);
  reset_peak_memory();
  for (int rep = 0; rep < reps; ++rep) {
    FrameSetStitcher stitcher(station);  // the temporal state each run starts from
    for (int k = 0; k < frames; ++k) {
      const FrameSet set = frame_set_at(chosen, k, k);
      FrameAlignment alignment;
      Stopwatch w;
      const cv::Mat pano = stitcher.stitch(set, &alignment);
      run.set_ms.push_back(w.elapsed_ms());
      for (const auto& [stage, ms] : alignment.timings_ms) run.stage[stage].push_back(ms);
      int accepted = 0;
      for (const PairResult& p : alignment.pairs) accepted += p.accepted;
      run.pairs.push_back(static_cast<double>(alignment.pairs.size()));
      run.accepted.push_back(accepted);
    }
  }
  run.peak_mb = memory_mb("VmHWM");
  return run;
}

OpenCvRun run_opencv(const std::vector<const Source*>& chosen, int frames, int reps) {
  OpenCvRun r;
  // cv::Stitcher parallelises inside OpenCV: give it every core, as our pool has.
  struct AllThreads {
    int saved = cv::getNumThreads();
    AllThreads() { cv::setNumThreads(cv::getNumberOfCPUs()); }
    ~AllThreads() { cv::setNumThreads(saved); }
  } all_threads;
  auto images_of = [&](int k) {
    std::vector<cv::Mat> images;
    for (const Source* s : chosen) images.push_back(s->packets[k].image);
    return images;
  };
  cv::Ptr<cv::Stitcher> stitcher = cv::Stitcher::create(cv::Stitcher::SCANS);
  cv::Mat pano;
  for (int k = 0; k < reps; ++k) {
    Stopwatch w;
    const cv::Stitcher::Status st = stitcher->stitch(images_of(k % frames), pano);
    if (st != cv::Stitcher::OK) {
      r.full_status = stitcher_status(st);
      break;
    }
    r.full_ms.push_back(w.elapsed_ms());
  }
  // Compose-only: transforms estimated once, then only composePanorama per frame set.
  stitcher = cv::Stitcher::create(cv::Stitcher::SCANS);
  const cv::Stitcher::Status st = stitcher->estimateTransform(images_of(0));
  if (st != cv::Stitcher::OK) {
    r.compose_status = stitcher_status(st);
    return r;
  }
  for (int k = 0; k < reps; ++k) {
    Stopwatch w;
    const cv::Stitcher::Status c = stitcher->composePanorama(images_of((k + 1) % frames), pano);
    if (c != cv::Stitcher::OK) {
      r.compose_status = stitcher_status(c);
      break;
    }
    r.compose_ms.push_back(w.elapsed_ms());
  }
  return r;
}

Soak run_soak(const RecordedScene& scene, const std::vector<const Source*>& chosen, const GroundRun& run,
              const GroundStationOptions& options, int frames, double seconds, ThreadPool* pool) {
  const GroundStation station(setups_of(chosen), scene.info().reference, run.canvas, options, pool);
  spdlog::info("bench: soak, {} sources for {:.0f} s", run.n, seconds);
  FrameSetStitcher stitcher(station);
  Soak soak;
  soak.sources = run.n;
  Stopwatch total;
  double next_sample = 0;
  std::vector<double> ms;
  while (total.elapsed_s() < seconds) {
    const int k = static_cast<int>(soak.frame_sets % frames);
    if (k == 0) stitcher.reset();  // the recording starts over
    const FrameSet set = frame_set_at(chosen, k, soak.frame_sets);
    FrameAlignment alignment;
    Stopwatch w;
    (void)stitcher.stitch(set, &alignment);
    ms.push_back(w.elapsed_ms());
    ++soak.frame_sets;
    if (total.elapsed_s() >= next_sample) {
      soak.rss_mb.push_back(memory_mb("VmRSS"));
      spdlog::info("bench:   soak {:.0f} s: {} frame sets, RSS {:.1f} MB", total.elapsed_s(), soak.frame_sets,
                   soak.rss_mb.back());
      next_sample += 60.0;
    }
  }
  soak.rss_mb.push_back(memory_mb("VmRSS"));
  soak.seconds = total.elapsed_s();
  soak.median_ms = ms.empty() ? 0.0 : median(ms);
  return soak;
}

}  // namespace skystitch::bench
