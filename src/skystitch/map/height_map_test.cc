#include "skystitch/map/height_map.h"

#include <cmath>
#include <filesystem>
#include <limits>
#include <random>

#include <gtest/gtest.h>

#include "skystitch/map/map_export.h"
#include "skystitch/util/testing.h"

namespace skystitch {
namespace {

double surface(double e, double n) { return 0.8 * std::sin(0.3 * e) + 0.5 * std::cos(0.2 * n + 0.4); }

// Rasters' RMSE against the surface over their cells with a height.
double rmse(const HeightMap& m, const cv::Mat& raster, int* cells) {
  double sum = 0.0;
  *cells = 0;
  for (int r = 0; r < raster.rows; ++r) {
    for (int c = 0; c < raster.cols; ++c) {
      const float h = raster.at<float>(r, c);
      if (!std::isfinite(h)) continue;
      const double e = m.e0 + (c + 0.5) * m.gsd_m, n = m.n0 - (r + 0.5) * m.gsd_m;
      sum += (h - surface(e, n)) * (h - surface(e, n));
      ++*cells;
    }
  }
  return *cells > 0 ? std::sqrt(sum / *cells) : 1e9;
}

// Readings along a line and points scattered over a box interpolate back to the surface they sample;
// a reading the points contradict is flagged and kept out of the fusion; the fused raster covers the
// whole box, the ranger's only near its line.
TEST(HeightMap, InterpolatesFusesAndChecksItsTwoSources) {
  std::mt19937_64 rng(5);
  std::normal_distribution<double> noise(0.0, 0.02);
  std::uniform_real_distribution<double> e_of(0.0, 40.0), n_of(-10.0, 10.0);
  std::vector<HeightSample> ranger, parallax;
  for (double e = 0.0; e <= 40.0; e += 0.5) ranger.push_back({{e, 0.0}, surface(e, 0.0) + noise(rng)});
  ranger.push_back({{20.2, 0.0}, surface(20.2, 0.0) + 3.0});  // a false echo (a bird, a branch)
  for (int k = 0; k < 3000; ++k) {
    const Eigen::Vector2d p(e_of(rng), n_of(rng));
    parallax.push_back({p, surface(p.x(), p.y()) + noise(rng)});
  }
  HeightMapOptions o;
  o.gsd_m = 0.25;
  auto m = build_height_map(ranger, parallax, {0.0, -10.0, 40.0, 10.0}, o);
  ASSERT_TRUE(m.ok()) << m.status().message();
  EXPECT_EQ(m->ranger_flagged, 1);
  EXPECT_LT(m->ranger_vs_parallax_median_m, 0.05);
  int ranger_cells = 0, parallax_cells = 0, fused_cells = 0;
  EXPECT_LT(rmse(*m, m->ranger, &ranger_cells), 0.15);  // the false echo spreads into its radius
  EXPECT_LT(rmse(*m, m->parallax, &parallax_cells), 0.06);
  EXPECT_LT(rmse(*m, m->fused, &fused_cells), 0.06);
  EXPECT_GT(ranger_cells, 40 * 4 * 4);      // a band along the line...
  EXPECT_LT(ranger_cells, 40 * 4 * 2 * 4);  // ...about two metres wide
  EXPECT_EQ(fused_cells, m->fused.rows * m->fused.cols);
  EXPECT_TRUE(std::isnan(m->ranger.at<float>(2, m->ranger.cols / 2)));  // 9.5 m off the line
  EXPECT_NEAR(m->fused_at(10.0, 3.0), surface(10.0, 3.0), 0.06);
  EXPECT_TRUE(std::isnan(m->fused_at(100.0, 0.0)));

  const cv::Mat picture = height_picture(m->fused, 512);
  EXPECT_EQ(picture.type(), CV_8UC4);
  EXPECT_EQ(picture.cols, m->fused.cols + 150);  // the raster (not enlarged), and the legend's panel
  // The legend's bar holds the colour map's ends: the lowest and the highest colours differ.
  const cv::Vec4b top = picture.at<cv::Vec4b>(41, m->fused.cols + 20),
                  bottom = picture.at<cv::Vec4b>(40 + 118, m->fused.cols + 20);
  EXPECT_GT(cv::norm(cv::Vec4d(top) - cv::Vec4d(bottom)), 100.0);

  EXPECT_FALSE(build_height_map(ranger, parallax, {0.0, 0.0, 1e6, 1e6}, o).ok());  // too many cells
}

// On a slope whose points come in patches (texture between bare ground), a cell beside a patch is
// where the patch's plane passes, not the patch's mean height; and points slipped along their
// epipolar lines (a tenth of them, 0.3-0.8 m off) are found by their neighbours and left out.
TEST(HeightMap, PlanesFollowSlopesBesidePatchesAndStrayPointsAreLeftOut) {
  std::mt19937_64 rng(11);
  std::normal_distribution<double> noise(0.0, 0.01);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const auto slope = [](double e, double n) { return 0.4 * e - 0.2 * n; };
  std::vector<HeightSample> points;
  int strays = 0;
  // 1 m patches on a 2 m lattice: every other metre bare.
  for (double pe = 0.0; pe < 30.0; pe += 2.0) {
    for (double pn = -10.0; pn < 10.0; pn += 2.0) {
      for (int k = 0; k < 40; ++k) {
        const Eigen::Vector2d p(pe + unit(rng), pn + unit(rng));
        double h = slope(p.x(), p.y()) + noise(rng);
        if (unit(rng) < 0.1) {
          h += (unit(rng) < 0.5 ? -1.0 : 1.0) * (0.3 + 0.5 * unit(rng));
          ++strays;
        }
        points.push_back({p, h});
      }
    }
  }
  HeightMapOptions o;
  o.gsd_m = 0.25;
  auto m = build_height_map({}, points, {0.0, -10.0, 30.0, 10.0}, o);
  ASSERT_TRUE(m.ok()) << m.status().message();
  EXPECT_GE(m->parallax_outliers, strays * 9 / 10);
  EXPECT_LE(m->parallax_outliers, strays * 12 / 10);
  // Cells of the bare metres, away from the box's edge: within 2 cm (a weighted mean of the patch
  // beside them is off by the slope times half a metre, 10-20 cm).
  double worst = 0.0;
  int cells = 0;
  for (int r = 8; r < m->parallax.rows - 8; ++r) {
    for (int c = 8; c < m->parallax.cols - 8; ++c) {
      const double e = m->e0 + (c + 0.5) * m->gsd_m, n = m->n0 - (r + 0.5) * m->gsd_m;
      const float h = m->parallax.at<float>(r, c);
      if (std::fmod(e, 2.0) < 1.2 || !std::isfinite(h)) continue;  // in (or at the edge of) a patch
      worst = std::max(worst, std::abs(h - slope(e, n)));
      ++cells;
    }
  }
  EXPECT_GT(cells, 1500);
  EXPECT_LT(worst, 0.02);
}

// The float GeoTIFF reads back with its heights where they were, through UTM.
TEST(HeightMap, TheHeightGeotiffReadsBackAtItsPoints) {
  const testing::TempDir dir("height_tif");
  cv::Mat heights(80, 120, CV_32F);
  for (int r = 0; r < heights.rows; ++r)
    for (int c = 0; c < heights.cols; ++c)
      heights.at<float>(r, c) = static_cast<float>(surface(c * 0.25, -r * 0.25));
  heights.at<float>(10, 10) = std::numeric_limits<float>::quiet_NaN();
  const Geodetic reference{50.84, -0.14, 45.0};
  const MapGeoref georef{reference, -0.125, 0.125, 0.25};  // cell (0, 0) centred on the reference
  int epsg = 0;
  const std::string path = dir.file("h.tif");
  ASSERT_TRUE(write_height_geotiff(path, heights, georef, MapCrs::kUtm, &epsg).ok());
  EXPECT_EQ(epsg, 32630);
  auto lookup = GeoHeights::open(path, reference);
  ASSERT_TRUE(lookup.ok()) << lookup.status().message();
  double worst = 0.0;
  for (const auto& [e, n] : {std::pair{5.0, -5.0}, std::pair{20.0, -12.5}, std::pair{12.0, -3.0}})
    worst = std::max(worst, std::abs(lookup->at(e, n) - surface(e, n)));
  EXPECT_LT(worst, 0.03);
  EXPECT_TRUE(std::isnan(lookup->at(500.0, 0.0)));
  auto samples = read_height_samples(path);
  ASSERT_TRUE(samples.ok());
  EXPECT_GT(samples->size(), 9000u);
  for (const GeoSample& s : *samples)
    ASSERT_GT(s.value, 45.0 - 1.4);  // ellipsoidal: the reference's 45 m added
}

}  // namespace
}  // namespace skystitch
