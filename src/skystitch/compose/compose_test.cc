#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numeric>

#include <Eigen/Dense>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "skystitch/compose/canvas.h"
#include "skystitch/compose/compositor.h"
#include "skystitch/compose/exposure.h"
#include "skystitch/geometry/homography.h"
#include "skystitch/util/testing.h"

namespace skystitch {
namespace {

Eigen::Matrix3d shift(double dx, double dy) {
  Eigen::Matrix3d m = Eigen::Matrix3d::Identity();
  m(0, 2) = dx, m(1, 2) = dy;
  return m;
}

// Two 400 x 300 crops of the bundled photo, 200 px apart, the second with another exposure.
struct Pair {
  cv::Mat a, b;
  Canvas canvas;
  std::vector<ComposeSource> sources;
};

Pair make_pair(double gain_b) {
  Pair p;
  cv::Mat photo = cv::imread(testing::source_data_dir() + "/brighton_DJI_0018.jpg");
  EXPECT_FALSE(photo.empty());
  cv::resize(photo, photo, cv::Size(), 0.3, 0.3, cv::INTER_AREA);
  p.a = photo(cv::Rect(100, 100, 400, 300)).clone();
  p.b = photo(cv::Rect(300, 100, 400, 300)).clone();
  p.b.convertTo(p.b, CV_8U, gain_b);
  p.canvas.gsd_m = 1.0;
  p.canvas.width = 620;
  p.canvas.height = 320;
  p.sources = {{&p.a, shift(10, 10)}, {&p.b, shift(210, 10)}};
  return p;
}

double mean_abs_diff(const cv::Mat& x, const cv::Mat& y) { return cv::norm(x, y, cv::NORM_L1) / (x.total() * 3.0); }

TEST(Canvas, CoversTheFootprintsWithEvenSizes) {
  CanvasOptions o;
  o.margin_m = 1.0;
  const Canvas c = make_canvas({rectangle(-10, -5, 12, 7.3)}, 0.05, o);
  EXPECT_EQ(c.width % 2, 0);
  EXPECT_EQ(c.height % 2, 0);
  EXPECT_NEAR(c.gsd_m, 0.05, 1e-12);
  EXPECT_GE(c.width * c.gsd_m, 24.0);
  const Eigen::Vector2d tl = apply_homography(c.pano_from_ground(), {-11, 8.3});
  EXPECT_NEAR(tl.x(), -0.5, 1e-9);
  EXPECT_NEAR(tl.y(), -0.5, 1e-9);
  // North up: a point further north has a smaller v.
  EXPECT_LT(apply_homography(c.pano_from_ground(), {0, 5}).y(), apply_homography(c.pano_from_ground(), {0, 0}).y());
  o.max_side_px = 100;
  EXPECT_LE(make_canvas({rectangle(-10, -5, 12, 7.3)}, 0.05, o).width, 100);
}

TEST(Compositor, PlacesEachPixelFromTheNearestFrameCentre) {
  Pair p = make_pair(1.0);
  ComposeOptions o;
  o.blend = BlendMode::kNone;
  o.gain_compensation = false;
  cv::Mat pano;
  const ComposeReport r = compose_panorama(p.canvas, p.sources, o, nullptr, &pano);
  ASSERT_EQ(pano.size(), cv::Size(620, 320));
  // Frame centres at x = 209.5 and 409.5: the seam is at x = 309.5.
  EXPECT_EQ(mean_abs_diff(pano(cv::Rect(20, 20, 280, 280)), p.a(cv::Rect(10, 10, 280, 280))), 0.0);
  EXPECT_EQ(mean_abs_diff(pano(cv::Rect(320, 20, 280, 280)), p.b(cv::Rect(110, 10, 280, 280))), 0.0);
  EXPECT_NEAR(r.pixels[0], r.pixels[1], 2 * 300);
  EXPECT_EQ(cv::norm(pano(cv::Rect(0, 0, 620, 8)), cv::NORM_L1), 0.0);  // uncovered stays black
}

TEST(Compositor, GainCompensationEqualisesExposure) {
  Pair p = make_pair(1.3);
  ComposeOptions o;
  o.blend = BlendMode::kNone;
  cv::Mat with, without;
  o.gain_compensation = false;
  compose_panorama(p.canvas, p.sources, o, nullptr, &without);
  o.gain_compensation = true;
  const ComposeReport r = compose_panorama(p.canvas, p.sources, o, nullptr, &with);
  EXPECT_GT(r.gains[0][1] / r.gains[1][1], 1.2);
  EXPECT_LT(r.gains[0][1] / r.gains[1][1], 1.4);
  // Brightness step across the seam (columns 305 and 314).
  auto step = [](const cv::Mat& m) {
    return std::abs(cv::mean(m(cv::Rect(300, 20, 6, 280)))[1] - cv::mean(m(cv::Rect(314, 20, 6, 280)))[1]);
  };
  EXPECT_GT(step(without), 15.0);
  EXPECT_LT(step(with), 0.25 * step(without));
}

// An exposure model estimated once is applied unchanged to later frames (a fixed rig's): when a
// camera's exposure then changes, the kept model shows the step, a re-estimated one removes it, and
// applying the model by hand gives what the compositor draws.
TEST(Compositor, AnExposureModelEstimatedOnceIsReusedAsItIs) {
  Pair p = make_pair(1.3);
  ComposeOptions o;
  o.blend = BlendMode::kNone;
  const ExposureModel model = ExposureModel::estimate(p.canvas, p.sources, o);
  ASSERT_EQ(model.size(), 2u);
  cv::Mat estimated, reused;
  const ComposeReport r = compose_panorama(p.canvas, p.sources, o, nullptr, &estimated);
  const ComposeReport k = compose_panorama(p.canvas, p.sources, o, nullptr, &reused, &model);
  for (int s = 0; s < 2; ++s)
    for (int c = 0; c < 3; ++c) EXPECT_DOUBLE_EQ(k.gains[s][c], r.gains[s][c]);
  EXPECT_EQ(mean_abs_diff(estimated, reused), 0.0);  // the same gains as the per-call estimate
  for (const BlendMode blend : {BlendMode::kMultiBand, BlendMode::kFeather}) {
    o.blend = blend;
    cv::Mat per_call, kept;
    compose_panorama(p.canvas, p.sources, o, nullptr, &per_call);
    const ComposeReport kr = compose_panorama(p.canvas, p.sources, o, nullptr, &kept, &model);
    EXPECT_DOUBLE_EQ(kr.gains[1][1], model.gains()[1][1]) << blend_mode_name(blend);
    EXPECT_LT(mean_abs_diff(per_call, kept), 0.5) << blend_mode_name(blend);
  }
  // Later, camera b's exposure drops by a fifth; the rig keeps its model.
  o.blend = BlendMode::kNone;
  cv::Mat darker;
  p.b.convertTo(darker, CV_8U, 0.8);
  const std::vector<ComposeSource> later = {p.sources[0], {&darker, p.sources[1].pano_from_cam}};
  cv::Mat kept, fresh;
  compose_panorama(p.canvas, later, o, nullptr, &kept, &model);
  compose_panorama(p.canvas, later, o, nullptr, &fresh);
  auto step = [](const cv::Mat& m) {
    return std::abs(cv::mean(m(cv::Rect(300, 20, 6, 280)))[1] - cv::mean(m(cv::Rect(314, 20, 6, 280)))[1]);
  };
  EXPECT_GT(step(kept), 10.0);
  EXPECT_LT(step(fresh), 0.3 * step(kept));
  // apply() is the renderer's own gain: b's frame drawn through it matches the panorama there.
  cv::Mat b = p.b.clone();
  model.apply(1, b);
  EXPECT_FALSE(model.is_unit(1));
  EXPECT_LT(mean_abs_diff(reused(cv::Rect(320, 20, 280, 280)), b(cv::Rect(110, 10, 280, 280))), 0.01);
  // A model for another number of sources is a broken contract.
  const ExposureModel one({cv::Vec3d(1, 1, 1)});
  EXPECT_THROW(compose_panorama(p.canvas, p.sources, o, nullptr, &kept, &one), std::invalid_argument);
}

TEST(Compositor, BlendingSmoothsTheSeamAndLeavesTheRestAlone) {
  Pair p = make_pair(1.25);
  ComposeOptions o;
  o.gain_compensation = false;
  cv::Mat hard, band, feather;
  o.blend = BlendMode::kNone;
  compose_panorama(p.canvas, p.sources, o, nullptr, &hard);
  o.blend = BlendMode::kMultiBand;
  ThreadPool pool(2);
  const ComposeReport r = compose_panorama(p.canvas, p.sources, o, &pool, &band);
  o.blend = BlendMode::kFeather;
  compose_panorama(p.canvas, p.sources, o, nullptr, &feather);
  EXPECT_GT(r.seam_tiles, 0);
  EXPECT_LT(r.seam_tiles, 20);  // only the tiles along the seam, of 50
  // The largest jump between adjacent column means across the seam shrinks.
  auto max_jump = [](const cv::Mat& m) {
    double worst = 0;
    for (int x = 290; x < 330; ++x)
      worst = std::max(worst, std::abs(cv::mean(m(cv::Rect(x, 20, 1, 280)))[1] - cv::mean(m(cv::Rect(x + 1, 20, 1, 280)))[1]));
    return worst;
  };
  EXPECT_LT(max_jump(band), 0.5 * max_jump(hard));
  EXPECT_LT(max_jump(feather), 0.5 * max_jump(hard));
  // Far from the seam nothing changes.
  EXPECT_LT(mean_abs_diff(band(cv::Rect(20, 20, 150, 280)), hard(cv::Rect(20, 20, 150, 280))), 0.5);
}

// The tiled renderer against a direct per-pixel evaluation of the same rule (nearest covering
// centre, cross-fade over feather_px beyond each bisector, ramp at frame borders), for four tinted
// frames turned and tilted over each other: uniform tiles (affine warps), two-frame seams, the
// junction and the panorama's edges must all give what the rule says.
TEST(Compositor, TiledRendererFollowsTheBlendRulePixelByPixel) {
  cv::Mat photo = cv::imread(testing::source_data_dir() + "/brighton_DJI_0018.jpg");
  ASSERT_FALSE(photo.empty());
  cv::resize(photo, photo, cv::Size(), 0.3, 0.3, cv::INTER_AREA);
  std::vector<cv::Mat> images;
  std::vector<Eigen::Matrix3d> placement;
  const cv::Scalar tints[4] = {{1.0, 0.8, 0.6}, {0.6, 1.0, 0.8}, {0.8, 0.6, 1.0}, {1.0, 1.0, 0.5}};
  for (int k = 0; k < 4; ++k) {
    cv::Mat img;
    cv::multiply(photo(cv::Rect(60 + 90 * k, 50 + 30 * k, 400, 320)), tints[k], img);
    images.push_back(img);
    const double a = (4.0 * k - 6.0) * M_PI / 180;
    Eigen::Matrix3d m;
    m << std::cos(a), -std::sin(a), 40 + 260 * (k % 2), std::sin(a), std::cos(a), 40 + 200 * (k / 2), 2e-5 * (k - 1.5),
        -1.5e-5 * (k - 1.5), 1;
    placement.push_back(m);
  }
  Canvas canvas;
  canvas.width = 760;
  canvas.height = 620;
  std::vector<ComposeSource> sources;
  for (int k = 0; k < 4; ++k) sources.push_back({&images[k], placement[k]});
  for (const bool gains : {false, true}) {
  SCOPED_TRACE(gains ? "with gain compensation" : "without gains");
  ComposeOptions o;
  o.blend = BlendMode::kFeather;
  o.gain_compensation = gains;
  ThreadPool pool(2);
  cv::Mat pano;
  const ComposeReport report = compose_panorama(canvas, sources, o, &pool, &pano);
  ASSERT_EQ(pano.size(), cv::Size(760, 620));

  const double f = o.feather_px;
  std::vector<Eigen::Matrix3d> inv;
  std::vector<Eigen::Vector2d> centre;
  for (int k = 0; k < 4; ++k) {
    inv.push_back(placement[k].inverse());
    centre.push_back(apply_homography(placement[k], {199.5, 159.5}));
  }
  auto sample = [&](int k, double u, double v) {
    const int x0 = static_cast<int>(u), y0 = static_cast<int>(v);
    const int x1 = std::min(x0 + 1, 399), y1 = std::min(y0 + 1, 319);
    const double fx = u - x0, fy = v - y0;
    cv::Vec3d out;
    for (int c = 0; c < 3; ++c) {
      const auto at = [&](int x, int y) { return static_cast<double>(images[k].at<cv::Vec3b>(y, x)[c]); };
      out[c] = (1 - fy) * ((1 - fx) * at(x0, y0) + fx * at(x1, y0)) + fy * ((1 - fx) * at(x0, y1) + fx * at(x1, y1));
    }
    return out;
  };
  std::vector<double> diffs;
  int covered = 0, blended = 0;
  for (int y = 0; y < canvas.height; ++y) {
    for (int x = 0; x < canvas.width; ++x) {
      double u[4], v[4], border[4], d2[4];
      bool in[4];
      int best = -1;
      for (int k = 0; k < 4; ++k) {
        const Eigen::Vector2d q = apply_homography(inv[k], {x, y});
        u[k] = q.x(), v[k] = q.y();
        in[k] = u[k] >= 0 && v[k] >= 0 && u[k] <= 399 && v[k] <= 319;
        border[k] = std::min({u[k], v[k], 399 - u[k], 319 - v[k]});
        d2[k] = (Eigen::Vector2d(x, y) - centre[k]).squaredNorm();
        if (in[k] && (best < 0 || d2[k] < d2[best])) best = k;
      }
      cv::Vec3d want(0, 0, 0);
      if (best >= 0) {
        ++covered;
        double total = 0;
        int contributing = 0;
        for (int k = 0; k < 4; ++k) {
          if (!in[k]) continue;
          double w = k == best ? 1.0 : 1.0 - (d2[k] - d2[best]) / (2 * (centre[k] - centre[best]).norm()) / f;
          w *= std::min(1.0, border[k] / f);
          if (w <= 0) continue;
          const cv::Vec3d g = report.gains[k];
          const cv::Vec3d raw = sample(k, u[k], v[k]);
          want += w * cv::Vec3d(g[0] * raw[0], g[1] * raw[1], g[2] * raw[2]);
          total += w;
          ++contributing;
        }
        if (total > 0) {
          want /= total;
        } else {
          const cv::Vec3d g = report.gains[best], raw = sample(best, u[best], v[best]);
          want = cv::Vec3d(g[0] * raw[0], g[1] * raw[1], g[2] * raw[2]);
        }
        blended += contributing > 1;
      }
      const cv::Vec3b got = pano.at<cv::Vec3b>(y, x);
      for (int c = 0; c < 3; ++c) diffs.push_back(std::abs(got[c] - want[c]));
    }
  }
  ASSERT_GT(blended, 20000);  // the seams and the junction are a real part of the canvas
  std::sort(diffs.begin(), diffs.end());
  const double mean = std::accumulate(diffs.begin(), diffs.end(), 0.0) / diffs.size();
  EXPECT_LT(mean, 0.35);
  EXPECT_LE(diffs[diffs.size() * 999 / 1000], 2.0);  // rounding and OpenCV's fixed-point interpolation
  EXPECT_LE(diffs[diffs.size() - 20], 40.0);          // the frame edge's outermost half pixel
  EXPECT_NEAR(report.covered_pixels, covered, covered / 200);
  if (gains) {  // the tints differ, so the gains do too
    EXPECT_GT(std::abs(report.gains[0][0] / report.gains[1][0] - 1), 0.05);
  }
  }
}

}  // namespace
}  // namespace skystitch
