// End-to-end checks of `simulate`: the truth matches the decoded pixels, the telemetry errors have the
// configured statistics, runs are deterministic, and bad input is refused.
#include "skystitch/sim/simulator.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include <Eigen/Dense>
#include <gtest/gtest.h>
#include <opencv2/core/eigen.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "skystitch/geometry/camera.h"
#include "skystitch/geometry/rotation.h"
#include "skystitch/io/scene.h"
#include "skystitch/io/video.h"
#include "skystitch/sensor/calibration.h"
#include "skystitch/sensor/telemetry.h"
#include "skystitch/sim/truth.h"
#include "skystitch/sim/testing.h"

namespace skystitch {
namespace {

namespace fs = std::filesystem;
using skystitch::testing::bundled_texture_path;
using skystitch::testing::one_uav_options;
using skystitch::testing::TempDir;

SimulateRunOptions quiet_run() {
  SimulateRunOptions run;
  run.progress = false;
  return run;
}

// A telemetry-only scene (no video) of `o` in `dir`.
Result<SimulateReport> simulate_telemetry(const SimulatorOptions& o, const TempDir& dir) {
  SimulateRunOptions run = quiet_run();
  run.write_video = false;
  return simulate_scene(o, dir.path().string(), run);
}

// Calls each(uav, row, telemetry, truth, enu, reference) for every row of every UAV of the scene in
// `dir`; false (after a test failure) when it does not read.
template <class Each>
bool for_each_row(const TempDir& dir, Each each) {
  auto scene = read_scene(dir.path().string());
  if (!scene.ok()) {
    ADD_FAILURE() << scene.status().message();
    return false;
  }
  const LocalEnu enu(scene->reference);
  for (size_t u = 0; u < scene->uavs.size(); ++u) {
    auto tel = read_telemetry_csv(SceneInfo::resolve(dir.path().string(), scene->uavs[u].telemetry));
    auto truth = read_truth_csv(dir.file("truth/" + scene->uavs[u].id + ".csv"));
    if (!tel.ok() || !truth.ok() || tel->size() != truth->size()) {
      ADD_FAILURE() << scene->uavs[u].id << ": telemetry and truth do not read or do not match";
      return false;
    }
    for (size_t i = 0; i < tel->size(); ++i) each(u, i, (*tel)[i], (*truth)[i], enu, scene->reference);
  }
  return true;
}

std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// Re-renders the texture independently of the simulator's renderer (OpenCV's warpPerspective through
// the truth homography), applies the recorded camera gains, and compares with the decoded video
// inside the valid area. Returns the PSNR of every frame of every UAV.
// With `supersample` > 1 the reference is rendered that many times larger and area-averaged down: a
// filter-independent reference for textures finer than the image.
std::vector<double> psnr_against_truth(const std::string& scene_dir, double shift_px = 0.0, int supersample = 1) {
  auto scene = read_scene(scene_dir);
  EXPECT_TRUE(scene.ok()) << scene.status().message();
  auto truth_json = read_scene_truth(scene_dir);
  EXPECT_TRUE(truth_json.ok());
  const nlohmann::json& ground = (*truth_json)["ground"];
  const cv::Mat texture = cv::imread(ground["texture"].get<std::string>(), cv::IMREAD_COLOR);
  EXPECT_FALSE(texture.empty());
  Eigen::Matrix3d tex_from_ground;
  for (int i = 0; i < 9; ++i) tex_from_ground(i / 3, i % 3) = ground["tex_from_ground"][static_cast<size_t>(i)];
  const cv::Mat ones(texture.size(), CV_8U, cv::Scalar(255));
  std::vector<double> out;
  for (size_t u = 0; u < scene->uavs.size(); ++u) {
    const nlohmann::json& uj = (*truth_json)["uavs"][u];
    const cv::Scalar gain(uj["gain_bgr"][0], uj["gain_bgr"][1], uj["gain_bgr"][2]);
    auto truth = read_truth_csv(SceneInfo::resolve(scene_dir, uj["truth"].get<std::string>()));
    EXPECT_TRUE(truth.ok());
    auto reader = VideoReader::open(SceneInfo::resolve(scene_dir, scene->uavs[u].video));
    EXPECT_TRUE(reader.ok());
    cv::Mat decoded;
    for (const TruthSample& t : *truth) {
      if (!(*reader)->read(&decoded)) {
        ADD_FAILURE() << "video shorter than its truth";
        break;
      }
      Eigen::Matrix3d shift = Eigen::Matrix3d::Identity();
      shift(0, 2) = shift_px;
      const Eigen::Matrix3d h = tex_from_ground * t.ground_from_cam * shift;
      cv::Mat hm, expected, valid;
      cv::eigen2cv(h, hm);
      if (supersample > 1) {
        // Sub-pixel (i, j) of a big image sits at image pixel ((i + 0.5) / s - 0.5, ...).
        const double s = supersample;
        Eigen::Matrix3d img_from_big;
        img_from_big << 1 / s, 0, 0.5 / s - 0.5, 0, 1 / s, 0.5 / s - 0.5, 0, 0, 1;
        cv::Mat hb, big;
        cv::eigen2cv(Eigen::Matrix3d(h * img_from_big), hb);
        cv::warpPerspective(texture, big, hb, decoded.size() * supersample, cv::INTER_LINEAR | cv::WARP_INVERSE_MAP);
        cv::resize(big, expected, decoded.size(), 0, 0, cv::INTER_AREA);
      } else {
        cv::warpPerspective(texture, expected, hm, decoded.size(), cv::INTER_LINEAR | cv::WARP_INVERSE_MAP);
      }
      cv::warpPerspective(ones, valid, hm, decoded.size(), cv::INTER_NEAREST | cv::WARP_INVERSE_MAP);
      cv::erode(valid, valid, cv::Mat(), cv::Point(-1, -1), 2);
      expected.convertTo(expected, CV_32FC3);
      cv::multiply(expected, gain, expected);
      cv::Mat d;
      decoded.convertTo(d, CV_32FC3);
      cv::Mat diff = d - expected;
      diff = diff.mul(diff);
      const double n = cv::countNonZero(valid);
      EXPECT_GT(n, 0.9 * static_cast<double>(valid.total()));
      const cv::Scalar sum = cv::sum(diff.setTo(cv::Scalar::all(0), valid == 0));
      const double mse = (sum[0] + sum[1] + sum[2]) / (3.0 * n);
      out.push_back(10.0 * std::log10(255.0 * 255.0 / std::max(mse, 1e-12)));
    }
  }
  return out;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

TEST(Simulator, TruthHomographiesMatchTheDecodedPixels) {
  // Full-size frames with every default disturbance (turbulence, wander, gains, noise).
  TempDir dir("sim_psnr");
  SimulatorOptions o;
  o.ground.texture_path = bundled_texture_path();
  o.formation.rows = 2;
  o.formation.cols = 2;
  o.seconds = 1.0;
  auto report = simulate_scene(o, dir.path().string(), quiet_run());
  ASSERT_TRUE(report.ok()) << report.status().message();
  EXPECT_EQ(report->frames_per_uav, 20);
  const std::vector<double> psnr = psnr_against_truth(dir.path().string());
  ASSERT_EQ(psnr.size(), 80u);
  const double worst = *std::min_element(psnr.begin(), psnr.end());
  std::printf("PSNR against truth over %zu frames: min %.2f dB, median %.2f dB\n", psnr.size(), worst, median(psnr));
  EXPECT_GT(worst, 30.0);
  // The check is sharp: the same comparison with the homography off by one pixel falls well below.
  const std::vector<double> shifted = psnr_against_truth(dir.path().string(), 1.0);
  std::printf("PSNR with a 1 px error: median %.2f dB\n", median(shifted));
  EXPECT_LT(median(shifted), median(psnr) - 6.0);
}

TEST(Simulator, TextureFinerThanTheImageIsFilteredNotAliased) {
  // At 45 m the default texture (1.7 cm) is 1.95 times finer than the image (3.3 cm): the mipmap must
  // act. Reference: each pixel the average of 4 x 4 sub-pixel samples.
  TempDir dir("sim_alias");
  SimulatorOptions o = one_uav_options(640, 512, false);
  o.formation.altitude_m = 45.0;
  o.seconds = 0.5;
  SimulateRunOptions run = quiet_run();
  run.video.crf = 12;  // finer detail per pixel: keep the codec's loss below the filtering's
  ASSERT_TRUE(simulate_scene(o, dir.path().string(), run).ok());
  const std::vector<double> filtered = psnr_against_truth(dir.path().string(), 0.0, 4);
  const std::vector<double> point_sampled = psnr_against_truth(dir.path().string(), 0.0, 1);
  std::printf("texture 1.95x finer than the image: PSNR vs 4x4 supersampled reference median %.2f dB "
              "(vs point-sampled bilinear: %.2f dB)\n", median(filtered), median(point_sampled));
  EXPECT_GT(*std::min_element(filtered.begin(), filtered.end()), 30.0);
  // The rendering is closer to the properly filtered reference than to plain bilinear sampling.
  EXPECT_GT(median(filtered), median(point_sampled) + 2.0);
}

TEST(Simulator, TruthPosesReproduceTheTruthHomographies) {
  TempDir dir("sim_pose");
  SimulatorOptions o;
  o.ground.texture_path = bundled_texture_path();
  o.formation.rows = 1;
  o.formation.cols = 3;
  o.seconds = 2.0;
  o.motion.wind_deg = 4.0;
  SimulateRunOptions run = quiet_run();
  run.write_video = false;
  ASSERT_TRUE(simulate_scene(o, dir.path().string(), run).ok());
  auto calibration = read_calibration(dir.file("camera.yaml"));
  ASSERT_TRUE(calibration.ok());
  for (const char* id : {"uav00", "uav01", "uav02"}) {
    auto truth = read_truth_csv(dir.file(std::string("truth/") + id + ".csv"));
    ASSERT_TRUE(truth.ok()) << truth.status().message();
    ASSERT_EQ(truth->size(), 40u);
    for (const TruthSample& t : *truth) {
      CameraPose pose;
      pose.position = t.position;
      pose.enu_from_cam = enu_from_camera(t.attitude, calibration->body_from_camera);
      const Eigen::Matrix3d g = ground_from_cam(calibration->intrinsics.camera_matrix, pose);
      EXPECT_LT((g - t.ground_from_cam).norm() / g.norm(), 1e-7);
    }
  }
}

// White errors alone: each channel has its configured spread, and consecutive frames are independent
// (their difference spreads sqrt(2) times as much, where a correlated error barely moves in 0.2 s).
TEST(Simulator, WhiteTelemetryErrorsAreIndependentPerFrame) {
  TempDir dir("sim_white");
  SimulatorOptions o;
  o.ground.texture_path = bundled_texture_path();
  o.formation.rows = 2;
  o.formation.cols = 4;
  o.seconds = 120.0;
  o.fps = 5.0;
  o.errors = SensorErrorOptions{};
  o.errors.gps_error_m = o.errors.altitude_noise_m = o.errors.attitude_noise_deg = o.errors.yaw_noise_deg = 0.0;
  o.errors.gps_white_m = 1.5;
  o.errors.altitude_white_m = 0.3;
  o.errors.attitude_white_deg = 0.5;
  o.errors.yaw_white_deg = 0.7;
  ASSERT_TRUE(simulate_telemetry(o, dir).ok());
  double sq[4] = {}, dsq[4] = {};
  int n = 0, dn = 0;
  double last[4] = {};
  ASSERT_TRUE(for_each_row(dir, [&](size_t, size_t i, const TelemetrySample& s, const TruthSample& t,
                                    const LocalEnu& enu, const Geodetic& ref) {
    const Eigen::Vector3d reported = enu.enu_from_geodetic({s.lat_deg, s.lon_deg, ref.alt_m});
    const double e[4] = {reported.x() - t.position.x(), s.alt_agl_m - t.position.z(),
                         s.attitude.roll_deg - t.attitude.roll_deg, wrap_degrees(s.attitude.yaw_deg - t.attitude.yaw_deg)};
    for (int c = 0; c < 4; ++c) {
      sq[c] += e[c] * e[c];
      if (i > 0) dsq[c] += (e[c] - last[c]) * (e[c] - last[c]);
      last[c] = e[c];
    }
    ++n;
    dn += i > 0;
  }));
  const double sigma[4] = {1.5, 0.3, 0.5, 0.7};
  for (int c = 0; c < 4; ++c) {
    EXPECT_NEAR(std::sqrt(sq[c] / n), sigma[c], 0.08 * sigma[c]) << c;
    EXPECT_NEAR(std::sqrt(dsq[c] / dn), std::sqrt(2.0) * sigma[c], 0.1 * sigma[c]) << c;
  }
}

TEST(Simulator, TelemetryErrorsHaveTheConfiguredStatistics) {
  // 64 UAVs for 10 minutes at 5 Hz, telemetry only; distinct values so that a swapped option shows.
  TempDir dir("sim_stats");
  SimulatorOptions o;
  o.ground.texture_path = bundled_texture_path();
  o.formation.rows = 8;
  o.formation.cols = 8;
  o.seconds = 600.0;
  o.fps = 5.0;
  o.motion.wind_deg = 3.0;
  o.motion.yaw_wander_deg = 2.5;
  o.motion.position_wander_m = 0.4;
  o.errors.gps_error_m = 2.0;
  o.errors.altitude_noise_m = 0.3;
  o.errors.attitude_noise_deg = 0.5;
  o.errors.yaw_noise_deg = 1.5;
  o.errors.time_offset_ms = 25.0;
  struct Acc {
    double sum = 0, sum_sq = 0;
    int n = 0;
    void add(double v) { sum += v, sum_sq += v * v, ++n; }
    double rms() const { return std::sqrt(sum_sq / n); }
    double mean() const { return sum / n; }
  } gps_e, gps_n, alt, roll_err, pitch_err, yaw_err, roll, pitch, yaw_wander, wander_e;
  ASSERT_TRUE(simulate_telemetry(o, dir).ok());
  auto truth_json = read_scene_truth(dir.path().string());
  ASSERT_TRUE(truth_json.ok());
  std::set<size_t> uavs;
  ASSERT_TRUE(for_each_row(dir, [&](size_t u, size_t i, const TelemetrySample& s, const TruthSample& t,
                                    const LocalEnu& enu, const Geodetic& ref) {
    uavs.insert(u);
    const double slot_e = (*truth_json)["uavs"][u]["slot_enu_m"][0];
    const int64_t offset = (*truth_json)["uavs"][u]["time_offset_us"];
    EXPECT_LE(std::abs(offset), 25000);
    ASSERT_EQ(s.t_us, t.t_us);
    EXPECT_EQ(s.t_us, o.start_time_us + static_cast<int64_t>(i) * 200000 + offset);
    const Eigen::Vector3d reported = enu.enu_from_geodetic({s.lat_deg, s.lon_deg, ref.alt_m + s.alt_agl_m});
    gps_e.add(reported.x() - t.position.x());
    gps_n.add(reported.y() - t.position.y());
    alt.add(s.alt_agl_m - t.position.z());
    roll_err.add(s.attitude.roll_deg - t.attitude.roll_deg);
    pitch_err.add(s.attitude.pitch_deg - t.attitude.pitch_deg);
    yaw_err.add(wrap_degrees(s.attitude.yaw_deg - t.attitude.yaw_deg));
    roll.add(t.attitude.roll_deg);
    pitch.add(t.attitude.pitch_deg);
    yaw_wander.add(wrap_degrees(t.attitude.yaw_deg));
    wander_e.add(t.position.x() - slot_e);
  }));
  EXPECT_EQ(uavs.size(), 64u);
  auto expect_stat = [](const Acc& a, double sigma, const char* name) {
    std::printf("%-22s rms %.4f (configured %.4f), mean %+.4f\n", name, a.rms(), sigma, a.mean());
    EXPECT_NEAR(a.rms(), sigma, 0.12 * sigma) << name;
    EXPECT_LT(std::abs(a.mean()), 0.25 * sigma) << name;
  };
  expect_stat(gps_e, 2.0, "gps east error (m)");
  expect_stat(gps_n, 2.0, "gps north error (m)");
  expect_stat(alt, 0.3, "altitude error (m)");
  expect_stat(roll_err, 0.5, "roll error (deg)");
  expect_stat(pitch_err, 0.5, "pitch error (deg)");
  expect_stat(yaw_err, 1.5, "yaw error (deg)");
  expect_stat(roll, 3.0, "true roll (deg)");
  expect_stat(pitch, 3.0, "true pitch (deg)");
  expect_stat(yaw_wander, 2.5, "true yaw wander (deg)");
  expect_stat(wander_e, 0.4, "true east wander (m)");
}

TEST(Simulator, SameSeedSameBytesOtherSeedOtherScene) {
  SimulatorOptions o;
  o.ground.texture_path = bundled_texture_path();
  o.formation.rows = 1;
  o.formation.cols = 2;
  o.camera.width = 320;
  o.camera.height = 256;
  o.seconds = 0.5;
  o.ground.objects = 2;
  TempDir a("sim_det_a"), b("sim_det_b"), c("sim_det_c");
  SimulateRunOptions run = quiet_run();
  run.threads = 2;
  ASSERT_TRUE(simulate_scene(o, a.path().string(), run).ok());
  run.threads = 1;  // and the thread count does not matter
  ASSERT_TRUE(simulate_scene(o, b.path().string(), run).ok());
  for (const char* f : {"uav00.mp4", "uav01.mp4", "uav00.csv", "truth/uav01.csv", "truth/objects.csv", "scene.json"}) {
    EXPECT_EQ(slurp(a.file(f)), slurp(b.file(f))) << f;
  }
  o.seed = 99;
  ASSERT_TRUE(simulate_scene(o, c.path().string(), run).ok());
  EXPECT_NE(slurp(a.file("uav00.csv")), slurp(c.file("uav00.csv")));
  EXPECT_NE(slurp(a.file("uav00.mp4")), slurp(c.file("uav00.mp4")));
}

TEST(Simulator, UniformTerrainIsTextureless) {
  TempDir dir("sim_uniform");
  SimulatorOptions o = one_uav_options(320, 256, false);
  o.ground.surface = Surface::kUniform;
  o.seconds = 0.25;
  ASSERT_TRUE(simulate_scene(o, dir.path().string(), quiet_run()).ok());
  auto reader = VideoReader::open(dir.file("uav00.mp4"));
  ASSERT_TRUE(reader.ok());
  cv::Mat frame, grey;
  int frames = 0;
  while ((*reader)->read(&frame)) {
    cv::cvtColor(frame, grey, cv::COLOR_BGR2GRAY);
    cv::Scalar mean, stddev;
    cv::meanStdDev(grey, mean, stddev);
    EXPECT_LT(stddev[0], 2.0);  // only sensor noise left
    EXPECT_GT(mean[0], 20.0);   // and not the fill colour
    ++frames;
  }
  EXPECT_EQ(frames, 5);
}

// Provoked failures: exactly the listed frames of the listed UAV lose their texture (flat) or their
// detail (blur); the others are untouched; the same seed gives the same bursts.
TEST(Simulator, FailureBurstsSpoilExactlyTheirFrames) {
  for (FailureKind kind : {FailureKind::kFlat, FailureKind::kBlur}) {
    TempDir dir("sim_fail");
    SimulatorOptions o = one_uav_options(320, 256, false);
    o.formation.cols = 2;
    o.seconds = 1.0;
    o.failures.bursts = 2;
    o.failures.burst_frames = 3;
    o.failures.kind = kind;
    ASSERT_TRUE(simulate_scene(o, dir.path().string(), quiet_run()).ok());
    const auto bursts = o.failure_bursts();
    ASSERT_EQ(bursts.size(), 2u);
    auto truth = read_scene_truth(dir.path().string());
    ASSERT_TRUE(truth.ok());
    ASSERT_EQ((*truth)["failures"].size(), 2u);
    EXPECT_EQ((*truth)["failures"][0]["first_frame"], bursts[0].first_frame);
    for (int uav = 0; uav < 2; ++uav) {
      auto reader = VideoReader::open(dir.file("uav0" + std::to_string(uav) + ".mp4"));
      ASSERT_TRUE(reader.ok());
      cv::Mat frame, grey, lap;
      for (int f = 0; (*reader)->read(&frame); ++f) {
        bool spoiled = false;
        for (const FailureBurst& b : bursts) spoiled |= b.uav == uav && f >= b.first_frame && f < b.first_frame + b.frames;
        cv::cvtColor(frame, grey, cv::COLOR_BGR2GRAY);
        cv::Laplacian(grey, lap, CV_32F);
        cv::Scalar mean, detail;
        cv::meanStdDev(lap, mean, detail);
        // Fine detail (Laplacian std): the texture has plenty, flat or blurred frames almost none.
        if (spoiled) {
          EXPECT_LT(detail[0], 3.0) << "uav " << uav << " frame " << f;
        } else {
          EXPECT_GT(detail[0], 6.0) << "uav " << uav << " frame " << f;
        }
      }
    }
  }
  // Another seed, other bursts; every burst inside the recording.
  SimulatorOptions o;
  o.failures.bursts = 3;
  SimulatorOptions other = o;
  other.seed = 2;
  auto key = [](const SimulatorOptions& x) {
    std::vector<std::pair<int, int>> k;
    for (const FailureBurst& b : x.failure_bursts()) {
      EXPECT_LE(b.first_frame + b.frames, x.frame_count());
      k.emplace_back(b.uav, b.first_frame);
    }
    return k;
  };
  EXPECT_NE(key(o), key(other));
}

TEST(Simulator, RefusesBadInputWithClearErrors) {
  TempDir dir("sim_bad");
  SimulatorOptions o;
  o.ground.texture_path = bundled_texture_path();
  o.formation.overlap = 1.5;
  auto bad = simulate_scene(o, dir.file("a"), quiet_run());
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("formation.overlap = 1.5"), std::string::npos) << bad.status().message();
  EXPECT_FALSE(fs::exists(dir.file("a")));  // nothing written for refused options

  o = SimulatorOptions();
  o.ground.texture_path = dir.file("no_such_texture.png");
  auto missing = simulate_scene(o, dir.file("b"), quiet_run());
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.status().message().find("no_such_texture.png"), std::string::npos);

