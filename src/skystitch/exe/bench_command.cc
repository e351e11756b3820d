#include "skystitch/exe/bench_command.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "skystitch/exe/bench_runs.h"
#include "skystitch/exe/cli_options.h"
#include "skystitch/util/statistics.h"

namespace skystitch {

namespace {

using bench::GroundRun;
using bench::OpenCvRun;
using bench::Soak;
using bench::Source;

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

double p90(std::vector<double> v) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  return v[v.size() * 9 / 10];
}

double med(const std::vector<double>& v) { return v.empty() ? std::nan("") : median(v); }
double ratio(double a, double b) { return std::isfinite(a) && std::isfinite(b) && b > 0 ? a / b : std::nan(""); }

struct BenchResults {
  std::vector<Source> sources;
  std::vector<double> decode_ms;
  bench::UavTimes uav;
  std::vector<GroundRun> runs;
  std::vector<OpenCvRun> cv_runs;
  Soak soak;
  unsigned threads = 0;
  double frames_mb = 0.0;
};

// One size's row of the table, and its JSON.
nlohmann::json print_row(const BenchResults& b, size_t i, bool vs_opencv) {
  const GroundRun& r = b.runs[i];
  const OpenCvRun& c = b.cv_runs[i];
  const double t_uav = median(b.uav.uav_ms);
  const double ms = med(r.set_ms);
  auto st = [&](const char* k) { return r.stage.count(k) ? med(r.stage.at(k)) : 0.0; };
  const double rate = 1000.0 / std::max(ms, t_uav);
  char canvas[32];
  std::snprintf(canvas, sizeof(canvas), "%dx%d", r.canvas.width, r.canvas.height);
  std::printf("%3d %6.0f %11s %6.1f %9.1f %9.2f %9.2f %9.2f %9.2f %9.2f", r.n, med(r.pairs), canvas, ms, 1000.0 / ms,
              st("match"), st("ransac"), st("subpixel"), st("align"), st("compose"));
  const double cv_full = med(c.full_ms), cv_comp = med(c.compose_ms);
  if (vs_opencv) std::printf(" %9.0f %9.0f %7.1f %7.1f", cv_full, cv_comp, ratio(cv_full, ms), ratio(cv_comp, ms));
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
  if (vs_opencv) {
    j["opencv"] = {{"full_ms", cv_full},        {"compose_ms", cv_comp},
                   {"full_status", c.full_status}, {"compose_status", c.compose_status},
                   {"speedup_full", ratio(cv_full, ms)}, {"speedup_compose", ratio(cv_comp, ms)}};
  }
  return j;
}

// The table, and every figure as JSON.
nlohmann::json print_table(const BenchCommandArgs& a, const BenchResults& b) {
  const int width = b.sources.front().packets.front().image.cols, height = b.sources.front().packets.front().image.rows;
  std::printf("\nskystitch bench: %s, %zu UAVs of %dx%d, %d frame sets x %d runs; %u threads\n", a.scene_dir.c_str(),
              b.sources.size(), width, height, a.frames, a.reps, b.threads);
  std::printf("UAV side, one core, per frame: features + flow %.1f ms (features alone %.1f ms); H.264 decoding %.1f ms "
              "(not in the ground times)\n",
              median(b.uav.uav_ms), median(b.uav.features_ms), median(b.decode_ms));
  std::printf("\n%3s %6s %11s %6s %9s %9s %9s %9s %9s %9s", "N", "pairs", "canvas", "ms", "sets/s", "match", "ransac",
              "subpixel", "align", "compose");
  if (a.vs_opencv) std::printf(" %9s %9s %7s %7s", "cv full", "cv comp", "x full", "x comp");
  std::printf(" %9s %8s\n", "rate fps", "peak MB");
  nlohmann::json jruns = nlohmann::json::array();
  for (size_t i = 0; i < b.runs.size(); ++i) jruns.push_back(print_row(b, i, a.vs_opencv));
  std::printf("\nms: median ground-station time per frame set (estimate + compose; stages are medians too). rate fps: "
              "1 / max(T_uav, T_ground).\npeak MB: the process's peak RSS during that size's runs, including %.0f MB "
              "of decoded frames the bench holds.\n",
              b.frames_mb);
  nlohmann::json soak = nlohmann::json::object();
  if (a.soak_s > 0) {
    std::printf("soak: %lld frame sets of %d sources in %.0f s (median %.1f ms), RSS %.1f MB after the first sample, "
                "%.1f MB at the end\n",
                static_cast<long long>(b.soak.frame_sets), b.soak.sources, b.soak.seconds, b.soak.median_ms,
                b.soak.rss_mb.front(), b.soak.rss_mb.back());
    soak = {{"sources", b.soak.sources},     {"seconds", b.soak.seconds}, {"frame_sets", b.soak.frame_sets},
            {"median_ms", b.soak.median_ms}, {"rss_mb", b.soak.rss_mb}};
  }
  return {{"scene", a.scene_dir},
          {"uavs", b.sources.size()},
          {"frame_size", {width, height}},
          {"frames", a.frames},
          {"reps", a.reps},
          {"threads", b.threads},
          {"uav_ms", median(b.uav.uav_ms)},
          {"uav_features_ms", median(b.uav.features_ms)},
          {"decode_ms", median(b.decode_ms)},
          {"decoded_frames_mb", b.frames_mb},
          {"runs", jruns},
          {"soak", soak}};
}

// The ground station (and cv::Stitcher) for each size of --sizes, the sources taken west to east.
Status run_sizes(const BenchCommandArgs& a, const RecordedScene& scene, const std::vector<int>& sizes,
                 ThreadPool* pool, BenchResults* b) {
  std::vector<const Source*> order;
  for (const Source& s : b->sources) order.push_back(&s);
  std::stable_sort(order.begin(), order.end(), [](const Source* x, const Source* y) { return x->east_m < y->east_m; });
  for (int n : sizes) {
    if (n > static_cast<int>(order.size())) {
      spdlog::warn("bench: --sizes {}: the scene has only {} UAVs; skipped", n, order.size());
      continue;
    }
    const std::vector<const Source*> chosen(order.begin(), order.begin() + n);
    auto run = bench::run_ground(scene, chosen, a.options.station, a.options.canvas, a.frames, a.reps, pool);
    if (!run.ok()) return run.status();
    spdlog::info("bench:   {:.1f} ms per frame set ({:.1f} frame sets/s), {:.0f} pairs", med(run->set_ms),
                 1000.0 / med(run->set_ms), med(run->pairs));
    OpenCvRun cvr;
    if (a.vs_opencv) {
      spdlog::info("bench: cv::Stitcher, {} sources, {} calls per mode", n, a.opencv_reps);
      cvr = bench::run_opencv(chosen, a.frames, a.opencv_reps);
      spdlog::info("bench:   full {:.0f} ms ({}), compose-only {:.0f} ms ({})", med(cvr.full_ms), cvr.full_status,
                   med(cvr.compose_ms), cvr.compose_status);
    }
    b->runs.push_back(std::move(*run));
    b->cv_runs.push_back(std::move(cvr));
  }
  if (b->runs.empty())
    return Status::error("no size of --sizes fits the scene's " + std::to_string(order.size()) + " UAVs");
  if (a.soak_s > 0) {
    const std::vector<const Source*> chosen(order.begin(), order.begin() + b->runs.back().n);
    b->soak = bench::run_soak(scene, chosen, b->runs.back(), a.options.station, a.frames, a.soak_s, pool);
  }
  return Status();
}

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
  add_uav_feature_options(sub, &a.options.frames.uav);
  add_station_options(sub, &a.options.station, &a.options.canvas, &a.options.frames.sync_tolerance_ms, &a.options.crf);
  return sub;
}

