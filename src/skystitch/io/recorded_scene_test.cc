// A recorded scene opened once, and a UAV's recording read by capture time and frame by frame.
#include "skystitch/io/recorded_scene.h"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>

#include "skystitch/geometry/camera.h"
#include "skystitch/util/testing.h"

namespace skystitch {
namespace {

namespace fs = std::filesystem;
constexpr int64_t kT0 = 1767225600000000LL;
constexpr int64_t kPeriod = 50000;

// Frame k is a flat grey of level 20 k, so a decoded frame says which it is.
int level_of(const cv::Mat& image) { return static_cast<int>(std::lround(cv::mean(image)[1] / 20.0)); }

class RecordedSceneFiles : public ::testing::Test {
 protected:
  // A one-UAV scene of 10 frames: row 3 holds NaN telemetry, frame 6 has no row.
  void SetUp() override {
    CameraCalibration c;
    c.intrinsics = intrinsics_from_diagonal_fov(64, 48, 60.0);
    ASSERT_TRUE(write_calibration(file("camera.yaml"), c).ok());
    VideoWriterOptions vo;
    vo.crf = 0;
    auto w = VideoWriter::open(file("uav00.mp4"), 64, 48, vo);
    ASSERT_TRUE(w.ok()) << w.status().message();
    for (int k = 0; k < 10; ++k) ASSERT_TRUE((*w)->write(cv::Mat(48, 64, CV_8UC3, cv::Scalar::all(20 * k))).ok());
    ASSERT_TRUE((*w)->close().ok());
    std::vector<TelemetrySample> rows;
    for (int k = 0; k < 10; ++k) {
      if (k == 6) continue;
      TelemetrySample t;
      t.frame = k;
      t.t_us = kT0 + k * kPeriod;
      t.lat_deg = 1.3 + 1e-6 * k;
      t.lon_deg = 103.7;
      t.alt_agl_m = 20;
      if (k == 3) t.lat_deg = std::numeric_limits<double>::quiet_NaN();
      rows.push_back(t);
    }
    ASSERT_TRUE(write_telemetry_csv(file("uav00.csv"), rows).ok());
    write_scene_json(20);
  }
  void write_scene_json(double fps, const std::string& video = "uav00.mp4") {
    SceneInfo s;
    s.reference = {1.3, 103.7, 0.0};
    s.fps = fps;
    s.uavs.push_back({"uav00", video, "uav00.csv", "camera.yaml"});
    ASSERT_TRUE(write_scene(dir(), s).ok());
  }
  std::string dir() const { return tmp_.path().string(); }
  std::string file(const std::string& name) const { return tmp_.file(name); }
  skystitch::testing::TempDir tmp_{"recorded"};
};

TEST_F(RecordedSceneFiles, ReadsByCaptureTimeHoldingNanRowsAndSkippingGaps) {
  auto scene = RecordedScene::open(dir());
  ASSERT_TRUE(scene.ok()) << scene.status().message();
  ASSERT_EQ(scene->uavs().size(), 1u);
  EXPECT_EQ(scene->ids(), "uav00");
  auto reader = UavRecordingReader::open(scene->uavs()[0]);
  ASSERT_TRUE(reader.ok()) << reader.status().message();
  std::vector<int> seen;
  for (int k = 0; k < 10; ++k) {
    RecordedFrame f;
    const auto at = (*reader)->frame_at(kT0 + k * kPeriod + 3000, kPeriod / 2, 1'000'000, &f);  // 3 ms late
    if (k == 6) {
      EXPECT_EQ(at, UavRecordingReader::At::kNoRow);  // no row within 25 ms
      continue;
    }
    ASSERT_EQ(at, UavRecordingReader::At::kFrame) << k;
    EXPECT_EQ(f.frame, k);
    EXPECT_EQ(level_of(f.image), k) << "the frame decoded is the row's";
    EXPECT_EQ(f.telemetry_held, k == 3);
    EXPECT_TRUE(f.telemetry.is_finite()) << k;  // row 3 took row 2's values
    if (k == 3) {
      EXPECT_DOUBLE_EQ(f.telemetry.lat_deg, 1.3 + 2e-6);
    }
    seen.push_back(k);
    // The same row again at a nearby instant is not a new frame.
    EXPECT_EQ((*reader)->frame_at(kT0 + k * kPeriod + 5000, kPeriod / 2, 1'000'000, &f), UavRecordingReader::At::kRepeat);
  }
  EXPECT_EQ(seen, (std::vector<int>{0, 1, 2, 3, 4, 5, 7, 8, 9}));
  // Without a hold, the NaN row stays NaN.
  auto strict = UavRecordingReader::open(scene->uavs()[0]);
  RecordedFrame f;
  for (int k = 0; k <= 3; ++k) ASSERT_EQ((*strict)->frame_at(kT0 + k * kPeriod, kPeriod / 2, 0, &f), UavRecordingReader::At::kFrame);
  EXPECT_FALSE(f.telemetry.is_finite());
  EXPECT_FALSE(f.telemetry_held);
}

TEST_F(RecordedSceneFiles, ReadsFrameByFrameSkippingFramesWithoutUsableTelemetry) {
  auto scene = RecordedScene::open(dir(), {true, "uav00"});
  ASSERT_TRUE(scene.ok()) << scene.status().message();
  auto reader = UavRecordingReader::open(scene->uavs()[0]);
  ASSERT_TRUE(reader.ok());
  std::vector<int> frames;
  RecordedFrame f;
  while ((*reader)->next(&f)) {
    EXPECT_EQ(level_of(f.image), f.frame);
    frames.push_back(static_cast<int>(f.frame));
  }
  EXPECT_EQ(frames, (std::vector<int>{0, 1, 2, 4, 5, 7, 8, 9}));  // 3: NaN row, 6: no row
  EXPECT_EQ((*reader)->without_telemetry(), 2);
  EXPECT_TRUE((*reader)->ended());
  ASSERT_TRUE((*reader)->restart().ok());
  ASSERT_TRUE((*reader)->next(&f));
  EXPECT_EQ(f.frame, 0);
}

TEST_F(RecordedSceneFiles, BadScenesAreErrorsNamingTheFile) {
  auto expect_error = [&](const std::string& needle) {
    auto s = RecordedScene::open(dir());
    ASSERT_FALSE(s.ok()) << needle;
    EXPECT_NE(s.status().message().find(needle), std::string::npos) << s.status().message();
  };
  write_scene_json(3000000);  // a frame period under a microsecond once divided it by zero
  expect_error("'fps' is 3000000");
  write_scene_json(20, kNotRendered);
  expect_error("--no-video");
  EXPECT_TRUE(RecordedScene::open(dir(), {false, ""}).ok());  // eval and the live station need no video
  write_scene_json(20);
  auto other = RecordedScene::open(dir(), {true, "uav07"});
  ASSERT_FALSE(other.ok());
  EXPECT_NE(other.status().message().find("it has: uav00"), std::string::npos) << other.status().message();
  std::ofstream(file("camera.yaml")) << "%YAML:1.0\n--";
  expect_error("camera.yaml");
  CameraCalibration wrong;
  wrong.intrinsics = intrinsics_from_diagonal_fov(80, 48, 60.0);
  ASSERT_TRUE(write_calibration(file("camera.yaml"), wrong).ok());
  auto scene = RecordedScene::open(dir());
  ASSERT_TRUE(scene.ok());
  auto reader = UavRecordingReader::open(scene->uavs()[0]);
  ASSERT_FALSE(reader.ok());
  EXPECT_NE(reader.status().message().find("uav00.mp4: frames are 64x48 but the calibration says 80x48"),
            std::string::npos)
      << reader.status().message();
  std::ofstream(file("uav00.csv")) << kTelemetryCsvHeaderV1 << "\n0," << kT0 << ",1,2,20,0,0,0\n1," << kT0
                                    << ",1,2,20,0,0,0\n";
  expect_error("frame 1: t_us does not increase");
}

}  // namespace
}  // namespace skystitch
