// The map's files (issue 15): a Cloud-Optimized GeoTIFF orthomosaic with an alpha band (GDAL), in
// the UTM zone of the map's reference or in WGS84 longitude/latitude; per-keyframe footprints as
// GeoJSON (RFC 7946: WGS84 longitude, latitude); an XYZ tile folder (Web Mercator, z/x/y.png).
//
// The map's own pixels are the local ENU plane of `reference`: u = (E - e0) / gsd, v = (n0 - N) / gsd.
// GDAL takes them as a transverse Mercator projection centred on the reference (which agrees with
// the tangent plane to well under a millimetre within a kilometre) and warps them into the output
// system.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "skystitch/geo/wgs84.h"
#include "skystitch/geometry/polygon.h"
#include "skystitch/util/enum_names.h"
#include "skystitch/util/status.h"

namespace skystitch {

enum class MapCrs { kUtm, kWgs84 };
inline constexpr EnumName<MapCrs> kMapCrsNames[] = {{MapCrs::kUtm, "utm"}, {MapCrs::kWgs84, "wgs84"}};

// Where a rendered piece of the map lies: its top-left pixel's outer corner at ENU (e, n), square
// pixels of gsd_m.
struct MapGeoref {
  Geodetic reference;
  double e_m = 0.0, n_m = 0.0;
  double gsd_m = 0.0;
};

// Writes colour (CV_8UC3 BGR) with alpha from weight (CV_8UC1, 0: nothing mapped) as a COG at
// `path`. *epsg receives the output's EPSG code.
Status write_geotiff(const std::string& path, const cv::Mat& colour, const cv::Mat& weight,
                     const MapGeoref& georef, MapCrs crs, int* epsg = nullptr);

// The GeoTIFF's corner coordinates as GDAL reads them back: (x, y) of the upper-left and lower-right
// corners in its own system, and that system's EPSG code (0 when it has none).
struct GeotiffInfo {
  int width = 0, height = 0, bands = 0;
  Eigen::Vector2d upper_left = Eigen::Vector2d::Zero(), lower_right = Eigen::Vector2d::Zero();
  int epsg = 0;
  bool has_alpha = false;
};
Result<GeotiffInfo> read_geotiff_info(const std::string& path);

// One footprint of the GeoJSON: its ENU polygon and the properties to write with it.
struct FootprintFeature {
  Polygon enu;  // metres, in the map's local ENU
  std::string properties_json = "{}";
};
Status write_footprints_geojson(const std::string& path, const LocalEnu& enu,
                                const std::vector<FootprintFeature>& features);

// EPSG code of the UTM zone at a WGS84 point (326zz north, 327zz south).
int utm_epsg(const Geodetic& point);

}  // namespace skystitch
