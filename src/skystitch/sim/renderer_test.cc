#include "skystitch/sim/renderer.h"

#include <cmath>

#include <Eigen/Dense>
#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "skystitch/geometry/rotation.h"
#include "skystitch/sim/testing.h"

namespace skystitch {
namespace {

cv::Mat checkerboard(int w, int h) {
  cv::Mat img(h, w, CV_8UC3);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) img.at<cv::Vec3b>(y, x) = cv::Vec3b::all(((x + y) & 1) ? 255 : 0);
  }
  return img;
}

double grey_std(const cv::Mat& bgra_or_bgr, const cv::Rect& roi) {
  cv::Scalar mean, stddev;
  std::vector<cv::Mat> ch;
  cv::split(bgra_or_bgr(roi), ch);
  cv::meanStdDev(ch[1], mean, stddev);
  return stddev[0];
}

TEST(Renderer, MipmapFilteringDoesNotAliasATextureFinerThanTheImage) {
  // One-texel checkerboard seen at 2.4 (lod 1.3) and 9 (lod 3.2) texels per pixel, slightly rotated.
  const MipTexture tex = MipTexture::from_bgr(checkerboard(1024, 1024), 32);
  for (const double scale : {2.4, 9.0}) {
    const double a = 0.3;
    Eigen::Matrix3d tex_from_img;
    tex_from_img << scale * std::cos(a), -scale * std::sin(a), 300, scale * std::sin(a), scale * std::cos(a), 200, 0, 0, 1;
    const cv::Rect roi(0, 0, 64, 48);
    cv::Mat filtered;
    sample_texture(tex, tex_from_img, roi, &filtered);
    // Plain bilinear lookups of level 0 alias into a moire of full-contrast blotches.
    cv::Mat map_x(roi.size(), CV_32F), map_y(roi.size(), CV_32F), naive;
    for (int y = 0; y < roi.height; ++y) {
      for (int x = 0; x < roi.width; ++x) {
        const Eigen::Vector3d p = tex_from_img * Eigen::Vector3d(x, y, 1) + Eigen::Vector3d(32, 32, 0);
        map_x.at<float>(y, x) = static_cast<float>(p.x());
        map_y.at<float>(y, x) = static_cast<float>(p.y());
      }
    }
    cv::remap(tex.levels[0], naive, map_x, map_y, cv::INTER_LINEAR);
    const cv::Scalar mean = cv::mean(filtered);
    EXPECT_NEAR(mean[1], 127.5, 3.0) << "scale " << scale;
    EXPECT_LT(grey_std(filtered, cv::Rect(0, 0, 64, 48)), 4.0) << "scale " << scale;
    EXPECT_GT(grey_std(naive, cv::Rect(0, 0, 64, 48)), 30.0) << "scale " << scale;
    EXPECT_EQ(cv::mean(filtered)[3], 255.0);  // fully inside the texture
  }
}

// The same view rendered by the renderer and, independently, as the mean of 8 x 8 point samples of
// the texture per pixel (warpPerspective at 8x size, area-averaged down): PSNR between them.
double psnr_vs_supersampled_reference(double altitude_m, int supersample) {
  SimulatorOptions o = skystitch::testing::one_uav_options(320, 256, true);
  o.camera.supersample = supersample;
  o.formation.altitude_m = altitude_m;
  o.motion.wind_deg = 3.0;
  o.ground.texture_gsd_m = 0.004;  // 16 m x 9 m of ground
  auto ground = GroundTexture::load(o.ground);
  EXPECT_TRUE(ground.ok());
  const Scenario s(o);
  const UavFrame f = s.sample(0, 3);
  const cv::Mat rendered = render_frame(s, *ground, {}, 0, f).bgr;
  const int k = 8;
  Eigen::Matrix3d img_from_big;
  img_from_big << 1.0 / k, 0, 0.5 / k - 0.5, 0, 1.0 / k, 0.5 / k - 0.5, 0, 0, 1;
  const Eigen::Matrix3d h = ground->tex_from_ground() * f.ground_from_cam * img_from_big;
  cv::Mat hm, big, reference;
  for (int i = 0; i < 9; ++i) hm.push_back(h(i / 3, i % 3));
  hm = hm.reshape(1, 3);
  cv::warpPerspective(ground->bgr(), big, hm, rendered.size() * k, cv::INTER_LINEAR | cv::WARP_INVERSE_MAP);
  cv::resize(big, reference, rendered.size(), 0, 0, cv::INTER_AREA);
  const cv::Rect inner(8, 8, rendered.cols - 16, rendered.rows - 16);
  return cv::PSNR(rendered(inner), reference(inner));
}

