#include <gtest/gtest.h>

#include <Eigen/Dense>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "skystitch/estimate/subpixel.h"
#include "skystitch/estimate/testing.h"
#include "skystitch/geometry/homography.h"
#include "skystitch/geometry/opencv_bridge.h"
#include "skystitch/util/testing.h"

namespace skystitch {
namespace {

// Two 640 x 600 views of the bundled aerial photo; j = i shifted and rotated, with a gain step.
TEST(Subpixel, RefinesAPixelOffHomographyToAFewHundredths) {
  const std::string path = testing::source_data_dir() + "/brighton_DJI_0018.jpg";
  cv::Mat photo = cv::imread(path, cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(photo.empty()) << path;
  cv::resize(photo, photo, cv::Size(), 0.5, 0.5, cv::INTER_AREA);
  Eigen::Matrix3d photo_from_i;
  photo_from_i << 1, 0, 200, 0, 1, 150, 0, 0, 1;
  const double a = 0.05;
  Eigen::Matrix3d j_from_i;  // truth
  j_from_i << std::cos(a), -std::sin(a), -250.3, std::sin(a), std::cos(a), 20.7, 1e-5, 0, 1;
  const Eigen::Matrix3d photo_from_j = photo_from_i * j_from_i.inverse();
  cv::Mat gi, gj;
  cv::warpPerspective(photo, gi, cv_matrix(photo_from_i), cv::Size(640, 600), cv::INTER_LINEAR | cv::WARP_INVERSE_MAP);
  cv::warpPerspective(photo, gj, cv_matrix(photo_from_j), cv::Size(640, 600), cv::INTER_LINEAR | cv::WARP_INVERSE_MAP);
  gj.convertTo(gj, CV_8U, 0.85, 5);  // another camera's exposure

  Eigen::Matrix3d start = j_from_i;
  start(0, 2) += 0.9;
  start(1, 2) -= 0.7;
  start(0, 0) += 4e-4;
  ASSERT_GT(testing::homography_rms(start, j_from_i, 300, 100, 620, 500, 40), 0.8);
  const SubpixelReport r = refine_subpixel(gi, gj, start, {}, SubpixelOptions{});
  ASSERT_TRUE(r.success) << r.reason;
  EXPECT_GE(r.used, 40);
  EXPECT_LT(testing::homography_rms(r.cam_j_from_cam_i, j_from_i, 300, 100, 620, 500, 40), 0.06);
  EXPECT_GT(r.median_shift_px, 0.4);
}

TEST(Subpixel, FlatImagesKeepTheInputAndSayWhy) {
  cv::Mat flat(400, 400, CV_8U, cv::Scalar(128));
  Eigen::Matrix3d h = Eigen::Matrix3d::Identity();
  h(0, 2) = -100;
  const SubpixelReport r = refine_subpixel(flat, flat, h, {}, SubpixelOptions{});
  EXPECT_FALSE(r.success);
  EXPECT_FALSE(r.reason.empty());
  EXPECT_EQ((r.cam_j_from_cam_i - h).norm(), 0.0);
}

TEST(Subpixel, NoOverlapIsRefused) {
  cv::Mat img(200, 200, CV_8U, cv::Scalar(0));
  Eigen::Matrix3d h = Eigen::Matrix3d::Identity();
  h(0, 2) = -500;
  const SubpixelReport r = refine_subpixel(img, img, h, {}, SubpixelOptions{});
  EXPECT_FALSE(r.success);
  EXPECT_NE(r.reason.find("overlap"), std::string::npos);
}

}  // namespace
}  // namespace skystitch
