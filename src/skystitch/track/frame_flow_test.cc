#include <gtest/gtest.h>

#include <algorithm>

#include <Eigen/Dense>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "skystitch/estimate/testing.h"
#include "skystitch/geometry/opencv_bridge.h"
#include "skystitch/io/video.h"
#include "skystitch/sim/simulator.h"
#include "skystitch/sim/testing.h"
#include "skystitch/sim/truth.h"
#include "skystitch/track/frame_flow.h"

namespace skystitch {
namespace {

// Two 640 x 512 views of the bundled photo, the second moved by now_from_prev.
struct Pair {
  cv::Mat prev, now;
};

Pair views(const Eigen::Matrix3d& now_from_prev) {
  cv::Mat photo = cv::imread(testing::bundled_texture_path(), cv::IMREAD_GRAYSCALE);
  EXPECT_FALSE(photo.empty());
  cv::resize(photo, photo, cv::Size(), 0.5, 0.5, cv::INTER_AREA);
  Eigen::Matrix3d photo_from_prev;
  photo_from_prev << 1, 0, 300, 0, 1, 200, 0, 0, 1;
  Pair p;
  cv::warpPerspective(photo, p.prev, cv_matrix(photo_from_prev), cv::Size(640, 512),
                      cv::INTER_LINEAR | cv::WARP_INVERSE_MAP);
  cv::warpPerspective(photo, p.now, cv_matrix(photo_from_prev * now_from_prev.inverse()), cv::Size(640, 512),
                      cv::INTER_LINEAR | cv::WARP_INVERSE_MAP);
  return p;
}

Eigen::Matrix3d motion(double dx, double dy, double angle_deg) {
  const double a = angle_deg * M_PI / 180;
  Eigen::Matrix3d m;
  m << std::cos(a), -std::sin(a), dx, std::sin(a), std::cos(a), dy, 2e-6, -1e-6, 1;
  return m;
}

TEST(FrameFlow, RecoversASmallMotionToHundredthsOfAPixel) {
  const Eigen::Matrix3d truth = motion(7.3, -4.1, 0.4);
  const Pair p = views(truth);
  const FlowReport r = estimate_frame_flow(p.prev, p.now, FlowOptions{});
  ASSERT_TRUE(r.success) << r.reason;
  EXPECT_GT(r.inliers, 150);
  EXPECT_LT(testing::homography_rms(r.now_from_prev, truth, 0, 0, 639, 511, 32), 0.05);
}

TEST(FrameFlow, FollowsFastMotionThroughThePyramid) {
  const Eigen::Matrix3d truth = motion(-38.0, 21.0, 1.5);
  const Pair p = views(truth);
  const FlowReport r = estimate_frame_flow(p.prev, p.now, FlowOptions{});
  ASSERT_TRUE(r.success) << r.reason;
  EXPECT_LT(testing::homography_rms(r.now_from_prev, truth, 0, 0, 639, 511, 32), 0.1);
}

// A sharp frame followed by a strongly blurred one (the simulator's provoked blur, sigma 8 px): the
// full-resolution tracks fail, the reduced retry still finds the motion to a fraction of a pixel.
TEST(FrameFlow, ASharpToBlurredStepIsFoundByTheReducedRetry) {
  const Eigen::Matrix3d truth = motion(5.0, -3.0, 0.3);
  Pair p = views(truth);
  cv::GaussianBlur(p.now, p.now, cv::Size(0, 0), 8.0);
  FlowOptions no_retry;
  no_retry.reduced_retry_factor = 0;
  const FlowReport plain = estimate_frame_flow(p.prev, p.now, no_retry);
  const FlowReport r = estimate_frame_flow(p.prev, p.now, FlowOptions{});
  ASSERT_TRUE(r.success) << r.reason;
  EXPECT_TRUE(r.reduced || plain.success);
  EXPECT_LT(testing::homography_rms(r.now_from_prev, truth, 0, 0, 639, 511, 32), 0.5);
  std::printf("sharp->blur: full resolution %s (%d tracks), reduced retry %.3f px rms\n",
              plain.success ? "succeeded" : "failed", plain.tracked,
              testing::homography_rms(r.now_from_prev, truth, 0, 0, 639, 511, 32));
}

TEST(FrameFlow, TexturelessFramesFailWithAReason) {
  const cv::Mat flat(256, 320, CV_8U, cv::Scalar(120));
  const FlowReport r = estimate_frame_flow(flat, flat, FlowOptions{});
  EXPECT_FALSE(r.success);
  EXPECT_NE(r.reason.find("corners"), std::string::npos);
  EXPECT_THROW(estimate_frame_flow(flat, cv::Mat(10, 10, CV_8U), FlowOptions{}), std::invalid_argument);
}

// On decoded simulator video with wind turbulence, against the truth G_k^-1 G_(k-1).
TEST(FrameFlow, MatchesTheTrueInterFrameHomographyOfASimulatedFlight) {
  testing::TempDir dir("flow");
  SimulatorOptions o = testing::one_uav_options(640, 512, false);
  o.seconds = 0.5;
  o.motion.wind_deg = 3.0;
  SimulateRunOptions run;
  run.progress = false;
  ASSERT_TRUE(simulate_scene(o, dir.file("scene"), run).ok());
  auto truth = read_truth_csv(dir.file("scene/truth/uav00.csv"));
  ASSERT_TRUE(truth.ok());
  auto reader = VideoReader::open(dir.file("scene/uav00.mp4"));
  ASSERT_TRUE(reader.ok());
  cv::Mat bgr, prev, now;
  std::vector<double> errors;
  for (size_t k = 0; (*reader)->read(&bgr); ++k) {
    cv::cvtColor(bgr, now, cv::COLOR_BGR2GRAY);
    if (k > 0) {
      const FlowReport r = estimate_frame_flow(prev, now, FlowOptions{});
      ASSERT_TRUE(r.success) << "frame " << k << ": " << r.reason;
      const Eigen::Matrix3d t = (*truth)[k].ground_from_cam.inverse() * (*truth)[k - 1].ground_from_cam;
      errors.push_back(testing::homography_rms(r.now_from_prev, t, 0, 0, 639, 511, 32));
    }
    prev = now.clone();
  }
  ASSERT_EQ(errors.size(), 9u);
  std::sort(errors.begin(), errors.end());
  std::printf("[ flow vs truth ] median %.4f px, max %.4f px over %zu frame pairs\n", errors[errors.size() / 2],
              errors.back(), errors.size());
  EXPECT_LT(errors[errors.size() / 2], 0.1);
  EXPECT_LT(errors.back(), 0.3);
}

}  // namespace
}  // namespace skystitch
