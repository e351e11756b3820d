// The map's files (issue 15): a Cloud-Optimized GeoTIFF orthomosaic with an alpha band (GDAL), in
// the UTM zone of the map's reference or in WGS84 longitude/latitude; per-keyframe footprints as
// GeoJSON (RFC 7946: WGS84 longitude, latitude); an XYZ tile folder (Web Mercator, z/x/y.png).
//
// The map's own pixels are the local ENU plane of `reference`: u = (E - e0) / gsd, v = (n0 - N) / gsd.
// GDAL takes them as a transverse Mercator projection centred on the reference (which agrees with
// the tangent plane to well under a millimetre within a kilometre) and warps them into the output
// system.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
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

// Writes the map as an XYZ tile folder (the slippy-map scheme of OpenStreetMap and Leaflet:
// dir/z/x/y.png, 256 px RGBA tiles in Web Mercator, EPSG:3857, y counted from the north) from the
// zoom whose pixel is closest to the map's GSD down to the zoom where one tile holds it all, fully
// transparent tiles left out, and dir/tiles.json (TileJSON 3.0.0: zooms, bounds, centre).
struct XyzTilesReport {
  int min_zoom = 0, max_zoom = 0;
  int64_t tiles = 0;
};
Result<XyzTilesReport> write_xyz_tiles(const std::string& dir, const cv::Mat& colour, const cv::Mat& weight,
                                       const MapGeoref& georef);

// A map too large to hold whole, handed over in rows: rows(y0, n, &colour, &weight) fills rows
// y0 .. y0 + n - 1 of a width x height map (CV_8UC3 BGR; CV_8UC1, 0 where nothing was mapped).
using MapRows = std::function<Status(int y0, int n, cv::Mat* colour, cv::Mat* weight)>;
// Writes it as a tiled RGBA GeoTIFF in the map's local system, band of rows by band of rows (memory
// stays within one band and GDAL's cache): the stage the outputs below are made from.
Status write_local_geotiff(const std::string& path, int width, int height, const MapRows& rows,
                           const MapGeoref& georef);
// GDAL's block cache for the writers below (bytes; GDAL's own default is 5 % of the machine's
// memory, which a map of many tiles fills while its COG is made).
void set_raster_cache_bytes(int64_t bytes);

// From such a file (map_raster.cc): the COG in `crs` (as write_geotiff), the XYZ tiles (as
// write_xyz_tiles, one row of tiles at a time, lower zooms from the tiles written), and a preview at
// most max_px on its longer side (colour and weight averaged over its pixels).
Status write_geotiff_from(const std::string& path, const std::string& local_path, const MapGeoref& georef,
                          MapCrs crs, int* epsg = nullptr);
Result<XyzTilesReport> write_xyz_tiles_from(const std::string& dir, const std::string& local_path,
                                            const MapGeoref& georef);
Status read_local_preview(const std::string& local_path, int max_px, cv::Mat* colour, cv::Mat* weight);

// Writes heights (CV_32F, NaN where there is none; ENU up, metres) as a one-band Float32 COG with
// NaN as nodata, the values heights above the WGS84 ellipsoid (up plus the reference's height).
Status write_height_geotiff(const std::string& path, const cv::Mat& heights, const MapGeoref& georef,
                            MapCrs crs, int* epsg = nullptr);
// A height GeoTIFF read back: every cell that has a value, at its centre.
struct GeoSample {
  double lat_deg = 0.0, lon_deg = 0.0, value = 0.0;
};
Result<std::vector<GeoSample>> read_height_samples(const std::string& path);

// A height GeoTIFF for lookups at ENU points of a map's local plane: bilinear in the file's own
// system, heights given back as ENU up (the file's value less the reference's height).
class GeoHeights {
 public:
  static Result<GeoHeights> open(const std::string& path, const Geodetic& reference);
  GeoHeights(GeoHeights&&) noexcept;
  GeoHeights& operator=(GeoHeights&&) noexcept;
  ~GeoHeights();
  // NaN outside the raster or where it has no height.
  double at(double e, double n) const;

 private:
  GeoHeights();
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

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
