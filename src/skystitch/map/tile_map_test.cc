#include "skystitch/map/tile_map.h"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "skystitch/geometry/polygon.h"
#include "skystitch/util/testing.h"

namespace skystitch {
namespace {

// A frame of smooth random texture (blurred noise), as ground seen from above.
cv::Mat texture(int width, int height, uint64_t seed) {
  cv::Mat noise(height, width, CV_8UC3);
  cv::RNG rng(seed);
  rng.fill(noise, cv::RNG::UNIFORM, 0, 256);
  cv::GaussianBlur(noise, noise, cv::Size(0, 0), 2.0);
  return noise;
}

Eigen::Matrix3d similarity(double scale, double deg, double tx, double ty) {
  const double a = deg * M_PI / 180.0;
  Eigen::Matrix3d m;
  m << scale * std::cos(a), -scale * std::sin(a), tx, scale * std::sin(a), scale * std::cos(a), ty, 0, 0, 1;
  return m;
}

cv::Matx33d to_cv(const Eigen::Matrix3d& h) {
  cv::Matx33d m;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) m(r, c) = h(r, c);
  return m;
}

// One frame, rotated, scaled, slightly perspective and placed across the origin (tiles of both
// signs): the map reads back as the frame's own warp wherever the frame lies, and as empty beyond.
TEST(TileMap, ABlendedFrameReadsBackAsItsWarp) {
  TileMapOptions o;
  o.tile_px = 64;
  TileMap map(o);
  const cv::Mat frame = texture(300, 200, 1);
  Eigen::Matrix3d h = similarity(1.3, 20.0, -150.0, -90.0);
  h(2, 0) = 2e-4;
  int touched = 0;
  ASSERT_TRUE(map.blend(frame, h, &touched).ok());
  const cv::Rect extent = map.extent();
  ASSERT_FALSE(extent.empty());
  EXPECT_LT(extent.x, 0);
  EXPECT_LT(extent.y, 0);
  cv::Mat colour, weight;
  ASSERT_TRUE(map.render(extent, &colour, &weight).ok());
  Eigen::Matrix3d shift = Eigen::Matrix3d::Identity();
  shift(0, 2) = -extent.x, shift(1, 2) = -extent.y;
  cv::Mat expected;
  cv::warpPerspective(frame, expected, to_cv(shift * h), extent.size(), cv::INTER_LINEAR,
                      cv::BORDER_REPLICATE);
  // Compared 3 px inside the footprint (the edge is the feather's): the same bilinear warp.
  Polygon quad = transform_polygon(shift * h, rectangle(2.5, 2.5, 296.5, 196.5));
  double sum = 0, worst = 0;
  int inside = 0, outside_mapped = 0;
  const Polygon outer = transform_polygon(shift * h, rectangle(-1.5, -1.5, 300.5, 200.5));
  for (int y = 0; y < extent.height; ++y) {
    for (int x = 0; x < extent.width; ++x) {
      if (convex_contains(quad, {x, y})) {
        EXPECT_GT(weight.at<uchar>(y, x), 0);
        for (int k = 0; k < 3; ++k) {
          const double d = std::abs(colour.at<cv::Vec3b>(y, x)[k] - expected.at<cv::Vec3b>(y, x)[k]);
          sum += d;
          worst = std::max(worst, d);
        }
        ++inside;
      } else if (!convex_contains(outer, {x, y})) {
        outside_mapped += weight.at<uchar>(y, x) > 0;
      }
    }
  }
  ASSERT_GT(inside, 50000);
  std::printf("[ map ] one frame over %d tiles: mean difference %.3f, worst %.0f grey levels over %d px\n",
              touched, sum / (3.0 * inside), worst, inside);
  EXPECT_LT(sum / (3.0 * inside), 0.01);
  EXPECT_LE(worst, 1.0);
  EXPECT_EQ(outside_mapped, 0);
  EXPECT_EQ(map.stats().tiles, touched);
}

// A frame blends into the tiles its footprint covers and no others, however large the map has
// grown: frame 115 of 120 along a path touches as many tiles as the first did at the same
// position in the tile grid, and as many as a count over the footprint says.
TEST(TileMap, AFrameBlendsOnlyIntoTheTilesItsFootprintTouches) {
  TileMapOptions o;
  o.tile_px = 64;
  TileMap map(o);
  const cv::Mat frame = texture(160, 120, 2);
  auto at = [](int k) { return similarity(1.0, 10.0, 96.0 * k + 10.0, 7.0 + 64.0 * (k % 3)); };
  int first = 0, last = 0;
  for (int k = 0; k < 120; ++k) {
    int touched = 0;
    ASSERT_TRUE(map.blend(frame, at(k), &touched).ok());
    if (k == 0) first = touched;
    if (k == 114) last = touched;  // 96 * 114 px east and 114 = 0 mod 3: whole tiles from frame 0's place
  }
  // The tiles whose square the footprint overlaps, counted over a fine grid of each tile's points.
  const Polygon quad = transform_polygon(at(0), rectangle(-0.5, -0.5, 159.5, 119.5));
  int expected = 0;
  for (int ty = -2; ty < 8; ++ty)
    for (int tx = -2; tx < 8; ++tx) {
      bool hit = false;
      for (int y = 0; y < 64 && !hit; y += 2)
        for (int x = 0; x < 64 && !hit; x += 2) hit = convex_contains(quad, {tx * 64.0 + x, ty * 64.0 + y});
      expected += hit;
    }
  std::printf("[ map ] frame 1 touched %d tiles, frame 115 of a %lld-tile map %d (footprint: %d)\n", first,
              static_cast<long long>(map.stats().tiles), last, expected);
  EXPECT_EQ(first, expected);
  EXPECT_EQ(last, first);
  EXPECT_GT(map.stats().tiles, 20 * first);
}

// Along a path whose tiles far exceed the memory bound, the map never holds more than the bound,
// spills the rest, and reads back exactly what an unbounded map holds.
TEST(TileMap, StaysWithinItsMemoryBoundAndSpillsWithoutLoss) {
  testing::TempDir dir("tilemap");
  TileMapOptions bounded;
  bounded.tile_px = 64;
  bounded.max_memory_bytes = 8 * 64 * 64 * 4;
  bounded.spill_dir = dir.file("spill");
  TileMapOptions unbounded = bounded;
  unbounded.max_memory_bytes = int64_t{1} << 30;
  unbounded.spill_dir.clear();
  TileMap small(bounded), big(unbounded);
  const cv::Mat frame = texture(200, 150, 3);
  for (int k = 0; k < 40; ++k) {
    // Out and back: the return leg blends over tiles spilled on the way out.
    const int leg = k < 20 ? k : 39 - k;
    const Eigen::Matrix3d h = similarity(1.0, 5.0 * k, 70.0 * leg, 30.0 * (k >= 20));
    ASSERT_TRUE(small.blend(frame, h).ok()) << k;
    ASSERT_TRUE(big.blend(frame, h).ok()) << k;
  }
  const TileMapStats& s = small.stats();
  std::printf("[ map ] %lld tiles, peak %lld bytes in memory (bound %lld), spilled %lld, reloaded %lld\n",
              static_cast<long long>(s.tiles), static_cast<long long>(s.peak_resident_bytes),
              static_cast<long long>(bounded.max_memory_bytes), static_cast<long long>(s.spilled),
              static_cast<long long>(s.reloaded));
  EXPECT_GT(s.tiles, 40);
  EXPECT_LE(s.peak_resident_bytes, bounded.max_memory_bytes);
  EXPECT_GT(s.spilled, 0);
  EXPECT_GT(s.reloaded, 0);
  ASSERT_EQ(small.extent(), big.extent());
  cv::Mat ca, wa, cb, wb;
  ASSERT_TRUE(small.render(small.extent(), &ca, &wa).ok());
  ASSERT_TRUE(big.render(big.extent(), &cb, &wb).ok());
  EXPECT_EQ(cv::norm(ca, cb, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(wa, wb, cv::NORM_INF), 0.0);
  EXPECT_GT(cv::countNonZero(wa), 200 * 150 * 10);
  EXPECT_LE(small.stats().peak_resident_bytes, bounded.max_memory_bytes);
}

TEST(TileMap, OverTheBoundWithoutASpillDirectoryOrWithADamagedSpillIsAClearError) {
  testing::TempDir dir("tilemap_bad");
  TileMapOptions o;
  o.tile_px = 32;
  o.max_memory_bytes = 2 * 32 * 32 * 4;
  const cv::Mat frame = texture(200, 150, 4);
  {
    TileMap map(o);
    const Status s = map.blend(frame, similarity(1, 0, 0, 0));
    ASSERT_FALSE(s.ok());
    EXPECT_NE(s.message().find("no spill directory"), std::string::npos) << s.message();
  }
  o.spill_dir = dir.file("spill");
  TileMap map(o);
  ASSERT_TRUE(map.blend(frame, similarity(1, 0, 0, 0)).ok());
  ASSERT_GT(map.stats().spilled, 0);
  for (const auto& e : std::filesystem::directory_iterator(o.spill_dir))
    std::ofstream(e.path(), std::ios::trunc) << "x";
  cv::Mat c, w;
  const Status s = map.render(map.extent(), &c, &w);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("damaged"), std::string::npos) << s.message();
}

TEST(TileMap, UnusablePlacementsAndFramesAreRefusedAndChangeNothing) {
  TileMap map(TileMapOptions{});
  const cv::Mat frame = texture(100, 80, 5);
  Eigen::Matrix3d nan = similarity(1, 0, 0, 0);
  nan(0, 2) = std::nan("");
  Eigen::Matrix3d horizon = similarity(1, 0, 0, 0);
  horizon(2, 1) = -0.02;  // row 79's points lie beyond the horizon (w < 0)
  Eigen::Matrix3d huge = similarity(1e5, 0, 0, 0);
  for (const Eigen::Matrix3d& h : {nan, Eigen::Matrix3d::Zero().eval(), horizon, huge}) {
    const Status s = map.blend(frame, h);
    EXPECT_FALSE(s.ok());
    std::printf("[ map ] refused: %s\n", s.message().c_str());
  }
  EXPECT_FALSE(map.blend(cv::Mat(), similarity(1, 0, 0, 0)).ok());
  EXPECT_FALSE(map.blend(cv::Mat(10, 10, CV_8UC1, cv::Scalar(5)), similarity(1, 0, 0, 0)).ok());
  EXPECT_EQ(map.stats().tiles, 0);
  EXPECT_EQ(map.stats().frames, 0);
  TileMapOptions bad;
  bad.tile_px = 8;
  EXPECT_THROW(TileMap{bad}, std::invalid_argument);
}

// Two frames of one textured ground, the second 100 px on, agree where they overlap but over a
// patch in the overlap's middle, where the second shows the ground 8 px displaced (parallax: a hill
// the heights missed). Cut in, the seam goes around the patch: every pixel of it comes from one
// frame; the seam's pixels differ between the frames far less than the overlap's. Averaged in (the
// running mean), the patch shows both frames at once.
TEST(TileMap, ASeamCutsAroundWhereTwoFramesDisagree) {
  cv::Mat ground(120, 320, CV_8UC3);
  cv::randu(ground, 0, 255);
  cv::GaussianBlur(ground, ground, cv::Size(0, 0), 1.5);
  const cv::Mat a = ground(cv::Rect(0, 0, 200, 120)).clone();
  cv::Mat b = ground(cv::Rect(100, 0, 200, 120)).clone();
  const cv::Rect patch(145, 35, 30, 50);  // map px (b's 45..75)
  ground(patch + cv::Point(8, 0)).copyTo(b(patch - cv::Point(100, 0)));
  for (const bool cut : {true, false}) {
    TileMapOptions o;
    o.tile_px = 64;
    o.seam_cut = cut;
    TileMap map(o);
    ASSERT_TRUE(map.blend(a, similarity(1, 0, 0, 0)).ok());
    ASSERT_TRUE(map.blend(b, similarity(1, 0, 100, 0)).ok());
    cv::Mat colour, weight;
    ASSERT_TRUE(map.render(cv::Rect(0, 0, 300, 120), &colour, &weight).ok());
    int from_a = 0, from_b = 0, mixed = 0;
    for (int y = patch.y; y < patch.br().y; ++y) {
      for (int x = patch.x; x < patch.br().x; ++x) {
        const cv::Vec3b m = colour.at<cv::Vec3b>(y, x), pa = a.at<cv::Vec3b>(y, x),
                        pb = b.at<cv::Vec3b>(y, x - 100);
        const double da = cv::norm(cv::Vec3d(m) - cv::Vec3d(pa)), db = cv::norm(cv::Vec3d(m) - cv::Vec3d(pb));
        if (da <= 3.0)
          ++from_a;
        else if (db <= 3.0)
          ++from_b;
        else
          ++mixed;
      }
    }
    std::printf(
        "[ map ] seam cut %d: patch from a %d, from b %d, mixed %d; seam difference %.1f, overlap %.1f\n",
        cut, from_a, from_b, mixed, map.stats().seams.seam_difference(),
        map.stats().seams.overlap_difference());
    if (cut) {
      EXPECT_EQ(map.stats().seams.cuts, 1);
      EXPECT_GE(std::max(from_a, from_b), patch.area() * 97 / 100);
      EXPECT_LT(map.stats().seams.seam_difference(), 0.3 * map.stats().seams.overlap_difference());
    } else {
      EXPECT_GT(mixed, patch.area() / 2);
      EXPECT_EQ(map.stats().seams.cuts, 0);
    }
    EXPECT_EQ(cv::countNonZero(weight), 300 * 120);
  }
}

}  // namespace
}  // namespace skystitch
