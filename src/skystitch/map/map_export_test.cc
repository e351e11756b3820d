#include "skystitch/map/map_export.h"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "skystitch/util/testing.h"

namespace skystitch {
namespace {

namespace fs = std::filesystem;

// Web Mercator pixel (global, at zoom z) of a WGS84 point.
cv::Point2d mercator_pixel(const Geodetic& g, int z) {
  const double n = 256.0 * std::ldexp(1.0, z);
  const double lat = g.lat_deg * std::numbers::pi / 180.0;
  return {(g.lon_deg + 180.0) / 360.0 * n,
          (1.0 - std::log(std::tan(lat) + 1.0 / std::cos(lat)) / std::numbers::pi) / 2.0 * n};
}

// The BGRA pixel of the tile folder at a global pixel of zoom z (alpha 0 where no tile is).
cv::Vec4b tile_pixel(const std::string& dir, int z, cv::Point2d p) {
  const int tx = static_cast<int>(p.x) / 256, ty = static_cast<int>(p.y) / 256;
  const std::string path =
      dir + "/" + std::to_string(z) + "/" + std::to_string(tx) + "/" + std::to_string(ty) + ".png";
  if (!fs::exists(path)) return {0, 0, 0, 0};
  const cv::Mat tile = cv::imread(path, cv::IMREAD_UNCHANGED);
  if (tile.empty()) return {0, 0, 0, 0};
  EXPECT_EQ(tile.type(), CV_8UC4);
  return tile.at<cv::Vec4b>(static_cast<int>(p.y) % 256, static_cast<int>(p.x) % 256);
}

// A 1200 x 800 px map at 5 cm/px: grey where mapped, its right third unmapped, and three 9 px
// markers (red, green, blue) at known ground points; the tiles must put each where its latitude and
// longitude fall, at every zoom down to one tile.
TEST(XyzTiles, PutEveryMarkerWhereItsCoordinatesFallAtEveryZoom) {
  testing::TempDir dir("xyz_tiles");
  const Geodetic reference{51.5, -0.12, 30.0};
  const MapGeoref georef{reference, -30.0, 20.0, 0.05};
  cv::Mat colour(800, 1200, CV_8UC3, cv::Scalar(128, 128, 128));
  cv::Mat weight(800, 1200, CV_8UC1, cv::Scalar(1));
  weight(cv::Rect(800, 0, 400, 800)).setTo(0);
  const cv::Point markers[3] = {{100, 100}, {400, 600}, {700, 300}};
  const cv::Scalar marker_bgr[3] = {{0, 0, 255}, {0, 255, 0}, {255, 0, 0}};
  for (int i = 0; i < 3; ++i)
    cv::rectangle(colour, cv::Rect(markers[i].x - 4, markers[i].y - 4, 9, 9), marker_bgr[i], cv::FILLED);
  auto r = write_xyz_tiles(dir.file("xyz"), colour, weight, georef);
  ASSERT_TRUE(r.ok()) << r.status().message();
  // 5 cm at 51.5 N is 8.03 cm of Mercator: zoom 21's pixel (7.46 cm) is the nearest.
  EXPECT_EQ(r->max_zoom, 21);
  EXPECT_GT(r->tiles, 10);
  std::ifstream in(dir.file("xyz/tiles.json"));
  const nlohmann::json tj = nlohmann::json::parse(in);
  EXPECT_EQ(tj["tilejson"], "3.0.0");
  EXPECT_EQ(tj["maxzoom"], r->max_zoom);
  EXPECT_EQ(tj["minzoom"], r->min_zoom);
  const LocalEnu enu(reference);
  for (int z = r->max_zoom; z >= r->min_zoom; --z) {
    const int written =
        static_cast<int>(std::distance(fs::recursive_directory_iterator(dir.file("xyz/" + std::to_string(z))),
                                       fs::recursive_directory_iterator()));
    EXPECT_GT(written, 0) << "zoom " << z;
    if (z < r->max_zoom - 3) continue;  // the markers shrink below a pixel further down
    for (int i = 0; i < 3; ++i) {
      const Geodetic g = enu.geodetic_from_enu({georef.e_m + (markers[i].x + 0.5) * georef.gsd_m,
                                                georef.n_m - (markers[i].y + 0.5) * georef.gsd_m, 0.0});
      const cv::Vec4b px = tile_pixel(dir.file("xyz"), z, mercator_pixel(g, z));
      EXPECT_EQ(px[3], 255) << "zoom " << z << " marker " << i;
      for (int c = 0; c < 3; ++c)
        EXPECT_NEAR(px[c], marker_bgr[i][c], z == r->max_zoom ? 10 : 90) << "zoom " << z << " marker " << i;
    }
  }
  // The unmapped third is transparent, and the coarsest zoom is one tile holding the whole map.
  const Geodetic empty =
      enu.geodetic_from_enu({georef.e_m + 1100 * georef.gsd_m, georef.n_m - 400 * georef.gsd_m, 0.0});
  EXPECT_EQ(tile_pixel(dir.file("xyz"), r->max_zoom, mercator_pixel(empty, r->max_zoom))[3], 0);
  int coarsest = 0;
  for (const auto& e : fs::recursive_directory_iterator(dir.file("xyz/" + std::to_string(r->min_zoom))))
    coarsest += e.is_regular_file();
  EXPECT_EQ(coarsest, 1);
  // 96 x 64 m of Mercator: one zoom-18 tile (153 m) holds it unless it straddles a tile's edge.
  EXPECT_LE(r->min_zoom, 18);
  EXPECT_GE(r->min_zoom, 16);
}

TEST(XyzTiles, RefusesAnEmptyMapOrNoGsd) {
  testing::TempDir dir("xyz_bad");
  EXPECT_FALSE(write_xyz_tiles(dir.file("a"), cv::Mat(), cv::Mat(), MapGeoref{{1, 2, 3}, 0, 0, 0.1}).ok());
  const cv::Mat c(10, 10, CV_8UC3, cv::Scalar(1, 2, 3)), w(10, 10, CV_8UC1, cv::Scalar(1));
  EXPECT_FALSE(write_xyz_tiles(dir.file("b"), c, w, MapGeoref{{1, 2, 3}, 0, 0, 0.0}).ok());
}

}  // namespace
}  // namespace skystitch