  // A directory with other files is never written into; an earlier scene only with overwrite.
  dir.write("c_file", "precious");
  fs::create_directories(dir.file("c"));
  std::ofstream(dir.file("c/notes.txt")) << "keep me";
  o = one_uav_options(64, 64, false);
  o.seconds = 0.1;
  auto foreign = simulate_scene(o, dir.file("c"), quiet_run());
  ASSERT_FALSE(foreign.ok());
  EXPECT_NE(foreign.status().message().find("not empty"), std::string::npos);
  EXPECT_EQ(slurp(dir.file("c/notes.txt")), "keep me");
  auto not_dir = simulate_scene(o, dir.file("c_file"), quiet_run());
  EXPECT_FALSE(not_dir.ok());

  ASSERT_TRUE(simulate_scene(o, dir.file("d"), quiet_run()).ok());
  auto again = simulate_scene(o, dir.file("d"), quiet_run());
  ASSERT_FALSE(again.ok());
  EXPECT_NE(again.status().message().find("--force"), std::string::npos);
  SimulateRunOptions run = quiet_run();
  run.overwrite = true;
  EXPECT_TRUE(simulate_scene(o, dir.file("d"), run).ok());
}

TEST(Simulator, CancelledRunLeavesNoSceneJson) {
  TempDir dir("sim_cancel");
  const SimulatorOptions o = one_uav_options(64, 64, false);
  std::atomic<bool> cancel{true};
  SimulateRunOptions run = quiet_run();
  run.cancel = &cancel;
  auto r = simulate_scene(o, dir.file("x"), run);
  ASSERT_TRUE(r.ok());
  EXPECT_TRUE(r->cancelled);
  EXPECT_FALSE(fs::exists(dir.file("x/scene.json")));
}

}  // namespace
}  // namespace skystitch
