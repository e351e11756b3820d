#include "skystitch/map/map_export.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <memory>
#include <mutex>

#include <gdal_priv.h>
#include <gdal_utils.h>
#include <ogr_spatialref.h>
#include <opencv2/imgproc.hpp>

#include "skystitch/geo/utm.h"
#include "skystitch/map/gdal_common.h"

namespace skystitch {

namespace gdal_detail {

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

}  // namespace gdal_detail

using namespace gdal_detail;

void set_raster_cache_bytes(int64_t bytes) {
  register_gdal();
  GDALSetCacheMax64(bytes);
}

int utm_epsg(const Geodetic& point) { return (point.lat_deg >= 0 ? 32600 : 32700) + utm_zone(point.lon_deg); }

namespace gdal_detail {

// Warps a dataset in the local system into the output's (a virtual warp, computed block by block
// as the COG driver reads it: memory stays within GDAL's cache) and writes it as a COG.
Status warp_to_cog(const std::string& path, GDALDatasetH in, const MapGeoref& georef, MapCrs crs,
                   bool heights, int* epsg) {
  const int code = crs == MapCrs::kUtm ? utm_epsg(georef.reference) : 4326;
  const std::string target = "EPSG:" + std::to_string(code);
  // Bilinear; colour carries the source's alpha band as the output's, heights their NaN as nodata.
  std::vector<const char*> args = {"-t_srs", target.c_str(), "-r", "bilinear", "-of", "VRT"};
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

}  // namespace gdal_detail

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
