// Micro-benchmarks of the stitching stages on views of the bundled aerial photo, 1280x1024 like the
// default scene. Compare variants measured side by side in one run (ratios, medians):
//   build/bench/stitch_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
// (configure with -DSKYSTITCH_ENABLE_BENCHMARKS=ON).
#include <benchmark/benchmark.h>

#include <Eigen/Dense>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "skystitch/compose/compositor.h"
#include "skystitch/estimate/homography_estimator.h"
#include "skystitch/estimate/ransac.h"
#include "skystitch/estimate/subpixel.h"
#include "skystitch/feature/orb.h"
#include "skystitch/geometry/homography.h"
#include "skystitch/geometry/opencv_bridge.h"
#include "skystitch/match/matcher.h"
#include "skystitch/station/uav_node.h"

namespace skystitch {
namespace {

// Two 1280x1024 views of the photo; b is a shifted by (-400, -150) px and turned 3 degrees.
struct Views {
  cv::Mat a, b, gray_a, gray_b;
  Eigen::Matrix3d b_from_a;
  FeatureSet fa, fb;
  Views() {
    cv::Mat photo = cv::imread(SKYSTITCH_SOURCE_DIR "/data/brighton_DJI_0018.jpg");
    const double t = 3.0 * M_PI / 180;
    b_from_a << std::cos(t), -std::sin(t), -400, std::sin(t), std::cos(t), -150, 0, 0, 1;
    Eigen::Matrix3d photo_from_a;
    photo_from_a << 1, 0, 600, 0, 1, 500, 0, 0, 1;
    cv::warpPerspective(photo, a, cv_matrix(photo_from_a), cv::Size(1280, 1024), cv::INTER_LINEAR | cv::WARP_INVERSE_MAP);
    cv::warpPerspective(photo, b, cv_matrix(photo_from_a * b_from_a.inverse()), cv::Size(1280, 1024),
                        cv::INTER_LINEAR | cv::WARP_INVERSE_MAP);
    cv::cvtColor(a, gray_a, cv::COLOR_BGR2GRAY);
    cv::cvtColor(b, gray_b, cv::COLOR_BGR2GRAY);
    fa = extract_orb(a, OrbOptions{});
    fb = extract_orb(b, OrbOptions{});
  }
};

const Views& views() {
  static const Views v;
  return v;
}

// Argument: pyramid levels (8: OpenCV's default; the hover-tuned default has fewer).
void BM_Orb1000(benchmark::State& state) {
  const Views& v = views();
  OrbOptions o;
  o.levels = static_cast<int>(state.range(0));
  for (auto _ : state) benchmark::DoNotOptimize(extract_orb(v.a, o));
}
BENCHMARK(BM_Orb1000)->Arg(8)->Arg(4)->Arg(3)->Arg(2)->Unit(benchmark::kMillisecond);

// The UAV side per frame, as UavNode runs it on board: features (tuned FAST threshold, fewer pyramid
// levels) and the flow from the previous frame; frames alternate between a view and the same view
// moved 2.5 px and turned 0.2 degrees. The issue-6 target is under 25 ms on one core.
void BM_UavNodeFrame(benchmark::State& state) {
  const Views& v = views();
  static const cv::Mat moved = [&] {
    const double t = 0.2 * M_PI / 180;
    Eigen::Matrix3d m;
    m << std::cos(t), -std::sin(t), 2.5, std::sin(t), std::cos(t), -1.0, 0, 0, 1;
    cv::Mat out;
    cv::warpPerspective(v.a, out, cv_matrix(m), v.a.size(), cv::INTER_LINEAR, cv::BORDER_REFLECT);
    return out;
  }();
  UavNodeOptions o;
  o.compute_flow = state.range(0) != 0;
  UavNode node(o);
  const int threads = cv::getNumThreads();
  cv::setNumThreads(1);
  int64_t frame = 0;
  TelemetrySample t;
  for (auto _ : state) {
    benchmark::DoNotOptimize(node.process(frame, frame % 2 ? moved : v.a, t));
    ++frame;
  }
  cv::setNumThreads(threads);
  state.SetLabel(o.compute_flow ? "features + flow" : "features");
}
BENCHMARK(BM_UavNodeFrame)->Arg(1)->Arg(0)->Unit(benchmark::kMillisecond);

void BM_FeatureWireRoundTrip(benchmark::State& state) {
  const Views& v = views();
  for (auto _ : state) benchmark::DoNotOptimize(deserialize_features(serialize_features(v.fa)));
}
BENCHMARK(BM_FeatureWireRoundTrip)->Unit(benchmark::kMicrosecond);

// Search region. Args: how far the prior is off (px), and the radius (0: the conservative 200 px
// with the coarse pass, which corrects a prior 150 px off; > 0: that radius without the coarse
// pass, as after drift compensation has verified the prior to a few pixels).
void BM_MatchSearchRegion(benchmark::State& state) {
  const Views& v = views();
  Eigen::Matrix3d prior = v.b_from_a;
  prior(0, 2) += static_cast<double>(state.range(0));
  const FeatureGrid grid(v.fb, 50, 40);
  MatchOptions o;
  if (state.range(1) > 0) {
    o.radius_px = static_cast<double>(state.range(1));
    o.coarse_pass = false;
  }
  MatchReport r;
  for (auto _ : state) r = match_search_region(v.fa, grid, prior, o);
  state.counters["matches"] = static_cast<double>(r.matches.size());
  state.counters["comparisons"] = static_cast<double>(r.comparisons);
}
BENCHMARK(BM_MatchSearchRegion)->Args({150, 0})->Args({3, 0})->Args({3, 200})->Args({3, 16})->Unit(benchmark::kMillisecond);

void BM_MatchBruteForce(benchmark::State& state) {
  const Views& v = views();
  MatchReport r;
  for (auto _ : state) r = match_brute_force(v.fa, v.fb, MatchOptions{});
  state.counters["matches"] = static_cast<double>(r.matches.size());
  state.counters["comparisons"] = static_cast<double>(r.comparisons);
}
BENCHMARK(BM_MatchBruteForce)->Unit(benchmark::kMillisecond);

// 512 hypotheses for each of `range(0)` pairs of 400 matches (40 % outliers), on range(1) threads.
void BM_RansacBatch(benchmark::State& state) {
  const Views& v = views();
  std::vector<std::vector<Eigen::Vector2d>> src(state.range(0)), dst(state.range(0));
  cv::RNG rng(1);
  for (size_t p = 0; p < src.size(); ++p) {
    for (int i = 0; i < 400; ++i) {
      const Eigen::Vector2d s(rng.uniform(0.0, 1279.0), rng.uniform(0.0, 1023.0));
      src[p].push_back(s);
      dst[p].push_back(i < 160 ? Eigen::Vector2d(rng.uniform(0.0, 1279.0), rng.uniform(0.0, 1023.0))
                               : Eigen::Vector2d(apply_homography(v.b_from_a, s) + Eigen::Vector2d(rng.gaussian(0.7), rng.gaussian(0.7))));
    }
  }
  std::vector<HomographyEstimator> problems;
  for (size_t p = 0; p < src.size(); ++p) problems.emplace_back(&src[p], &dst[p]);
  ThreadPool pool(static_cast<size_t>(state.range(1)));
  for (auto _ : state) benchmark::DoNotOptimize(ransac_batch(problems, RansacOptions{}, &pool));
}
BENCHMARK(BM_RansacBatch)->Args({20, 1})->Args({20, 2})->Unit(benchmark::kMillisecond);

// The issue-6 stage target: 512 hypotheses on 1000 correspondences (30 % outliers), one core,
// including the two least-squares refits (target < 0.5 ms).
void BM_Ransac1000(benchmark::State& state) {
  const Views& v = views();
  std::vector<Eigen::Vector2d> src, dst;
  cv::RNG rng(2);
  for (int i = 0; i < 1000; ++i) {
    const Eigen::Vector2d s(rng.uniform(0.0, 1279.0), rng.uniform(0.0, 1023.0));
    src.push_back(s);
    const Eigen::Vector2d noise(rng.gaussian(0.7), rng.gaussian(0.7));
    dst.push_back(i < 300 ? Eigen::Vector2d(rng.uniform(0.0, 1279.0), rng.uniform(0.0, 1023.0))
                          : Eigen::Vector2d(apply_homography(v.b_from_a, s) + noise));
  }
  const HomographyEstimator problem(&src, &dst);
  RansacReport<Eigen::Matrix3d> r;
  for (auto _ : state) r = ransac(problem, RansacOptions{});
  state.counters["inliers"] = r.inliers;
}
BENCHMARK(BM_Ransac1000)->Unit(benchmark::kMillisecond);

void BM_SubpixelRefine(benchmark::State& state) {
  const Views& v = views();
  Eigen::Matrix3d start = v.b_from_a;
  start(0, 2) += 0.8;
  std::vector<Eigen::Vector2d> pts;
  for (const Keypoint& k : v.fa.keypoints) pts.emplace_back(k.x, k.y);
  SubpixelReport r;
  for (auto _ : state) r = refine_subpixel(v.gray_a, v.gray_b, start, pts, SubpixelOptions{});
  state.counters["points"] = r.used;
}
BENCHMARK(BM_SubpixelRefine)->Unit(benchmark::kMillisecond);

// Six frames in a 2x3 grid at 80 % overlap onto their canvas; the argument is the blend mode.
void BM_Compose2x3(benchmark::State& state) {
  const Views& v = views();
  Canvas canvas;
  canvas.gsd_m = 1.0;
  canvas.width = 1280 + 2 * 256 + 8;
  canvas.height = 1024 + 205 + 8;
  std::vector<ComposeSource> sources;
  for (int r = 0; r < 2; ++r) {
    for (int c = 0; c < 3; ++c) {
      Eigen::Matrix3d m = Eigen::Matrix3d::Identity();
      m(0, 2) = 4 + 256 * c;
      m(1, 2) = 4 + 205 * r;
      sources.push_back({(r + c) % 2 ? &v.a : &v.b, m});
    }
  }
  ComposeOptions o;
  o.blend = static_cast<BlendMode>(state.range(0));
  ThreadPool pool(2);
  cv::Mat pano;
  for (auto _ : state) compose_panorama(canvas, sources, o, &pool, &pano);
  state.SetLabel(blend_mode_name(o.blend));
}
BENCHMARK(BM_Compose2x3)
    ->Arg(static_cast<int>(BlendMode::kMultiBand))
    ->Arg(static_cast<int>(BlendMode::kFeather))
    ->Arg(static_cast<int>(BlendMode::kNone))
    ->Unit(benchmark::kMillisecond);

// Twelve (or 2 x columns) 1280x1024 frames in a 2x6 grid at 80 % overlap (the default scene's formation), each
// turned a little, onto their 3072x1848 canvas: the issue-6 target is under 35 ms on both cores.
// Args: blend mode, pool threads, OpenCV threads, feather half-width (0: the default), columns
// (0: 6; 1 gives the N = 2 formation).
void BM_Compose2x6(benchmark::State& state) {
  const Views& v = views();
  Canvas canvas;
  canvas.gsd_m = 1.0;
  const int cols = state.range(4) > 0 ? static_cast<int>(state.range(4)) : 6;
  canvas.width = 1280 + (cols - 1) * 256 + 32;
  canvas.height = 1024 + 205 + 32;
  std::vector<ComposeSource> sources;
  for (int r = 0; r < 2; ++r) {
    for (int c = 0; c < cols; ++c) {
      const double t = (0.7 * c - 1.5 * r) * M_PI / 180;
      Eigen::Matrix3d m;
      m << std::cos(t), -std::sin(t), 16 + 256 * c, std::sin(t), std::cos(t), 16 + 205 * r, 0, 0, 1;
      sources.push_back({(r + c) % 2 ? &v.a : &v.b, m});
    }
  }
  ComposeOptions o;
  o.blend = static_cast<BlendMode>(state.range(0));
  if (state.range(3) > 0) o.feather_px = static_cast<int>(state.range(3));
  ThreadPool pool(static_cast<size_t>(state.range(1)));
  cv::Mat pano;
  ComposeReport report;
  const int cv_threads = cv::getNumThreads();
  cv::setNumThreads(static_cast<int>(state.range(2)));
  for (auto _ : state) report = compose_panorama(canvas, sources, o, &pool, &pano);
  cv::setNumThreads(cv_threads);
  state.counters["seam_tiles"] = report.seam_tiles;
  state.counters["gain_ms"] = report.gain_ms;
  state.SetLabel(blend_mode_name(o.blend));
}
BENCHMARK(BM_Compose2x6)
    ->Args({static_cast<int>(BlendMode::kFeather), 2, 1, 0, 0})
    ->Args({static_cast<int>(BlendMode::kFeather), 1, 1, 0, 0})
    ->Args({static_cast<int>(BlendMode::kFeather), 2, 1, 8, 0})
    ->Args({static_cast<int>(BlendMode::kNone), 2, 1, 0, 0})
    ->Args({static_cast<int>(BlendMode::kMultiBand), 2, 2, 0, 0})
    ->Args({static_cast<int>(BlendMode::kFeather), 2, 1, 0, 1})
    ->Args({static_cast<int>(BlendMode::kFeather), 1, 1, 0, 1})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace
}  // namespace skystitch

BENCHMARK_MAIN();
