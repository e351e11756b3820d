// End-to-end checks of the stitching pipeline on simulated scenes (issue 3's acceptance bounds).
#include <gtest/gtest.h>

#include <Eigen/Dense>

#include <filesystem>
#include <fstream>

#include <nlohmann/json.hpp>

#include "skystitch/eval/stitch_eval.h"
#include "skystitch/io/video.h"
#include "skystitch/offline/stitch_driver.h"
#include "skystitch/offline/testing.h"
#include "skystitch/sim/simulator.h"
#include "skystitch/util/csv.h"
#include "skystitch/sim/testing.h"
#include "skystitch/sim/truth.h"

namespace skystitch {
namespace {

using testing::grid_scene;
using testing::quiet_run;
using testing::read_jsonl;
using testing::simulate;

int64_t video_frames(const std::string& path) {
  auto r = VideoReader::open(path);
  if (!r.ok()) return -1;
  cv::Mat f;
  int64_t n = 0;
  while ((*r)->read(&f)) ++n;
  return n;
}

void expect_issue_bounds(const EvalReport& r, const std::string& what) {
  SCOPED_TRACE(what);
  for (const ErrorStats* s : {&r.accepted, &r.composited}) {
    EXPECT_GT(s->count, 0);
    EXPECT_LT(s->median, 0.3);
    EXPECT_LT(s->p95, 1.0);
  }
  EXPECT_GE(r.success_rate, 0.99);
  EXPECT_GE(r.priors.median, 20 * r.composited.median);
  EXPECT_GE(r.priors.p95, 20 * r.composited.p95);
  EXPECT_GE(r.worst_prior.median, 20 * r.worst_composited.median);
  EXPECT_EQ(r.sources_missing, 0);
  EXPECT_EQ(r.delivery_rate, 1.0);
  // The formation as a whole follows the mean of the priors, which drift smoothly: it must not jump
  // from frame to frame with whichever source the alignment started from (that was ~80 px).
  EXPECT_GT(r.jitter_samples, 0);
  EXPECT_LT(r.jitter_px, 8.0);
  std::printf("[ %s ] accepted median %.3f p95 %.3f | composited median %.3f p95 %.3f | priors median %.1f p95 %.1f | "
              "success %.1f %% (priors %.1f %%) | jitter %.2f px\n",
              what.c_str(), r.accepted.median, r.accepted.p95, r.composited.median, r.composited.p95, r.priors.median,
              r.priors.p95, 100 * r.success_rate, 100 * r.prior_success_rate, r.jitter_px);
}

class StitchGrid : public ::testing::TestWithParam<std::tuple<int, int, double, double>> {};

TEST_P(StitchGrid, MeetsTheAlignmentBounds) {
  const auto [rows, cols, overlap, seconds] = GetParam();
  testing::TempDir dir("stitch");
  const std::string scene = (dir.path() / "scene").string(), out = (dir.path() / "out").string();
  simulate(grid_scene(rows, cols, overlap, seconds), scene);
  auto summary = stitch_scene(scene, out, quiet_run());
  ASSERT_TRUE(summary.ok()) << summary.status().message();
  const int64_t frames = static_cast<int64_t>(seconds * 20 + 0.5);
  EXPECT_EQ(summary->frames, frames);
  EXPECT_EQ(video_frames(out + "/panorama.mp4"), frames);
  auto report = evaluate_stitch(scene, out, EvalOptions{});
  ASSERT_TRUE(report.ok()) << report.status().message();
  EXPECT_EQ(report->frames, frames);
  expect_issue_bounds(*report, std::to_string(rows) + "x" + std::to_string(cols) + " at " +
                                   std::to_string(static_cast<int>(overlap * 100)) + "% overlap");
  // frames.jsonl carries the keys other tools read.
  const auto lines = read_jsonl(out + "/frames.jsonl");
  ASSERT_EQ(static_cast<int64_t>(lines.size()), frames);
  const nlohmann::json& j = lines.front();
  for (const char* key : {"t_us", "georef", "sources", "pairs", "timings_ms"}) EXPECT_TRUE(j.contains(key)) << key;
  EXPECT_EQ(j["sources"].size(), static_cast<size_t>(rows * cols));
  EXPECT_EQ(j["sources"][0]["pano_from_cam"].size(), 9u);
  EXPECT_EQ(j["georef"]["corners"].size(), 4u);
  for (const char* key : {"a", "b", "inliers", "rms_px", "accepted", "reason"}) EXPECT_TRUE(j["pairs"][0].contains(key));
  EXPECT_GT(lines[1]["t_us"].get<int64_t>(), j["t_us"].get<int64_t>());
}

INSTANTIATE_TEST_SUITE_P(Scenes, StitchGrid,
                         ::testing::Values(std::make_tuple(2, 3, 0.8, 1.0), std::make_tuple(2, 3, 0.4, 1.0),
                                           std::make_tuple(2, 6, 0.8, 0.5),
                                           std::make_tuple(2, 6, 0.4, 0.5)));

TEST(Stitch, TexturelessGroundGivesEveryFramePriorOnly) {
  testing::TempDir dir("uniform");
  SimulatorOptions o = grid_scene(1, 2, 0.6, 0.5);
  o.camera.width = 320, o.camera.height = 256;
  o.ground.surface = Surface::kUniform;
  simulate(o, (dir.path() / "scene").string());
  auto summary = stitch_scene((dir.path() / "scene").string(), (dir.path() / "out").string(), quiet_run());
  ASSERT_TRUE(summary.ok()) << summary.status().message();
  EXPECT_EQ(summary->frames, 10);
  EXPECT_EQ(summary->stitched, 0);
  EXPECT_EQ(summary->prior, 20);
  EXPECT_EQ(summary->accepted, 0);
  for (const auto& j : read_jsonl((dir.path() / "out/frames.jsonl").string()))
    for (const auto& s : j["sources"]) EXPECT_EQ(s["status"], "prior");
}

TEST(Stitch, NoOverlapGivesPriorOnlyFrames) {
  testing::TempDir dir("apart");
  SimulatorOptions o = grid_scene(1, 3, 0.0, 0.5);
  o.camera.width = 320, o.camera.height = 256;
  o.errors.gps_error_m = 0.3;
  simulate(o, (dir.path() / "scene").string());
  StitchRunOptions run = quiet_run();
  run.station.min_pair_overlap = 0.15;
  auto summary = stitch_scene((dir.path() / "scene").string(), (dir.path() / "out").string(), run);
  ASSERT_TRUE(summary.ok()) << summary.status().message();
  EXPECT_EQ(summary->frames, 10);
  EXPECT_EQ(summary->prior, 30);
  EXPECT_EQ(summary->accepted, 0);  // candidates grown by the prior error may be tried, never accepted
}

class SmallScene : public ::testing::Test {
 protected:
  void SetUp() override {
    SimulatorOptions o = grid_scene(1, 2, 0.7, 0.5);
    o.camera.width = 320, o.camera.height = 256;
    scene_ = (dir_.path() / "scene").string();
    out_ = (dir_.path() / "out").string();
    simulate(o, scene_);
  }
  std::vector<std::string> telemetry_lines() {
    std::ifstream in(scene_ + "/uav01.csv");
    std::vector<std::string> lines;
    std::string l;
    while (std::getline(in, l)) lines.push_back(l);
    return lines;
  }
  void write_telemetry(const std::vector<std::string>& lines) {
    std::ofstream f(scene_ + "/uav01.csv", std::ios::trunc);
    for (const auto& l : lines) f << l << '\n';
  }
  testing::TempDir dir_{"badinput"};
  std::string scene_, out_;
};

TEST_F(SmallScene, MissingVideoIsAnErrorNamingTheFile) {
  std::filesystem::remove(scene_ + "/uav01.mp4");
  auto r = stitch_scene(scene_, out_, quiet_run());
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("uav01.mp4"), std::string::npos) << r.status().message();
}

TEST_F(SmallScene, UnreadableVideoIsAnErrorNamingTheFile) {
  std::ofstream(scene_ + "/uav00.mp4", std::ios::trunc) << "this is not a video";
  auto r = stitch_scene(scene_, out_, quiet_run());
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("uav00.mp4"), std::string::npos) << r.status().message();
}

