#include "skystitch/exe/bench_command.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <numeric>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/stitching.hpp>
#include <spdlog/spdlog.h>

#include "skystitch/io/scene.h"
#include "skystitch/io/video.h"
#include "skystitch/util/statistics.h"
#include "skystitch/util/timer.h"

namespace skystitch {

namespace {

// The process's resident memory, from /proc/self/status: "VmRSS" now, "VmHWM" its peak since the
// last reset_peak_memory(). MB; 0 where /proc is not there.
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

struct Source {
  SceneUav uav;
  CameraCalibration calibration;
  std::vector<TelemetrySample> telemetry;
  std::vector<FramePacket> packets;  // one per decoded frame, as its UAV sends it
  double east_m = 0.0;
};

struct GroundRun {
  int n = 0;
  std::vector<double> set_ms;                        // estimate + compose, per frame set of every rep
  std::map<std::string, std::vector<double>> stage;  // per stage, per frame set
  std::vector<double> pairs, accepted;
  double peak_mb = 0.0;
  Canvas canvas;
};

struct OpenCvRun {
  std::vector<double> full_ms, compose_ms;
  std::string full_status = "ok", compose_status = "ok";
};

const char* stitcher_status(cv::Stitcher::Status s) {
  switch (s) {
    case cv::Stitcher::OK: return "ok";
    case cv::Stitcher::ERR_NEED_MORE_IMGS: return "need more images";
    case cv::Stitcher::ERR_HOMOGRAPHY_EST_FAIL: return "homography estimation failed";
    case cv::Stitcher::ERR_CAMERA_PARAMS_ADJUST_FAIL: return "camera parameter adjustment failed";
  }
  return "failed";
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

std::vector<int> parse_sizes(const std::string& text) {
  std::vector<int> out;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    try {
      size_t used = 0;
      const int v = std::stoi(item, &used);
      if (used != item.size() || v < 1) return {};
      out.push_back(v);
    } catch (const std::exception&) {
      return {};
    }
  }
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

std::vector<SourceSetup> setups_of(const std::vector<const Source*>& chosen) {
  std::vector<SourceSetup> out;
  for (const Source* s : chosen) out.push_back({s->uav.id, s->calibration});
  return out;
}

std::vector<std::vector<TelemetrySample>> telemetry_of(const std::vector<const Source*>& chosen) {
  std::vector<std::vector<TelemetrySample>> out;
  for (const Source* s : chosen) out.push_back(s->telemetry);
  return out;
}

// Frame set `index` of the bench: each chosen source's k-th packet, at their median capture time.
FrameSet frame_set_at(const std::vector<const Source*>& chosen, int k, int64_t index) {
  FrameSet set;
  set.index = index;
  std::vector<double> times;
  for (const Source* s : chosen) {
    set.packets.push_back(&s->packets[k]);
    times.push_back(static_cast<double>(s->packets[k].t_us));
  }
  set.t_us = static_cast<int64_t>(median(times));
  return set;
}

double p90(std::vector<double> v) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  return v[v.size() * 9 / 10];
}

double med(const std::vector<double>& v) { return v.empty() ? std::nan("") : median(v); }
double ratio(double a, double b) { return std::isfinite(a) && std::isfinite(b) && b > 0 ? a / b : std::nan(""); }

}  // namespace

CLI::App* add_bench_command(CLI::App& app, BenchCommandArgs& a) {
  CLI::App* sub = app.add_subcommand(
      "bench",
      "Speed of the UAV side and of the ground station on a recorded scene, for growing numbers of sources, "
      "optionally side by side with OpenCV's cv::Stitcher on the same decoded frames.");
  sub->add_option("SCENE_DIR", a.scene_dir, "Scene directory holding scene.json (path)")->required();
  sub->add_option("--sizes", a.sizes,
                  "Source counts to measure, comma-separated; the sources are taken west to east (counts)")
      ->capture_default_str();
  sub->add_option("--frames", a.frames, "Frame sets decoded and stitched per run (count)")
      ->check(CLI::Range(2, 10000))
      ->capture_default_str();
  sub->add_option("--reps", a.reps, "Runs of the ground station over those frame sets per size (count)")
      ->check(CLI::Range(1, 1000))
      ->capture_default_str();
  sub->add_flag("--vs-opencv", a.vs_opencv,
                "Also time cv::Stitcher (SCANS): full stitch, and compose-only after estimateTransform (flag)");
  sub->add_option("--opencv-reps", a.opencv_reps, "cv::Stitcher calls per mode and size (count)")
      ->check(CLI::Range(1, 1000))
      ->capture_default_str();
  sub->add_option("--soak", a.soak_s,
                  "Afterwards run the largest size this long over the frame sets, reporting memory (s)")
      ->check(CLI::Range(0.0, 1e6))
      ->capture_default_str();
  sub->add_option("--json", a.json_path, "Also write every figure to this file (path)")->default_str("none");
  sub->add_option("--threads", a.threads, "Ground-station worker threads, 0 = one per core (count)")
      ->check(CLI::Range(0, 256))
      ->capture_default_str();
  add_uav_feature_options(sub, &a.options.uav);
  add_station_options(sub, &a.station, &a.options.station, &a.options.canvas, &a.options.sync_tolerance_ms,
                      &a.options.crf);
  return sub;
}

int run_bench_command(BenchCommandArgs& a) {
  GroundStationOptions& g = a.options.station;
  apply_station_args(a.station, &g);
  const std::vector<int> sizes = parse_sizes(a.sizes);
  auto fail = [](const std::string& m) {
    std::fprintf(stderr, "skystitch bench: error: %s\n", m.c_str());
    return 1;
  };
  if (sizes.empty()) return fail("--sizes: expected positive counts separated by commas, got '" + a.sizes + "'");
  if (!g.check() || !a.options.uav.check()) return fail("an option is out of range (see --help)");
  auto scene = read_scene(a.scene_dir);
  if (!scene.ok()) return fail(scene.status().message());
  if (scene->uavs.empty()) return fail(a.scene_dir + "/scene.json: no UAVs");
  const LocalEnu enu(scene->reference);

  // Decode the frames of every UAV once (timed: H.264 decoding is reported apart from stitching).
  spdlog::info("bench: decoding {} frames of {} UAVs", a.frames, scene->uavs.size());
  std::vector<Source> sources(scene->uavs.size());
  std::vector<double> decode_ms;
  for (size_t s = 0; s < sources.size(); ++s) {
    Source& src = sources[s];
    src.uav = scene->uavs[s];
    if (src.uav.video == "(not rendered)") return fail(src.uav.id + " has no video (simulated with --no-video)");
    auto calibration = read_calibration(SceneInfo::resolve(a.scene_dir, src.uav.calibration));
    if (!calibration.ok()) return fail(calibration.status().message());
    src.calibration = *calibration;
    auto telemetry = read_telemetry_csv(SceneInfo::resolve(a.scene_dir, src.uav.telemetry));
    if (!telemetry.ok()) return fail(telemetry.status().message());
    auto reader = VideoReader::open(SceneInfo::resolve(a.scene_dir, src.uav.video));
    if (!reader.ok()) return fail(reader.status().message());
    std::map<int64_t, TelemetrySample> by_frame;
    for (const TelemetrySample& t : *telemetry) by_frame[t.frame] = t;
    while (static_cast<int>(src.packets.size()) < a.frames) {
      cv::Mat image;
      int64_t index = -1;
      Stopwatch w;
      if (!(*reader)->read(&image, &index)) break;
      decode_ms.push_back(w.elapsed_ms());
      const auto it = by_frame.find(index);
      if (it == by_frame.end()) continue;
      FramePacket p;
      p.frame = index;
      p.image = image;
      p.telemetry = it->second;
      src.packets.push_back(std::move(p));
      src.telemetry.push_back(it->second);
    }
    if (static_cast<int>(src.packets.size()) < a.frames)
      return fail(src.uav.id + ": only " + std::to_string(src.packets.size()) + " frames with telemetry, --frames " +
                  std::to_string(a.frames) + " wanted");
    CameraPose pose;
    if (telemetry_pose(enu, src.calibration, src.telemetry.front(), &pose)) src.east_m = pose.position.x();
  }
  const int width = sources.front().packets.front().image.cols, height = sources.front().packets.front().image.rows;

  // The UAV side, one UAV after the other on one core: features + flow per frame, as on board.
  UavNodeOptions uav_options = a.options.uav;
  uav_options.compute_flow = true;
  spdlog::info("bench: UAV side (features + flow) on one core, {} frames", sources.size() * a.frames);
  std::vector<double> uav_ms, orb_ms;
  const int cv_threads = cv::getNumThreads();
  cv::setNumThreads(1);  // one core per UAV
  for (Source& src : sources) {
    UavNode node(uav_options);
    for (FramePacket& p : src.packets) {
      Stopwatch w;
      FramePacket sent = node.process(p.frame, p.image, p.telemetry);
      uav_ms.push_back(w.elapsed_ms());
      p = std::move(sent);
    }
  }
  {
    UavNodeOptions features_only = uav_options;
    features_only.compute_flow = false;
    UavNode node(features_only);
    for (const FramePacket& p : sources.front().packets) {
      Stopwatch w;
      (void)node.process(p.frame, p.image, p.telemetry);
      orb_ms.push_back(w.elapsed_ms());
    }
  }
  cv::setNumThreads(cv_threads);
  const double t_uav = median(uav_ms);

  // West to east: the first N sources are the westmost columns of a formation.
  std::vector<const Source*> order;
  for (const Source& s : sources) order.push_back(&s);
  std::stable_sort(order.begin(), order.end(), [](const Source* x, const Source* y) { return x->east_m < y->east_m; });

  ThreadPool pool(a.threads > 0 ? static_cast<size_t>(a.threads) : 0);
  // The temporal state stitch_frame_set carries over, or none with --temporal stitch.
  auto temporal_of = [&](TemporalState* t) { return g.temporal.mode == TemporalMode::kStitching ? nullptr : t; };
  std::vector<GroundRun> runs;
  std::vector<OpenCvRun> cv_runs;
  double frames_mb = 0;
  for (const Source& s : sources)
    for (const FramePacket& p : s.packets) frames_mb += p.image.total() * p.image.elemSize() / 1048576.0;
  for (int n : sizes) {
    if (n > static_cast<int>(order.size())) {
      spdlog::warn("bench: --sizes {}: the scene has only {} UAVs; skipped", n, order.size());
      continue;
    }
    const std::vector<const Source*> chosen(order.begin(), order.begin() + n);
    const std::vector<SourceSetup> setups = setups_of(chosen);
    auto canvas = telemetry_canvas(enu, setups, telemetry_of(chosen), a.options.canvas);
    if (!canvas.ok()) return fail(canvas.status().message());
    const GroundStation station(setups, scene->reference, *canvas, g, &pool);
    GroundRun run;
    run.n = n;
    run.canvas = *canvas;
    spdlog::info("bench: ground station, {} sources, {}x{} canvas, {} x {} frame sets", n, canvas->width,
                 canvas->height, a.reps, a.frames);
    reset_peak_memory();
    std::set<std::string> logged;
    for (int rep = 0; rep < a.reps; ++rep) {
      TemporalState temporal;
      for (int k = 0; k < a.frames; ++k) {
        const FrameSet set = frame_set_at(chosen, k, k);
        FrameAlignment alignment;
        Stopwatch w;
        const cv::Mat pano = stitch_frame_set(station, set, temporal_of(&temporal), &logged, &alignment);
        run.set_ms.push_back(w.elapsed_ms());
        for (const auto& [stage, ms] : alignment.timings_ms) run.stage[stage].push_back(ms);
        int accepted = 0;
        for (const PairResult& p : alignment.pairs) accepted += p.accepted;
        run.pairs.push_back(static_cast<double>(alignment.pairs.size()));
        run.accepted.push_back(accepted);
      }
    }
    run.peak_mb = memory_mb("VmHWM");
    spdlog::info("bench:   {:.1f} ms per frame set ({:.1f} frame sets/s), {:.0f} pairs", med(run.set_ms),
                 1000.0 / med(run.set_ms), med(run.pairs));
    OpenCvRun cvr;
    if (a.vs_opencv) {
      spdlog::info("bench: cv::Stitcher, {} sources, {} calls per mode", n, a.opencv_reps);
      cvr = run_opencv(chosen, a.frames, a.opencv_reps);
      spdlog::info("bench:   full {:.0f} ms ({}), compose-only {:.0f} ms ({})", med(cvr.full_ms), cvr.full_status,
                   med(cvr.compose_ms), cvr.compose_status);
    }
    runs.push_back(std::move(run));
    cv_runs.push_back(std::move(cvr));
  }
  if (runs.empty()) return fail("no size of --sizes fits the scene's " + std::to_string(order.size()) + " UAVs");

  // Soak: the largest size over and over, memory sampled every minute.
  nlohmann::json soak = nlohmann::json::object();
  if (a.soak_s > 0) {
    const GroundRun& big = runs.back();
    const std::vector<const Source*> chosen(order.begin(), order.begin() + big.n);
    const GroundStation station(setups_of(chosen), scene->reference, big.canvas, g, &pool);
    spdlog::info("bench: soak, {} sources for {:.0f} s", big.n, a.soak_s);
    TemporalState temporal;
    std::set<std::string> logged;
    Stopwatch total;
    double next_sample = 0;
    int64_t sets = 0;
    std::vector<double> rss, ms;
    while (total.elapsed_s() < a.soak_s) {
      const int k = static_cast<int>(sets % a.frames);
      if (k == 0) temporal = TemporalState{};  // the recording starts over
      const FrameSet set = frame_set_at(chosen, k, sets);
      FrameAlignment alignment;
      Stopwatch w;
      (void)stitch_frame_set(station, set, temporal_of(&temporal), &logged, &alignment);
      ms.push_back(w.elapsed_ms());
      ++sets;
      if (total.elapsed_s() >= next_sample) {
        rss.push_back(memory_mb("VmRSS"));
        spdlog::info("bench:   soak {:.0f} s: {} frame sets, RSS {:.1f} MB", total.elapsed_s(), sets, rss.back());
        next_sample += 60.0;
      }
    }
    rss.push_back(memory_mb("VmRSS"));
    soak = {{"sources", big.n},     {"seconds", total.elapsed_s()}, {"frame_sets", sets},
            {"median_ms", med(ms)}, {"rss_mb", rss}};
  }

  // The table.
  std::printf("\nskystitch bench: %s, %zu UAVs of %dx%d, %d frame sets x %d runs; %u threads\n",
              a.scene_dir.c_str(), sources.size(), width, height, a.frames, a.reps,
              static_cast<unsigned>(pool.size()));
  std::printf("UAV side, one core, per frame: features + flow %.1f ms (features alone %.1f ms); H.264 decoding %.1f ms "
              "(not in the ground times)\n",
              t_uav, median(orb_ms), median(decode_ms));
  std::printf("\n%3s %6s %11s %6s %9s %9s %9s %9s %9s %9s", "N", "pairs", "canvas", "ms", "sets/s", "match",
              "ransac", "subpixel", "align", "compose");
  if (a.vs_opencv) std::printf(" %9s %9s %7s %7s", "cv full", "cv comp", "x full", "x comp");
  std::printf(" %9s %8s\n", "rate fps", "peak MB");
  nlohmann::json jruns = nlohmann::json::array();
  for (size_t i = 0; i < runs.size(); ++i) {
    const GroundRun& r = runs[i];
    const OpenCvRun& c = cv_runs[i];
    const double ms = med(r.set_ms);
    auto st = [&](const char* k) { return r.stage.count(k) ? med(r.stage.at(k)) : 0.0; };
    const double rate = 1000.0 / std::max(ms, t_uav);
    char canvas[32];
    std::snprintf(canvas, sizeof(canvas), "%dx%d", r.canvas.width, r.canvas.height);
    std::printf("%3d %6.0f %11s %6.1f %9.1f %9.2f %9.2f %9.2f %9.2f %9.2f", r.n, med(r.pairs), canvas, ms, 1000.0 / ms,
                st("match"), st("ransac"), st("subpixel"), st("align"), st("compose"));
    const double cv_full = med(c.full_ms), cv_comp = med(c.compose_ms);
    if (a.vs_opencv)
      std::printf(" %9.0f %9.0f %7.1f %7.1f", cv_full, cv_comp, ratio(cv_full, ms), ratio(cv_comp, ms));
    std::printf(" %9.1f %8.0f\n", rate, r.peak_mb);
    nlohmann::json stages = nlohmann::json::object();
    for (const auto& [k, v] : r.stage) stages[k] = med(v);
    nlohmann::json j = {{"sources", r.n},
                        {"pairs", med(r.pairs)},
                        {"accepted_pairs", med(r.accepted)},
                        {"canvas", {r.canvas.width, r.canvas.height}},
                        {"ground_ms", ms},
                        {"ground_ms_p90", p90(r.set_ms)},
                        {"ground_sets_per_s", 1000.0 / ms},
                        {"stages_ms", stages},
                        {"stitching_rate_fps", rate},
                        {"peak_rss_mb", r.peak_mb}};
    if (a.vs_opencv) {
      j["opencv"] = {{"full_ms", cv_full},        {"compose_ms", cv_comp},
                     {"full_status", c.full_status}, {"compose_status", c.compose_status},
                     {"speedup_full", ratio(cv_full, ms)}, {"speedup_compose", ratio(cv_comp, ms)}};
    }
    jruns.push_back(j);
  }
  std::printf("\nms: median ground-station time per frame set (estimate + compose; stages are medians too). rate fps: "
              "1 / max(T_uav, T_ground).\npeak MB: the process's peak RSS during that size's runs, including %.0f MB "
              "of decoded frames the bench holds.\n",
              frames_mb);
  if (a.soak_s > 0) {
    const auto& rss = soak["rss_mb"];
    std::printf("soak: %lld frame sets of %d sources in %.0f s (median %.1f ms), RSS %.1f MB after the first sample, "
                "%.1f MB at the end\n",
                static_cast<long long>(soak["frame_sets"].get<int64_t>()), soak["sources"].get<int>(),
                soak["seconds"].get<double>(), soak["median_ms"].get<double>(), rss.front().get<double>(),
                rss.back().get<double>());
  }
  if (!a.json_path.empty()) {
    nlohmann::json out = {{"scene", a.scene_dir},
                          {"uavs", sources.size()},
                          {"frame_size", {width, height}},
                          {"frames", a.frames},
                          {"reps", a.reps},
                          {"threads", pool.size()},
                          {"uav_ms", t_uav},
                          {"uav_features_ms", median(orb_ms)},
                          {"decode_ms", median(decode_ms)},
                          {"decoded_frames_mb", frames_mb},
                          {"runs", jruns},
                          {"soak", soak}};
    std::ofstream f(a.json_path);
    f << out.dump(2) << '\n';
    if (!f) return fail(a.json_path + ": cannot write");
    std::printf("wrote %s\n", a.json_path.c_str());
  }
  return 0;
}

}  // namespace skystitch