TEST(Renderer, MatchesAnAreaIntegratingReferenceAtEveryScale) {
  // Texture 0.3x, 1.4x, 3.4x and 6.8x finer than the image (4 mm texels; 1.2, 5.5, 13 and 27 mm pixels).
  for (const double altitude : {1.6, 7.5, 18.0, 36.0}) {
    const double area = psnr_vs_supersampled_reference(altitude, 2);
    const double point = psnr_vs_supersampled_reference(altitude, 1);
    std::printf("altitude %.1f m: PSNR vs 8x8 area reference: supersample 2: %.2f dB, supersample 1: %.2f dB\n",
                altitude, area, point);
    EXPECT_GT(area, 30.0) << "altitude " << altitude;
  }
}

TEST(Renderer, MagnifiedSamplingHitsPixelCentresExactly) {
  // A horizontal ramp: texel (x, y) has value 2 x + 10 (for x < 120), so the sampled value reveals the
  // texture coordinate to a fraction of a texel.
  cv::Mat ramp(64, 128, CV_8UC3);
  for (int y = 0; y < ramp.rows; ++y) {
    for (int x = 0; x < ramp.cols; ++x) ramp.at<cv::Vec3b>(y, x) = cv::Vec3b::all(static_cast<uchar>(std::min(2 * x + 10, 255)));
  }
  const MipTexture tex = MipTexture::from_bgr(ramp, 32);
  Eigen::Matrix3d tex_from_img;  // half a texel per pixel, offset by 20.25 texels
  tex_from_img << 0.5, 0, 20.25, 0, 0.5, 10, 0, 0, 1;
  cv::Mat out;
  sample_texture(tex, tex_from_img, cv::Rect(0, 0, 100, 40), &out);
  for (int x = 0; x < 100; x += 7) {
    const double expected = 2.0 * (20.25 + 0.5 * x) + 10.0;
    EXPECT_NEAR(out.at<cv::Vec4b>(20, x)[0], expected, 0.6) << "x " << x;
  }
}

TEST(Renderer, OutsideTheTextureIsTransparentAndCounted) {
  SimulatorOptions o = skystitch::testing::one_uav_options(320, 256, true);
  // A 40 m x 22.5 m texture; the camera is moved so its footprint's centre is on the texture's east edge.
  o.ground.texture_gsd_m = 0.01;  // the 4000 x 2250 px photo spans 40 m x 22.5 m
  auto ground = GroundTexture::load(o.ground);
  ASSERT_TRUE(ground.ok()) << ground.status().message();
  EXPECT_NEAR(ground->extent_enu()[2], 20.0, 1e-9);
  const Scenario s(o);
  UavFrame f = s.sample(0, 0);
  f.pose.position.x() = 20.0;
  f.ground_from_cam = ground_from_cam(s.intrinsics().camera_matrix, f.pose);
  const RenderedFrame r = render_frame(s, *ground, {}, 0, f);
  EXPECT_NEAR(r.valid_fraction, 0.5, 0.02);
  // The right half is the fill colour exactly.
  const cv::Scalar right = cv::mean(r.bgr(cv::Rect(170, 0, 150, 256)));
  EXPECT_EQ(right[0], kFillBgr[0]);
  EXPECT_GT(cv::mean(r.bgr(cv::Rect(0, 0, 150, 256)))[1], 20.0);
}