TEST_F(SmallScene, ShortTelemetrySkipsTheFramesWithoutCaptureTime) {
  auto lines = telemetry_lines();
  lines.resize(2 + 6);  // the two header lines (version, columns) + 6 of 10 rows
  write_telemetry(lines);
  // Default: uav01's last frame is shown for its 4 missing instants, and uav00, left without a pair,
  // follows its flow.
  auto r = stitch_scene(scene_, out_, quiet_run());
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->frames, 10);
  EXPECT_EQ(r->extrapolated, 4);
  EXPECT_EQ(r->missing, 0);
  auto frames = read_jsonl(out_ + "/frames.jsonl");
  EXPECT_EQ(frames[9]["sources"][1]["status"], "extrapolated");
  EXPECT_EQ(frames[9]["sources"][1]["frame"], 5);
  EXPECT_EQ(frames[9]["sources"][0]["status"], "predicted");
  // Per-frame stitching with --late drop: missing, and uav00 on its prior.
  StitchRunOptions o = quiet_run();
  o.station.temporal.mode = TemporalMode::kStitching;
  o.station.temporal.late = LatePolicy::kDrop;
  r = stitch_scene(scene_, out_, o);
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->missing, 4);
  frames = read_jsonl(out_ + "/frames.jsonl");
  EXPECT_EQ(frames[9]["sources"][1]["status"], "missing");
  EXPECT_EQ(frames[9]["sources"][0]["status"], "prior");
}

