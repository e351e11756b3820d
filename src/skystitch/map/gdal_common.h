// GDAL helpers the map's writers share (map_export.cc, map_raster.cc); not installed.
#pragma once

#include <memory>
#include <string>

#include <gdal.h>
#include <gdal_utils.h>
#include <opencv2/core.hpp>

#include "skystitch/map/map_export.h"
#include "skystitch/util/status.h"

namespace skystitch::gdal_detail {

// GDALAllRegister once, errors kept quiet (they come back through gdal_error).
void register_gdal();
// `what` with GDAL's last error message.
std::string gdal_error(const std::string& what);

struct DatasetCloser {
  void operator()(GDALDatasetH d) const {
    if (d) GDALClose(d);
  }
};
using Dataset = std::unique_ptr<void, DatasetCloser>;

struct OptionsDeleter {
  void operator()(GDALWarpAppOptions* o) const { GDALWarpAppOptionsFree(o); }
};

// The map's own system: a transverse Mercator centred on the reference (WKT).
std::string local_tm_wkt(const Geodetic& reference);
// The map piece as an in-memory RGBA dataset in the local system.
Result<Dataset> memory_dataset(const cv::Mat& colour, const cv::Mat& weight, const MapGeoref& g);
// A dataset in the local system warped into the output's and written as a COG at `path`.
Status warp_to_cog(const std::string& path, GDALDatasetH in, const MapGeoref& georef, MapCrs crs,
                   bool heights, int* epsg);

}  // namespace skystitch::gdal_detail
