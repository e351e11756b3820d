// The map's rasters from its tiles (map_driver.cc's outputs), made without holding the map whole:
// a local GeoTIFF written band by band (OUT_DIR/map.local.tif, removed after), and from it map.tif,
// map.png, terrain.png and xyz/. *georef: the map's top-left corner and pixel size.
#pragma once

#include <string>

#include "skystitch/io/recorded_scene.h"
#include "skystitch/map/map_export.h"
#include "skystitch/map/mapper.h"
#include "skystitch/map/tile_map.h"
#include "skystitch/offline/map_driver.h"
#include "skystitch/util/status.h"

namespace skystitch {

Status write_rasters(TileMap& tiles, const cv::Rect& extent, const Mapper& mapper, const RecordedScene& scene,
                     const std::string& out_dir, const MapRunOptions& o, MapSummary* s, MapGeoref* georef);

}  // namespace skystitch