TEST(Renderer, PixelsAboveTheHorizonSeeNothing) {
  // A 150-degree lens tilted by 20 degrees sees past the horizon in one corner.
  SimulatorOptions o = skystitch::testing::one_uav_options(160, 128, true);
  o.camera.diagonal_fov_deg = 150.0;
  o.ground.texture_gsd_m = 1.0;  // 4 km x 2.25 km of ground: everything below the horizon is textured
  auto ground = GroundTexture::load(o.ground);
  ASSERT_TRUE(ground.ok());
  const Scenario s(o);
  UavFrame f = s.sample(0, 0);
  f.pose.enu_from_cam = enu_from_camera({20.0, 0.0, 0.0}, s.body_from_camera());  // right wing down
  f.ground_from_cam = ground_from_cam(s.intrinsics().camera_matrix, f.pose);
  const RenderedFrame r = render_frame(s, *ground, {}, 0, f);
  // The left edge of the image looks up past the horizon (roll right tilts the view to the left).
  int beyond = 0;
  for (int y = 0; y < 128; ++y) {
    const Eigen::Vector3d ray = f.pose.enu_from_cam * s.intrinsics().camera_matrix.inverse() * Eigen::Vector3d(0, y, 1);
    if (ray.z() >= 0) {
      ++beyond;
      EXPECT_EQ(r.bgr.at<cv::Vec3b>(y, 0), cv::Vec3b(kFillBgr[0], kFillBgr[1], kFillBgr[2])) << "row " << y;
    }
  }
  EXPECT_GT(beyond, 10);
  EXPECT_LT(r.valid_fraction, 0.99);
  EXPECT_GT(r.valid_fraction, 0.5);
}

TEST(Renderer, MovingObjectsStayInTheirBoxAndShowUpAtTheirSize) {
  MovingObject o;
  o.bounds = {-5, -3, 5, 3};
  o.start = {4.0, 0.0};
  o.velocity = {2.0, 1.0};
  double max_e = -1e9, min_e = 1e9;
  for (double t = 0; t < 30; t += 0.05) {
    const MovingObject::State s = o.state_at(t);
    EXPECT_GE(s.centre.x(), -5 - 1e-9);
    EXPECT_LE(s.centre.x(), 5 + 1e-9);
    EXPECT_GE(s.centre.y(), -3 - 1e-9);
    EXPECT_LE(s.centre.y(), 3 + 1e-9);
    max_e = std::max(max_e, s.centre.x());
    min_e = std::min(min_e, s.centre.x());
  }
  EXPECT_GT(max_e, 4.9);
  EXPECT_LT(min_e, -4.9);
  EXPECT_NEAR(o.state_at(0.1).heading_deg, std::atan2(2.0, 1.0) * 180 / M_PI, 1e-9);  // toward east-north-east
  EXPECT_NEAR(o.state_at(0.6).heading_deg, std::atan2(-2.0, 1.0) * 180 / M_PI, 1e-9);  // reflected off e = 5

  // Rendered: an object of 2 m x 1 m covers about 2 / gsd^2 pixels of a calm nadir frame.
  SimulatorOptions opt = skystitch::testing::one_uav_options(640, 512, true);
  opt.ground.objects = 1;
  auto ground = GroundTexture::load(opt.ground);
  ASSERT_TRUE(ground.ok());
  const Scenario s(opt);
  std::vector<MovingObject> objects = make_moving_objects(s, *ground);
  ASSERT_EQ(objects.size(), 1u);
  objects[0].start = {0.5, -0.5};  // in view
  const UavFrame f = s.sample(0, 0);
  const cv::Mat with = render_frame(s, *ground, objects, 0, f).bgr;
  const cv::Mat without = render_frame(s, *ground, {}, 0, f).bgr;
  cv::Mat diff, grey;
  cv::absdiff(with, without, diff);
  cv::cvtColor(diff, grey, cv::COLOR_BGR2GRAY);
  const double changed = cv::countNonZero(grey > 12);
  const double gsd = 20.0 / s.intrinsics().camera_matrix(0, 0);
  const double expected = 2.0 * 1.0 / (gsd * gsd);
  EXPECT_GT(changed, 0.6 * expected);
  EXPECT_LT(changed, 1.2 * expected);
}

}  // namespace
}  // namespace skystitch
