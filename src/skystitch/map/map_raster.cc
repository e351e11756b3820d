// The map's rasters that are made in pieces (map_export.h): the local GeoTIFF written band by band,
// the COG, the preview and the XYZ tiles made from it without holding the map whole.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <set>
#include <utility>
#include <vector>

#include <gdal_utils.h>
#include <ogr_spatialref.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "skystitch/map/gdal_common.h"
#include "skystitch/map/map_export.h"

namespace skystitch {

using namespace gdal_detail;
namespace fs = std::filesystem;

namespace {

constexpr double kMercatorHalf = 20037508.342789244;  // pi x 6378137 m: Web Mercator's half extent
constexpr int kTile = 256;

// The map's box in Web Mercator metres (x0, y0, x1, y1) from points along its border.
Result<Eigen::Vector4d> mercator_box(const cv::Size& size, const MapGeoref& g) {
  OGRSpatialReference local, merc;
  local.importFromWkt(local_tm_wkt(g.reference).c_str());
  merc.importFromEPSG(3857);
  local.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  merc.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  std::unique_ptr<OGRCoordinateTransformation> t(OGRCreateCoordinateTransformation(&local, &merc));
  if (!t) return Status::error(gdal_error("no transformation into Web Mercator"));
  std::vector<double> x, y;
  constexpr int kSteps = 16;
  for (int i = 0; i <= kSteps; ++i) {
    const double f = static_cast<double>(i) / kSteps;
    const std::pair<double, double> border[4] = {{f, 0.0}, {f, 1.0}, {0.0, f}, {1.0, f}};
    for (const auto& [u, v] : border) {
      x.push_back(g.e_m + u * size.width * g.gsd_m);
      y.push_back(g.n_m - v * size.height * g.gsd_m);
    }
  }
  if (!t->Transform(static_cast<int>(x.size()), x.data(), y.data()))
    return Status::error(gdal_error("cannot transform the map's border into Web Mercator"));
  return Eigen::Vector4d(*std::min_element(x.begin(), x.end()), *std::min_element(y.begin(), y.end()),
                         *std::max_element(x.begin(), x.end()), *std::max_element(y.begin(), y.end()));
}

// Half the size, colour averaged with its alpha as weight (no dark rims where the map ends).
cv::Mat halve_bgra(const cv::Mat& bgra) {
  std::vector<cv::Mat> ch;
  cv::split(bgra, ch);
  cv::Mat a;
  ch[3].convertTo(a, CV_32F, 1.0 / 255);
  cv::Mat small_a;
  cv::resize(a, small_a, cv::Size(bgra.cols / 2, bgra.rows / 2), 0, 0, cv::INTER_AREA);
  for (int c = 0; c < 3; ++c) {
    cv::Mat f;
    ch[c].convertTo(f, CV_32F);
    cv::resize(f.mul(a), f, small_a.size(), 0, 0, cv::INTER_AREA);
    cv::divide(f, cv::max(small_a, 1e-6), f);
    f.convertTo(ch[c], CV_8U);
  }
  small_a.convertTo(ch[3], CV_8U, 255.0);
  cv::Mat out;
  cv::merge(ch, out);
  return out;
}

std::string tile_path(const std::string& dir, int z, int x, int y) {
  return (fs::path(dir) / std::to_string(z) / std::to_string(x) / (std::to_string(y) + ".png")).string();
}

// Writes `tile` (BGRA) unless it is fully transparent; true when written.
Result<bool> write_tile(const std::string& dir, int z, int x, int y, const cv::Mat& tile) {
  cv::Mat alpha;
  cv::extractChannel(tile, alpha, 3);
  if (cv::countNonZero(alpha) == 0) return false;
  const std::string file = tile_path(dir, z, x, y);
  std::error_code ec;
  fs::create_directories(fs::path(file).parent_path(), ec);
  if (ec || !cv::imwrite(file, tile)) return Status::error(file + ": cannot write the tile");
  return true;
}

// The finest zoom's tiles, a row of tiles at a time from a virtual warp of `src` onto their grid.
Result<std::set<std::pair<int, int>>> write_finest(const std::string& dir, GDALDatasetH src, int z,
                                                   const int box[4], double size) {
  const auto [tx, ty, tx1, ty1] = std::array<int, 4>{box[0], box[1], box[2], box[3]};
  const std::string te[4] = {
      std::to_string(tx * size - kMercatorHalf), std::to_string(kMercatorHalf - (ty1 + 1) * size),
      std::to_string((tx1 + 1) * size - kMercatorHalf), std::to_string(kMercatorHalf - ty * size)};
  const std::string w = std::to_string((tx1 - tx + 1) * kTile), h = std::to_string((ty1 - ty + 1) * kTile);
  std::vector<const char*> args = {"-t_srs",      "EPSG:3857", "-r",          "bilinear",    "-of",
                                   "VRT",         "-te",       te[0].c_str(), te[1].c_str(), te[2].c_str(),
                                   te[3].c_str(), "-ts",       w.c_str(),     h.c_str(),     nullptr};
  std::unique_ptr<GDALWarpAppOptions, OptionsDeleter> wo(
      GDALWarpAppOptionsNew(const_cast<char**>(args.data()), nullptr));
  if (!wo) return Status::error(gdal_error(dir + ": bad warp options"));
  int usage_error = 0;
  Dataset warped(GDALWarp("", nullptr, 1, &src, wo.get(), &usage_error));
  if (!warped || GDALGetRasterCount(warped.get()) < 4)
    return Status::error(gdal_error(dir + ": cannot warp the map into Web Mercator"));
  const int cols = GDALGetRasterXSize(warped.get());
  std::set<std::pair<int, int>> written;
  int bands[4] = {3, 2, 1, 4};  // B, G, R, A from GDAL's R, G, B, A
  cv::Mat strip(kTile, cols, CV_8UC4);
  for (int r = 0; r <= ty1 - ty; ++r) {
    if (GDALDatasetRasterIO(warped.get(), GF_Read, 0, r * kTile, cols, kTile, strip.data, cols, kTile,
                            GDT_Byte, 4, bands, 4, static_cast<int>(strip.step), 1) != CE_None)
      return Status::error(gdal_error(dir + ": cannot read the warped map"));
    for (int c = 0; c <= tx1 - tx; ++c) {
      auto ok = write_tile(dir, z, tx + c, ty + r, strip(cv::Rect(c * kTile, 0, kTile, kTile)));
      if (!ok.ok()) return ok.status();
      if (*ok) written.insert({tx + c, ty + r});
    }
  }
  return written;
}

// Zoom z - 1 from zoom z's tiles on disk: each parent from its four children, halved.
Result<std::set<std::pair<int, int>>> write_parents(const std::string& dir, int z,
                                                    const std::set<std::pair<int, int>>& children) {
  std::set<std::pair<int, int>> parents, written;
  for (const auto& [x, y] : children) parents.insert({x / 2, y / 2});
  for (const auto& [px, py] : parents) {
    cv::Mat quad(2 * kTile, 2 * kTile, CV_8UC4, cv::Scalar(0, 0, 0, 0));
    for (int q = 0; q < 4; ++q) {
      const int cx = 2 * px + q % 2, cy = 2 * py + q / 2;
      if (!children.count({cx, cy})) continue;
      const cv::Mat child = cv::imread(tile_path(dir, z, cx, cy), cv::IMREAD_UNCHANGED);
      if (child.type() != CV_8UC4 || child.rows != kTile || child.cols != kTile)
        return Status::error(tile_path(dir, z, cx, cy) + ": cannot read the tile back");
      child.copyTo(quad(cv::Rect((q % 2) * kTile, (q / 2) * kTile, kTile, kTile)));
    }
    auto ok = write_tile(dir, z - 1, px, py, halve_bgra(quad));
    if (!ok.ok()) return ok.status();
    if (*ok) written.insert({px, py});
  }
  return written;
}

Status write_tilejson(const std::string& dir, const XyzTilesReport& r, const Eigen::Vector4d& b) {
  auto lon = [](double x) { return x / kMercatorHalf * 180.0; };
  auto lat = [](double y) {
    return std::atan(std::sinh(y / kMercatorHalf * std::numbers::pi)) * 180.0 / std::numbers::pi;
  };
  std::ofstream json(fs::path(dir) / "tiles.json");
  char buf[512];
  std::snprintf(buf, sizeof(buf),
                "{\"tilejson\": \"3.0.0\", \"tiles\": [\"{z}/{x}/{y}.png\"], \"scheme\": \"xyz\", "
                "\"minzoom\": %d, \"maxzoom\": %d, \"bounds\": [%.8f, %.8f, %.8f, %.8f], "
                "\"center\": [%.8f, %.8f, %d]}\n",
                r.min_zoom, r.max_zoom, lon(b[0]), lat(b[1]), lon(b[2]), lat(b[3]), lon(0.5 * (b[0] + b[2])),
                lat(0.5 * (b[1] + b[3])), r.max_zoom);
  json << buf;
  if (!json) return Status::error(dir + "/tiles.json: cannot write");
  return Status();
}

Result<XyzTilesReport> xyz_from(const std::string& dir, GDALDatasetH src, const MapGeoref& georef) {
  const cv::Size size(GDALGetRasterXSize(src), GDALGetRasterYSize(src));
  auto box = mercator_box(size, georef);
  if (!box.ok()) return Status::error(dir + ": " + box.status().message());
  // Mercator stretches the ground by 1 / cos(latitude): the zoom whose pixel is nearest the GSD there.
  const double stretch = 1.0 / std::cos(georef.reference.lat_deg * std::numbers::pi / 180.0);
  XyzTilesReport report;
  report.max_zoom = std::clamp(
      static_cast<int>(std::lround(std::log2(2 * kMercatorHalf / (kTile * georef.gsd_m * stretch)))), 0, 24);
  const double tile_m = 2 * kMercatorHalf / std::ldexp(1.0, report.max_zoom);
  const int tiles[4] = {static_cast<int>(std::floor(((*box)[0] + kMercatorHalf) / tile_m)),
                        static_cast<int>(std::floor((kMercatorHalf - (*box)[3]) / tile_m)),
                        static_cast<int>(std::floor(((*box)[2] + kMercatorHalf) / tile_m)),
                        static_cast<int>(std::floor((kMercatorHalf - (*box)[1]) / tile_m))};
  if (int64_t{tiles[2] - tiles[0] + 1} * (tiles[3] - tiles[1] + 1) > 16'000'000)
    return Status::error(dir + ": too many tiles at zoom " + std::to_string(report.max_zoom));
  auto level = write_finest(dir, src, report.max_zoom, tiles, tile_m);
  if (!level.ok()) return level.status();
  report.tiles = static_cast<int64_t>(level->size());
  report.min_zoom = report.max_zoom;
  while (level->size() > 1 && report.min_zoom > 0) {
    level = write_parents(dir, report.min_zoom, *level);
    if (!level.ok()) return level.status();
    report.tiles += static_cast<int64_t>(level->size());
    --report.min_zoom;
  }
  if (Status st = write_tilejson(dir, report, *box); !st) return st;
  return report;
}

Result<Dataset> open_local(const std::string& path) {
  register_gdal();
  Dataset ds(GDALOpen(path.c_str(), GA_ReadOnly));
  if (!ds || GDALGetRasterCount(ds.get()) != 4)
    return Status::error(gdal_error(path + ": cannot open the map"));
  return ds;
}

}  // namespace

Result<XyzTilesReport> write_xyz_tiles(const std::string& dir, const cv::Mat& colour, const cv::Mat& weight,
                                       const MapGeoref& georef) {
  if (colour.empty() || colour.type() != CV_8UC3 || weight.type() != CV_8UC1 ||
      weight.size() != colour.size())
    return Status::error(dir + ": the map to tile is empty or not BGR with a weight of its size");
  if (!(georef.gsd_m > 0)) return Status::error(dir + ": the map's ground sample distance must be positive");
  register_gdal();
  auto src = memory_dataset(colour, weight, georef);
  if (!src.ok()) return Status::error(dir + ": " + src.status().message());
  return xyz_from(dir, src->get(), georef);
}

Result<XyzTilesReport> write_xyz_tiles_from(const std::string& dir, const std::string& local_path,
                                            const MapGeoref& georef) {
  if (!(georef.gsd_m > 0)) return Status::error(dir + ": the map's ground sample distance must be positive");
  auto src = open_local(local_path);
  if (!src.ok()) return src.status();
  return xyz_from(dir, src->get(), georef);
}

Status write_local_geotiff(const std::string& path, int width, int height, const MapRows& rows,
                           const MapGeoref& g) {
  if (width <= 0 || height <= 0 || !(g.gsd_m > 0))
    return Status::error(path + ": an empty map or no ground sample distance");
  register_gdal();
  GDALDriverH gtiff = GDALGetDriverByName("GTiff");
  if (!gtiff) return Status::error(path + ": GDAL has no GTiff driver");
  const char* create[] = {"TILED=YES",        "BLOCKXSIZE=512", "BLOCKYSIZE=512",   "INTERLEAVE=PIXEL",
                          "COMPRESS=DEFLATE", "ZLEVEL=1",       "BIGTIFF=IF_SAFER", nullptr};
  Dataset ds(GDALCreate(gtiff, path.c_str(), width, height, 4, GDT_Byte, const_cast<char**>(create)));
  if (!ds) return Status::error(gdal_error(path + ": cannot create the map's GeoTIFF"));
  double gt[6] = {g.e_m, g.gsd_m, 0.0, g.n_m, 0.0, -g.gsd_m};
  GDALSetGeoTransform(ds.get(), gt);
  GDALSetProjection(ds.get(), local_tm_wkt(g.reference).c_str());
  const GDALColorInterp interp[4] = {GCI_RedBand, GCI_GreenBand, GCI_BlueBand, GCI_AlphaBand};
  for (int b = 0; b < 4; ++b) GDALSetRasterColorInterpretation(GDALGetRasterBand(ds.get(), b + 1), interp[b]);
  int bands[4] = {3, 2, 1, 4};  // buffer B, G, R, A into GDAL's R, G, B, A
  constexpr int kBand = 512;
  for (int y0 = 0; y0 < height; y0 += kBand) {
    const int n = std::min(kBand, height - y0);
    cv::Mat colour, weight;
    if (Status st = rows(y0, n, &colour, &weight); !st) return st;
    if (colour.type() != CV_8UC3 || colour.rows != n || colour.cols != width ||
        weight.size() != colour.size() || weight.type() != CV_8UC1)
      return Status::error(path + ": a band of the map came back with the wrong size or type");
    cv::Mat bgra;
    cv::cvtColor(colour, bgra, cv::COLOR_BGR2BGRA);
    cv::insertChannel(weight > 0, bgra, 3);
    if (GDALDatasetRasterIO(ds.get(), GF_Write, 0, y0, width, n, bgra.data, width, n, GDT_Byte, 4, bands, 4,
                            static_cast<int>(bgra.step), 1) != CE_None)
      return Status::error(gdal_error(path + ": cannot write the map"));
  }
  return Status();
}

Status write_geotiff_from(const std::string& path, const std::string& local_path, const MapGeoref& georef,
                          MapCrs crs, int* epsg) {
  auto src = open_local(local_path);
  if (!src.ok()) return src.status();
  return warp_to_cog(path, src->get(), georef, crs, false, epsg);
}

Status read_local_preview(const std::string& local_path, int max_px, cv::Mat* colour, cv::Mat* weight) {
  auto src = open_local(local_path);
  if (!src.ok()) return src.status();
  const int w = GDALGetRasterXSize(src->get()), h = GDALGetRasterYSize(src->get());
  const double s = std::min(1.0, static_cast<double>(max_px) / std::max(w, h));
  const int pw = std::max(1, static_cast<int>(std::lround(w * s))),
            ph = std::max(1, static_cast<int>(std::lround(h * s)));
  cv::Mat bgra(ph, pw, CV_8UC4);
  int bands[4] = {3, 2, 1, 4};
  GDALRasterIOExtraArg extra;
  INIT_RASTERIO_EXTRA_ARG(extra);
  extra.eResampleAlg = GRIORA_Average;
  if (GDALDatasetRasterIOEx(src->get(), GF_Read, 0, 0, w, h, bgra.data, pw, ph, GDT_Byte, 4, bands, 4,
                            static_cast<GSpacing>(bgra.step), 1, &extra) != CE_None)
    return Status::error(gdal_error(local_path + ": cannot read the preview"));
  cv::cvtColor(bgra, *colour, cv::COLOR_BGRA2BGR);
  cv::extractChannel(bgra, *weight, 3);
  return Status();
}

}  // namespace skystitch
