// The measurements of `skystitch bench` (exe/bench_command.h), each on frames decoded once: the UAV
// side, the ground station for a set of sources, OpenCV's cv::Stitcher on the same frames, and a
// soak of the largest size. Not a public interface.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "skystitch/compose/canvas.h"
#include "skystitch/io/recorded_scene.h"
#include "skystitch/station/ground_station.h"
#include "skystitch/station/uav_node.h"
#include "skystitch/util/thread_pool.h"

namespace skystitch::bench {

// One UAV's first frames, as its node sends them.
struct Source {
  const RecordedUav* uav = nullptr;
  std::vector<TelemetrySample> telemetry;  // the rows of those frames
  std::vector<FramePacket> packets;        // one per decoded frame
  double east_m = 0.0;                     // of its first frame, for ordering a formation west to east
};

// Decodes `frames` frames with usable telemetry of every UAV; *decode_ms receives each frame's
// decoding time. Errors name the UAV and what it lacks.
Result<std::vector<Source>> load_sources(const RecordedScene& scene, int frames, std::vector<double>* decode_ms);

// The UAV side on one core: features and flow of every frame as on board (the packets are replaced
// by what the nodes send), and features alone on the first UAV.
struct UavTimes {
  std::vector<double> uav_ms, features_ms;
};
UavTimes run_uav_side(const UavNodeOptions& options, std::vector<Source>* sources);

struct GroundRun {
  int n = 0;
  std::vector<double> set_ms;                        // estimate + compose, per frame set of every rep
  std::map<std::string, std::vector<double>> stage;  // per stage, per frame set
  std::vector<double> pairs, accepted;
  double peak_mb = 0.0;
  Canvas canvas;
};
Result<GroundRun> run_ground(const RecordedScene& scene, const std::vector<const Source*>& chosen,
                             const GroundStationOptions& options, const CanvasOptions& canvas, int frames, int reps,
                             ThreadPool* pool);

struct OpenCvRun {
  std::vector<double> full_ms, compose_ms;
  std::string full_status = "ok", compose_status = "ok";
};
OpenCvRun run_opencv(const std::vector<const Source*>& chosen, int frames, int reps);

// The largest size over and over for `seconds`, memory sampled every minute.
struct Soak {
  int sources = 0;
  double seconds = 0, median_ms = 0;
  int64_t frame_sets = 0;
  std::vector<double> rss_mb;
};
Soak run_soak(const RecordedScene& scene, const std::vector<const Source*>& chosen, const GroundRun& run,
              const GroundStationOptions& options, int frames, double seconds, ThreadPool* pool);

// The process's resident memory, from /proc/self/status: "VmRSS" now, "VmHWM" its peak since the
// last reset_peak_memory(). MB; 0 where /proc is not there.
double memory_mb(const char* key);
void reset_peak_memory();

}  // namespace skystitch::bench