int run_bench_command(BenchCommandArgs& a) {
  auto fail = [](const std::string& m) {
    std::fprintf(stderr, "skystitch bench: error: %s\n", m.c_str());
    return 1;
  };
  const std::vector<int> sizes = parse_sizes(a.sizes);
  if (sizes.empty()) return fail("--sizes: expected positive counts separated by commas, got '" + a.sizes + "'");
  OptionProblems problems;
  problems.nested("station", a.options.station.check()).nested("uav", a.options.frames.uav.check());
  if (!problems) return report_option_problems("bench", problems);
  auto scene = RecordedScene::open(a.scene_dir);
  if (!scene.ok()) return fail(scene.status().message());
  // Decode the frames of every UAV once (timed: H.264 decoding is reported apart from stitching).
  spdlog::info("bench: decoding {} frames of {} UAVs", a.frames, scene->uavs().size());
  BenchResults b;
  auto sources = bench::load_sources(*scene, a.frames, &b.decode_ms);
  if (!sources.ok()) return fail(sources.status().message());
  b.sources = std::move(*sources);
  spdlog::info("bench: UAV side (features + flow) on one core, {} frames", b.sources.size() * a.frames);
  b.uav = bench::run_uav_side(a.options.frames.uav, &b.sources);
  for (const Source& s : b.sources)
    for (const FramePacket& p : s.packets) b.frames_mb += p.image.total() * p.image.elemSize() / 1048576.0;
  ThreadPool pool(a.threads > 0 ? static_cast<size_t>(a.threads) : 0);
  b.threads = static_cast<unsigned>(pool.size());
  if (Status s = run_sizes(a, *scene, sizes, &pool, &b); !s) return fail(s.message());
  const nlohmann::json out = print_table(a, b);
  if (!a.json_path.empty()) {
    std::ofstream f(a.json_path);
    f << out.dump(2) << '\n';
    if (!f) return fail(a.json_path + ": cannot write");
    std::printf("wrote %s\n", a.json_path.c_str());
  }
  return 0;
}

}  // namespace skystitch
