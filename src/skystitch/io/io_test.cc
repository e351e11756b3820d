#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "skystitch/io/scene.h"
#include "skystitch/io/video.h"
#include "skystitch/util/testing.h"

namespace skystitch {
namespace {

namespace fs = std::filesystem;

class IoFiles : public ::testing::Test {
 protected:
  skystitch::testing::TempDir tmp_{"io"};
  const fs::path& dir_ = tmp_.path();
};

cv::Mat test_frame(int w, int h, int k) {
  cv::Mat img(h, w, CV_8UC3);
  cv::RNG rng(1234 + k);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      img.at<cv::Vec3b>(y, x) = cv::Vec3b(static_cast<uchar>((x * 2 + k * 3) % 256), static_cast<uchar>((y * 3) % 256),
                                          static_cast<uchar>(((x + y) / 2) % 256));
    }
  }
  cv::GaussianBlur(img, img, cv::Size(5, 5), 1.0);
  cv::circle(img, cv::Point(40 + k * 4, 60), 20, cv::Scalar(255, 255, 255), -1);
  return img;
}

// Luma PSNR: 4:2:0 video halves the chroma resolution, so colour edges of the test pattern are
// expected to blur; the luma must come back faithfully.
double psnr(const cv::Mat& a, const cv::Mat& b) {
  cv::Mat ga, gb;
  cv::cvtColor(a, ga, cv::COLOR_BGR2GRAY);
  cv::cvtColor(b, gb, cv::COLOR_BGR2GRAY);
  return cv::PSNR(ga, gb);
}

TEST_F(IoFiles, H264RoundTripIsFaithful) {
  const std::string path = (dir_ / "v.mp4").string();
  VideoWriterOptions opt;
  opt.fps = 20;
  {
    auto w = VideoWriter::open(path, 320, 240, opt);
    ASSERT_TRUE(w.ok()) << w.status().message();
    for (int k = 0; k < 25; ++k) ASSERT_TRUE((*w)->write(test_frame(320, 240, k)).ok());
    ASSERT_TRUE((*w)->close().ok());
    EXPECT_EQ((*w)->frames_written(), 25);
  }
  auto r = VideoReader::open(path);
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ((*r)->width(), 320);
  EXPECT_EQ((*r)->height(), 240);
  EXPECT_NEAR((*r)->fps(), 20.0, 1e-6);
  cv::Mat frame;
  int k = 0;
  while ((*r)->read(&frame)) {
    ASSERT_LT(k, 25);
    EXPECT_GT(psnr(frame, test_frame(320, 240, k)), 35.0) << "frame " << k;
    ++k;
  }
  EXPECT_EQ(k, 25);  // one frame out per frame in, in order
  EXPECT_EQ((*r)->corrupt_packets(), 0);
}

TEST_F(IoFiles, WriterRefusesBadSizesAndReaderBadFiles) {
  VideoWriterOptions opt;
  EXPECT_FALSE(VideoWriter::open((dir_ / "odd.mp4").string(), 321, 240, opt).ok());
  auto w = VideoWriter::open((dir_ / "ok.mp4").string(), 64, 64, opt);
  ASSERT_TRUE(w.ok());
  EXPECT_FALSE((*w)->write(cv::Mat(32, 32, CV_8UC3)).ok());

  auto missing = VideoReader::open((dir_ / "missing.mp4").string());
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.status().message().find("missing.mp4"), std::string::npos);
  const std::string junk = (dir_ / "junk.mp4").string();
  std::ofstream(junk) << std::string(5000, 'x');
  EXPECT_FALSE(VideoReader::open(junk).ok());
}

TEST_F(IoFiles, TruncatedVideoDecodesWhatIsThereWithoutCrashing) {
  const std::string path = (dir_ / "t.ts").string();  // MPEG-TS survives truncation
  {
    auto w = VideoWriter::open(path, 160, 120, VideoWriterOptions{});
    ASSERT_TRUE(w.ok()) << w.status().message();
    for (int k = 0; k < 40; ++k) ASSERT_TRUE((*w)->write(test_frame(160, 120, k)).ok());
  }
  const auto size = fs::file_size(path);
  fs::resize_file(path, size / 2);
  // Flip bytes in the middle as well.
  {
    std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(static_cast<std::streamoff>(size / 4));
    const std::string garbage(400, '\x5a');
    f.write(garbage.data(), static_cast<std::streamsize>(garbage.size()));
  }
  auto r = VideoReader::open(path);
  ASSERT_TRUE(r.ok()) << r.status().message();
  cv::Mat frame;
  int frames = 0;
  while ((*r)->read(&frame)) ++frames;
  EXPECT_GT(frames, 5);
  EXPECT_LT(frames, 40);
}

TEST_F(IoFiles, SceneJsonRoundTripKeepsExtraKeys) {
  SceneInfo s;
  s.reference = {1.2966, 103.7764, 0.0};
  s.fps = 20;
  s.uavs.push_back({"uav00", "uav00.mp4", "uav00.csv", "camera.yaml"});
  s.uavs.push_back({"uav01", "uav01.mp4", "uav01.csv", "camera.yaml"});
  s.extra["generator"] = "test";
  ASSERT_TRUE(write_scene(dir_.string(), s).ok());
  auto back = read_scene(dir_.string());
  ASSERT_TRUE(back.ok()) << back.status().message();
  EXPECT_EQ(back->uavs.size(), 2u);
  EXPECT_EQ(back->uavs[1].id, "uav01");
  EXPECT_DOUBLE_EQ(back->reference.lat_deg, 1.2966);
  EXPECT_EQ(back->extra["generator"], "test");
  {
    std::ifstream in(dir_ / "scene.json");
    const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    EXPECT_NE(text.find("\"fps\": 20,"), std::string::npos) << text;  // written as the format shows it
  }
  EXPECT_EQ(SceneInfo::resolve("/a/b", "c.mp4"), "/a/b/c.mp4");
  EXPECT_EQ(SceneInfo::resolve("/a/b", "/x/c.mp4"), "/x/c.mp4");

  std::ofstream(dir_ / "scene.json") << R"({"reference": {"lat_deg": 1, "lon_deg": 2, "alt_m": 0}, "fps": 20,
    "uavs": [{"id": "a", "video": "a.mp4", "telemetry": "a.csv", "calibration": "c.yaml"},
             {"id": "a", "video": "b.mp4", "telemetry": "b.csv", "calibration": "c.yaml"}]})";
  auto dup = read_scene(dir_.string());
  ASSERT_FALSE(dup.ok());
  EXPECT_NE(dup.status().message().find("duplicate id"), std::string::npos);
  std::ofstream(dir_ / "scene.json") << R"({"reference": {"lat_deg": 1, "lon_deg": 2}, "fps": 20, "uavs": []})";
  auto no_alt = read_scene(dir_.string());
  ASSERT_FALSE(no_alt.ok());
  EXPECT_NE(no_alt.status().message().find("alt_m"), std::string::npos);
  std::ofstream(dir_ / "scene.json") << "{ not json";
  EXPECT_FALSE(read_scene(dir_.string()).ok());
}

}  // namespace
}  // namespace skystitch
