#include "skystitch/map/map_export.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <memory>
#include <mutex>
#include <numbers>

#include <gdal_priv.h>
#include <gdal_utils.h>
#include <ogr_spatialref.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "skystitch/geo/utm.h"

namespace skystitch {

namespace {

void register_gdal() {
  static std::once_flag once;
  std::call_once(once, [] {
    GDALAllRegister();
    CPLSetConfigOption("CPL_LOG", "/dev/null");  // errors come back through CPLGetLastErrorMsg
    CPLSetErrorHandler(CPLQuietErrorHandler);
  });
}

std::string gdal_error(const std::string& what) {
  const char* m = CPLGetLastErrorMsg();
  return what + (m && *m ? std::string(": ") + m : std::string());
}

struct DatasetCloser {
  void operator()(GDALDatasetH d) const {
    if (d) GDALClose(d);
  }
};
using Dataset = std::unique_ptr<void, DatasetCloser>;

struct OptionsDeleter {
  void operator()(GDALWarpAppOptions* o) const { GDALWarpAppOptionsFree(o); }
};

std::string local_tm_wkt(const Geodetic& reference) {
  OGRSpatialReference srs;
  char buf[256];
  std::snprintf(buf, sizeof(buf),
                "+proj=tmerc +lat_0=%.10f +lon_0=%.10f +k=1 +x_0=0 +y_0=0 +datum=WGS84 +units=m +no_defs",
                reference.lat_deg, reference.lon_deg);
  srs.importFromProj4(buf);
  char* wkt = nullptr;
  srs.exportToWkt(&wkt);
  std::string out = wkt ? wkt : "";
  CPLFree(wkt);
  return out;
}

// The map piece as an in-memory RGBA dataset in the local transverse Mercator system.
Result<Dataset> memory_dataset(const cv::Mat& colour, const cv::Mat& weight, const MapGeoref& g) {
  GDALDriverH mem = GDALGetDriverByName("MEM");
  if (!mem) return Status::error("GDAL has no MEM driver");
  Dataset ds(GDALCreate(mem, "", colour.cols, colour.rows, 4, GDT_Byte, nullptr));
  if (!ds) return Status::error(gdal_error("cannot create an in-memory raster"));
  double gt[6] = {g.e_m, g.gsd_m, 0.0, g.n_m, 0.0, -g.gsd_m};
  GDALSetGeoTransform(ds.get(), gt);
  GDALSetProjection(ds.get(), local_tm_wkt(g.reference).c_str());
  std::vector<cv::Mat> bgr;
  cv::split(colour, bgr);
  cv::Mat alpha = weight > 0;
  const cv::Mat planes[4] = {bgr[2], bgr[1], bgr[0], alpha};
  const GDALColorInterp interp[4] = {GCI_RedBand, GCI_GreenBand, GCI_BlueBand, GCI_AlphaBand};  // as planes
  for (int b = 0; b < 4; ++b) {
    GDALRasterBandH band = GDALGetRasterBand(ds.get(), b + 1);
    GDALSetRasterColorInterpretation(band, interp[b]);
    cv::Mat plane = planes[b].isContinuous() ? planes[b] : planes[b].clone();
    if (GDALRasterIO(band, GF_Write, 0, 0, plane.cols, plane.rows, plane.data, plane.cols, plane.rows,
                     GDT_Byte, 0, 0) != CE_None)
      return Status::error(gdal_error("cannot fill the in-memory raster"));
  }
  return ds;
}

}  // namespace

int utm_epsg(const Geodetic& point) { return (point.lat_deg >= 0 ? 32600 : 32700) + utm_zone(point.lon_deg); }

namespace {

// Warps an in-memory dataset in the local system into the output's and writes it as a COG.
Status warp_to_cog(const std::string& path, GDALDatasetH in, const MapGeoref& georef, MapCrs crs,
                   bool heights, int* epsg) {
  const int code = crs == MapCrs::kUtm ? utm_epsg(georef.reference) : 4326;
  const std::string target = "EPSG:" + std::to_string(code);
  // Bilinear; colour carries the source's alpha band as the output's, heights their NaN as nodata.
  std::vector<const char*> args = {"-t_srs", target.c_str(), "-r", "bilinear", "-of", "MEM"};
  if (heights) args.insert(args.end(), {"-srcnodata", "nan", "-dstnodata", "nan"});
  args.push_back(nullptr);
  std::unique_ptr<GDALWarpAppOptions, OptionsDeleter> wo(
      GDALWarpAppOptionsNew(const_cast<char**>(args.data()), nullptr));
  if (!wo) return Status::error(gdal_error(path + ": bad warp options"));
  int usage_error = 0;
  Dataset warped(GDALWarp("", nullptr, 1, &in, wo.get(), &usage_error));
  if (!warped) return Status::error(gdal_error(path + ": cannot warp the map into " + target));
  if (!heights) {
    const GDALColorInterp interp[4] = {GCI_RedBand, GCI_GreenBand, GCI_BlueBand, GCI_AlphaBand};
    for (int b = 0; b < std::min(4, GDALGetRasterCount(warped.get())); ++b)
      GDALSetRasterColorInterpretation(GDALGetRasterBand(warped.get(), b + 1), interp[b]);
  }
  GDALDriverH cog = GDALGetDriverByName("COG");
  if (!cog) return Status::error(path + ": GDAL has no COG driver");
  const char* create[] = {"COMPRESS=DEFLATE", "BLOCKSIZE=512", "OVERVIEWS=AUTO",
                          heights ? "PREDICTOR=YES" : nullptr, nullptr};
  Dataset out(
      GDALCreateCopy(cog, path.c_str(), warped.get(), FALSE, const_cast<char**>(create), nullptr, nullptr));
  if (!out) return Status::error(gdal_error(path + ": cannot write the GeoTIFF"));
  if (epsg) *epsg = code;
  return Status();
}

}  // namespace

Status write_geotiff(const std::string& path, const cv::Mat& colour, const cv::Mat& weight,
                     const MapGeoref& georef, MapCrs crs, int* epsg) {
  if (colour.empty() || colour.type() != CV_8UC3 || weight.type() != CV_8UC1 ||
      weight.size() != colour.size())
    return Status::error(path + ": the map to write is empty or not BGR with a weight of its size");
  if (!(georef.gsd_m > 0)) return Status::error(path + ": the map's ground sample distance must be positive");
  register_gdal();
  auto src = memory_dataset(colour, weight, georef);
  if (!src.ok()) return Status::error(path + ": " + src.status().message());
  return warp_to_cog(path, src->get(), georef, crs, false, epsg);
}

namespace {

constexpr double kMercatorHalf = 20037508.342789244;  // pi x 6378137 m: Web Mercator's half extent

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

// The tiles of one zoom: `level` (BGRA) is tile (tx, ty)'s top-left corner onwards.
Result<int64_t> write_level(const std::string& dir, int z, const cv::Mat& level, int tx, int ty) {
  int64_t written = 0;
  for (int r = 0; r * 256 < level.rows; ++r) {
    for (int c = 0; c * 256 < level.cols; ++c) {
      const cv::Mat tile = level(cv::Rect(c * 256, r * 256, 256, 256));
      std::vector<cv::Mat> ch;
      cv::split(tile, ch);
      if (cv::countNonZero(ch[3]) == 0) continue;
      const std::filesystem::path folder =
          std::filesystem::path(dir) / std::to_string(z) / std::to_string(tx + c);
      std::error_code ec;
      std::filesystem::create_directories(folder, ec);
      const std::string file = (folder / (std::to_string(ty + r) + ".png")).string();
      if (ec || !cv::imwrite(file, tile)) return Status::error(file + ": cannot write the tile");
      ++written;
    }
  }
  return written;
}

// `level` grown with transparent tiles so that it starts on an even tile and spans whole pairs.
cv::Mat pad_to_pairs(const cv::Mat& level, int* tx, int* ty) {
  const int left = (*tx % 2) * 256, top = (*ty % 2) * 256;
  const int w = level.cols + left, h = level.rows + top;
  cv::Mat out;
  cv::copyMakeBorder(level, out, top, (h / 256) % 2 * 256, left, (w / 256) % 2 * 256, cv::BORDER_CONSTANT,
                     cv::Scalar(0, 0, 0, 0));
  *tx -= *tx % 2;
  *ty -= *ty % 2;
  return out;
}

}  // namespace

Result<XyzTilesReport> write_xyz_tiles(const std::string& dir, const cv::Mat& colour, const cv::Mat& weight,
                                       const MapGeoref& georef) {
  if (colour.empty() || colour.type() != CV_8UC3 || weight.type() != CV_8UC1 ||
      weight.size() != colour.size())
    return Status::error(dir + ": the map to tile is empty or not BGR with a weight of its size");
  if (!(georef.gsd_m > 0)) return Status::error(dir + ": the map's ground sample distance must be positive");
  register_gdal();
  auto box = mercator_box(colour.size(), georef);
  if (!box.ok()) return Status::error(dir + ": " + box.status().message());
  // Mercator stretches the ground by 1 / cos(latitude): the zoom whose pixel is nearest the GSD there.
  const double stretch = 1.0 / std::cos(georef.reference.lat_deg * std::numbers::pi / 180.0);
  XyzTilesReport report;
  report.max_zoom = std::clamp(
      static_cast<int>(std::lround(std::log2(2 * kMercatorHalf / (256 * georef.gsd_m * stretch)))), 0, 24);
  const double size = 2 * kMercatorHalf / std::ldexp(1.0, report.max_zoom);  // one tile (m)
  int tx = static_cast<int>(std::floor(((*box)[0] + kMercatorHalf) / size));
  int ty = static_cast<int>(std::floor((kMercatorHalf - (*box)[3]) / size));
  const int tx1 = static_cast<int>(std::floor(((*box)[2] + kMercatorHalf) / size));
  const int ty1 = static_cast<int>(std::floor((kMercatorHalf - (*box)[1]) / size));
  const int64_t pixels = int64_t{tx1 - tx + 1} * (ty1 - ty + 1) * 256 * 256;
  if (pixels > 1'000'000'000)
    return Status::error(dir + ": too many tiles at zoom " + std::to_string(report.max_zoom));
  // The whole map warped once onto the finest zoom's tile grid.
  auto src = memory_dataset(colour, weight, georef);
  if (!src.ok()) return Status::error(dir + ": " + src.status().message());
  const std::string te[4] = {
      std::to_string(tx * size - kMercatorHalf), std::to_string(kMercatorHalf - (ty1 + 1) * size),
      std::to_string((tx1 + 1) * size - kMercatorHalf), std::to_string(kMercatorHalf - ty * size)};
  const std::string tr = std::to_string(size / 256);
  std::vector<const char*> args = {"-t_srs",      "EPSG:3857", "-r",          "bilinear",    "-of",
                                   "MEM",         "-te",       te[0].c_str(), te[1].c_str(), te[2].c_str(),
                                   te[3].c_str(), "-ts",       nullptr,       nullptr,       nullptr};
  const std::string w = std::to_string((tx1 - tx + 1) * 256), h = std::to_string((ty1 - ty + 1) * 256);
  args[12] = w.c_str();
  args[13] = h.c_str();
  std::unique_ptr<GDALWarpAppOptions, OptionsDeleter> wo(
      GDALWarpAppOptionsNew(const_cast<char**>(args.data()), nullptr));
  if (!wo) return Status::error(gdal_error(dir + ": bad warp options"));
  GDALDatasetH in = src->get();
  int usage_error = 0;
  Dataset warped(GDALWarp("", nullptr, 1, &in, wo.get(), &usage_error));
  if (!warped || GDALGetRasterCount(warped.get()) < 4)
    return Status::error(gdal_error(dir + ": cannot warp the map into Web Mercator"));
  const int cols = GDALGetRasterXSize(warped.get()), rows = GDALGetRasterYSize(warped.get());
  std::vector<cv::Mat> planes(4);
  const int band_of[4] = {3, 2, 1, 4};  // B, G, R, A from GDAL's R, G, B, A
  for (int c = 0; c < 4; ++c) {
    planes[static_cast<size_t>(c)].create(rows, cols, CV_8U);
    if (GDALRasterIO(GDALGetRasterBand(warped.get(), band_of[c]), GF_Read, 0, 0, cols, rows,
                     planes[static_cast<size_t>(c)].data, cols, rows, GDT_Byte, 0, 0) != CE_None)
      return Status::error(gdal_error(dir + ": cannot read the warped map"));
  }
  warped.reset();
  cv::Mat level;
  cv::merge(planes, level);
  planes.clear();
  for (int z = report.max_zoom;; --z) {
    auto n = write_level(dir, z, level, tx, ty);
    if (!n.ok()) return n.status();
    report.tiles += *n;
    report.min_zoom = z;
    if (z == 0 || (level.cols <= 256 && level.rows <= 256)) break;
    level = halve_bgra(pad_to_pairs(level, &tx, &ty));
    tx /= 2;
    ty /= 2;
  }
  // TileJSON: bounds in degrees from the Mercator box.
  auto lon = [](double x) { return x / kMercatorHalf * 180.0; };
  auto lat = [](double y) {
    return std::atan(std::sinh(y / kMercatorHalf * std::numbers::pi)) * 180.0 / std::numbers::pi;
  };
  const Eigen::Vector4d& b = *box;
  std::ofstream json(std::filesystem::path(dir) / "tiles.json");
  char buf[512];
  std::snprintf(buf, sizeof(buf),
                "{\"tilejson\": \"3.0.0\", \"tiles\": [\"{z}/{x}/{y}.png\"], \"scheme\": \"xyz\", "
                "\"minzoom\": %d, \"maxzoom\": %d, \"bounds\": [%.8f, %.8f, %.8f, %.8f], "
                "\"center\": [%.8f, %.8f, %d]}\n",
                report.min_zoom, report.max_zoom, lon(b[0]), lat(b[1]), lon(b[2]), lat(b[3]),
                lon(0.5 * (b[0] + b[2])), lat(0.5 * (b[1] + b[3])), report.max_zoom);
  json << buf;
  if (!json) return Status::error(dir + "/tiles.json: cannot write");
  return report;
}

Status write_height_geotiff(const std::string& path, const cv::Mat& heights, const MapGeoref& georef,
                            MapCrs crs, int* epsg) {
  if (heights.empty() || heights.type() != CV_32F)
    return Status::error(path + ": the heights to write are empty or not 32-bit floats");
  if (!(georef.gsd_m > 0)) return Status::error(path + ": the height map's cell size must be positive");
  register_gdal();
  GDALDriverH mem = GDALGetDriverByName("MEM");
  if (!mem) return Status::error("GDAL has no MEM driver");
  Dataset ds(GDALCreate(mem, "", heights.cols, heights.rows, 1, GDT_Float32, nullptr));
  if (!ds) return Status::error(gdal_error(path + ": cannot create an in-memory raster"));
  double gt[6] = {georef.e_m, georef.gsd_m, 0.0, georef.n_m, 0.0, -georef.gsd_m};
  GDALSetGeoTransform(ds.get(), gt);
  GDALSetProjection(ds.get(), local_tm_wkt(georef.reference).c_str());
  GDALRasterBandH band = GDALGetRasterBand(ds.get(), 1);
  GDALSetRasterNoDataValue(band, std::numeric_limits<double>::quiet_NaN());
  // Heights above the ellipsoid: the local up plus the reference's own height.
  cv::Mat ellipsoidal = heights + georef.reference.alt_m;
  if (GDALRasterIO(band, GF_Write, 0, 0, ellipsoidal.cols, ellipsoidal.rows, ellipsoidal.data,
                   ellipsoidal.cols, ellipsoidal.rows, GDT_Float32, 0, 0) != CE_None)
    return Status::error(gdal_error(path + ": cannot fill the in-memory raster"));
  return warp_to_cog(path, ds.get(), georef, crs, true, epsg);
}

Result<std::vector<GeoSample>> read_height_samples(const std::string& path) {
  register_gdal();
  Dataset ds(GDALOpen(path.c_str(), GA_ReadOnly));
  if (!ds) return Status::error(gdal_error(path + ": GDAL cannot open it"));
  if (GDALGetRasterCount(ds.get()) < 1) return Status::error(path + ": no band");
  const int w = GDALGetRasterXSize(ds.get()), h = GDALGetRasterYSize(ds.get());
  double gt[6];
  if (GDALGetGeoTransform(ds.get(), gt) != CE_None) return Status::error(path + ": no geotransform");
  std::vector<float> values(static_cast<size_t>(w) * static_cast<size_t>(h));
  if (GDALRasterIO(GDALGetRasterBand(ds.get(), 1), GF_Read, 0, 0, w, h, values.data(), w, h, GDT_Float32, 0,
                   0) != CE_None)
    return Status::error(gdal_error(path + ": cannot read the heights"));
  OGRSpatialReference srs(GDALGetProjectionRef(ds.get())), wgs84;
  wgs84.SetWellKnownGeogCS("WGS84");
  srs.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  wgs84.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  std::unique_ptr<OGRCoordinateTransformation> to_wgs84(OGRCreateCoordinateTransformation(&srs, &wgs84));
  if (!to_wgs84) return Status::error(gdal_error(path + ": no transformation of its system to WGS84"));
  std::vector<GeoSample> out;
  for (int r = 0; r < h; ++r) {
    for (int c = 0; c < w; ++c) {
      const float v = values[static_cast<size_t>(r) * static_cast<size_t>(w) + static_cast<size_t>(c)];
      if (!std::isfinite(v)) continue;
      double x = gt[0] + (c + 0.5) * gt[1] + (r + 0.5) * gt[2],
             y = gt[3] + (c + 0.5) * gt[4] + (r + 0.5) * gt[5];
      if (!to_wgs84->Transform(1, &x, &y)) continue;
      out.push_back({y, x, v});
    }
  }
  return out;
}

Result<GeotiffInfo> read_geotiff_info(const std::string& path) {
  register_gdal();
  Dataset ds(GDALOpen(path.c_str(), GA_ReadOnly));
  if (!ds) return Status::error(gdal_error(path + ": GDAL cannot open it"));
  GeotiffInfo info;
  info.width = GDALGetRasterXSize(ds.get());
  info.height = GDALGetRasterYSize(ds.get());
  info.bands = GDALGetRasterCount(ds.get());
  double gt[6];
  if (GDALGetGeoTransform(ds.get(), gt) != CE_None) return Status::error(path + ": no geotransform");
  info.upper_left = {gt[0], gt[3]};
  info.lower_right = {gt[0] + info.width * gt[1] + info.height * gt[2],
                      gt[3] + info.width * gt[4] + info.height * gt[5]};
  OGRSpatialReference srs(GDALGetProjectionRef(ds.get()));
  srs.AutoIdentifyEPSG();
  const char* code = srs.GetAuthorityCode(nullptr);
  info.epsg = code ? std::atoi(code) : 0;
  if (info.bands >= 4) {
    info.has_alpha =
        GDALGetRasterColorInterpretation(GDALGetRasterBand(ds.get(), info.bands)) == GCI_AlphaBand;
  }
  return info;
}

struct GeoHeights::Impl {
  int width = 0, height = 0;
  double gt[6] = {0, 1, 0, 0, 0, -1};
  std::vector<float> values;
  LocalEnu enu{Geodetic{}};
  std::unique_ptr<OGRCoordinateTransformation> from_wgs84;
  double value(int c, int r) const {
    if (c < 0 || r < 0 || c >= width || r >= height) return std::numeric_limits<double>::quiet_NaN();
    return values[static_cast<size_t>(r) * static_cast<size_t>(width) + static_cast<size_t>(c)];
  }
};

GeoHeights::GeoHeights() : impl_(std::make_unique<Impl>()) {}
GeoHeights::GeoHeights(GeoHeights&&) noexcept = default;
GeoHeights& GeoHeights::operator=(GeoHeights&&) noexcept = default;
GeoHeights::~GeoHeights() = default;

Result<GeoHeights> GeoHeights::open(const std::string& path, const Geodetic& reference) {
  register_gdal();
  Dataset ds(GDALOpen(path.c_str(), GA_ReadOnly));
  if (!ds) return Status::error(gdal_error(path + ": GDAL cannot open it"));
  GeoHeights g;
  Impl& m = *g.impl_;
  m.width = GDALGetRasterXSize(ds.get());
  m.height = GDALGetRasterYSize(ds.get());
  if (GDALGetRasterCount(ds.get()) < 1 || GDALGetGeoTransform(ds.get(), m.gt) != CE_None)
    return Status::error(path + ": no band or no geotransform");
  m.values.resize(static_cast<size_t>(m.width) * static_cast<size_t>(m.height));
  if (GDALRasterIO(GDALGetRasterBand(ds.get(), 1), GF_Read, 0, 0, m.width, m.height, m.values.data(), m.width,
                   m.height, GDT_Float32, 0, 0) != CE_None)
    return Status::error(gdal_error(path + ": cannot read the heights"));
  for (float& v : m.values) v -= static_cast<float>(reference.alt_m);
  OGRSpatialReference srs(GDALGetProjectionRef(ds.get())), wgs84;
  wgs84.SetWellKnownGeogCS("WGS84");
  srs.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  wgs84.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  m.from_wgs84.reset(OGRCreateCoordinateTransformation(&wgs84, &srs));
  if (!m.from_wgs84) return Status::error(gdal_error(path + ": no transformation of WGS84 to its system"));
  m.enu = LocalEnu(reference);
  return g;
}

double GeoHeights::at(double e, double n) const {
  const Impl& m = *impl_;
  const Geodetic p = m.enu.geodetic_from_enu({e, n, 0.0});
  double x = p.lon_deg, y = p.lat_deg;
  if (!m.from_wgs84->Transform(1, &x, &y)) return std::numeric_limits<double>::quiet_NaN();
  // Pixel coordinates of a north-up raster, centres on integers.
  const double c = (x - m.gt[0]) / m.gt[1] - 0.5, r = (y - m.gt[3]) / m.gt[5] - 0.5;
  const int c0 = static_cast<int>(std::floor(c)), r0 = static_cast<int>(std::floor(r));
  const double fc = c - c0, fr = r - r0;
  return (1 - fr) * ((1 - fc) * m.value(c0, r0) + fc * m.value(c0 + 1, r0)) +
         fr * ((1 - fc) * m.value(c0, r0 + 1) + fc * m.value(c0 + 1, r0 + 1));
}

Status write_footprints_geojson(const std::string& path, const LocalEnu& enu,
                                const std::vector<FootprintFeature>& features) {
  std::ofstream out(path);
  if (!out) return Status::error(path + ": cannot write");
  out << "{\"type\":\"FeatureCollection\",\"features\":[\n";
  char buf[64];
  for (size_t f = 0; f < features.size(); ++f) {
    const Polygon& p = features[f].enu;
    out << "{\"type\":\"Feature\",\"properties\":" << features[f].properties_json
        << ",\"geometry\":{\"type\":\"Polygon\",\"coordinates\":[[";
    // RFC 7946: the exterior ring counter-clockwise, first vertex repeated last.
    Polygon ring = p;
    if (signed_area(ring) < 0) std::reverse(ring.begin(), ring.end());
    for (size_t v = 0; v <= ring.size() && !ring.empty(); ++v) {
      const Eigen::Vector2d& en = ring[v % ring.size()];
      const Geodetic g = enu.geodetic_from_enu({en.x(), en.y(), 0.0});
      std::snprintf(buf, sizeof(buf), "%s[%.8f,%.8f]", v ? "," : "", g.lon_deg, g.lat_deg);
      out << buf;
    }
    out << "]]}}" << (f + 1 < features.size() ? ",\n" : "\n");
  }
  out << "]}\n";
  if (!out) return Status::error(path + ": write failed");
  return Status();
}

}  // namespace skystitch