TEST_F(SmallScene, CorruptVideoDataSkipsTheDamagedFramesOnly) {
  const std::string path = scene_ + "/uav01.mp4";
  std::string bytes;
  {
    std::ifstream in(path, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), {});
  }
  ASSERT_GT(bytes.size(), 3000u);
  for (size_t k = 0; k < 60; ++k) bytes[bytes.size() / 2 + 13 * k] ^= 0x5A;
  std::ofstream(path, std::ios::binary | std::ios::trunc) << bytes;
  StitchRunOptions o = quiet_run();
  o.station.temporal.late = LatePolicy::kDrop;  // skipped frames stay missing (not extrapolated)
  auto r = stitch_scene(scene_, out_, o);
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->frames, 10);
  EXPECT_GT(r->missing, 0);   // uav01's frames from the damage to the next key frame
  EXPECT_LT(r->missing, 10);  // ... but not those before it
  const auto frames = read_jsonl(out_ + "/frames.jsonl");
  EXPECT_EQ(frames[0]["sources"][1]["status"], "stitched");
  EXPECT_EQ(frames[9]["sources"][1]["status"], "missing");
}

TEST_F(SmallScene, NanAttitudeHoldsTheLastGoodRow) {
  auto lines = telemetry_lines();
  for (int row : {4, 5}) {
    std::string& l = lines[row + 2];  // after the version and column lines
    std::vector<std::string> f = split_csv_line(l);
    ASSERT_EQ(f[0], std::to_string(row));
    f[5] = f[6] = f[7] = "nan";  // roll, pitch, yaw
    l = f[0];
    for (size_t i = 1; i < f.size(); ++i) l += "," + f[i];
  }
  write_telemetry(lines);
  auto r = stitch_scene(scene_, out_, quiet_run());
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->frames, 10);
  EXPECT_EQ(r->missing, 0);
  const auto frames = read_jsonl(out_ + "/frames.jsonl");
  EXPECT_TRUE(frames[4]["sources"][1].value("telemetry_held", false));
  EXPECT_EQ(frames[4]["sources"][1]["status"], "stitched");
}

TEST_F(SmallScene, MalformedTelemetryIsAnErrorNamingFileAndLine) {
  auto lines = telemetry_lines();
  lines[3] = "2,abc";
  write_telemetry(lines);
  auto r = stitch_scene(scene_, out_, quiet_run());
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("uav01.csv:4"), std::string::npos) << r.status().message();
}

TEST(Stitch, SceneWithoutVideoIsAnError) {
  testing::TempDir dir("novideo");
  SimulatorOptions o = grid_scene(1, 2, 0.5, 0.2);
  SimulateRunOptions run;
  run.progress = false;
  run.write_video = false;
  ASSERT_TRUE(simulate_scene(o, (dir.path() / "scene").string(), run).ok());
  auto r = stitch_scene((dir.path() / "scene").string(), (dir.path() / "out").string(), quiet_run());
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("--no-video"), std::string::npos) << r.status().message();
}

// With --flow each source carries its inter-frame homography, and it matches the truth.
TEST_F(SmallScene, RecordsEachUavsInterFrameFlow) {
  StitchRunOptions run = quiet_run();
  run.frames.uav.compute_flow = true;
  auto r = stitch_scene(scene_, out_, run);
  ASSERT_TRUE(r.ok()) << r.status().message();
  auto truth = read_truth_csv(scene_ + "/truth/uav00.csv");
  ASSERT_TRUE(truth.ok());
  const auto frames = read_jsonl(out_ + "/frames.jsonl");
  EXPECT_FALSE(frames[0]["sources"][0].contains("flow"));  // nothing before the first frame
  int checked = 0;
  for (size_t k = 1; k < frames.size(); ++k) {
    const auto& f = frames[k]["sources"][0]["flow"];
    ASSERT_EQ(f["from_frame"], static_cast<int64_t>(k) - 1);
    ASSERT_TRUE(f["now_from_prev"].is_array()) << k;
    Eigen::Matrix3d h;
    for (int q = 0; q < 9; ++q) h(q / 3, q % 3) = f["now_from_prev"][q].get<double>();
    const Eigen::Matrix3d t = (*truth)[k].ground_from_cam.inverse() * (*truth)[k - 1].ground_from_cam;
    double worst = 0;
    for (double y : {20.0, 128.0, 236.0})
      for (double x : {20.0, 160.0, 300.0}) {
        const Eigen::Vector3d a = h * Eigen::Vector3d(x, y, 1), b = t * Eigen::Vector3d(x, y, 1);
        worst = std::max(worst, (a.head<2>() / a.z() - b.head<2>() / b.z()).norm());
      }
    EXPECT_LT(worst, 0.25) << "frame " << k;
    ++checked;
  }
  EXPECT_EQ(checked, 9);
}

TEST_F(SmallScene, MissingSceneIsAnError) {
  auto r = stitch_scene(scene_ + "/nope", out_, quiet_run());
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("scene.json"), std::string::npos) << r.status().message();
}

}  // namespace
}  // namespace skystitch
