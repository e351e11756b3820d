// The map's rasters from its tiles (map_driver.cc's outputs), made without holding the map whole:
// a local GeoTIFF written band by band (OUT_DIR/map.local.tif, removed after), and from it map.tif,
// map.png, terrain.png and xyz/. *georef: the map's top-left corner and pixel size.
#pragma once

#include <string>

#include "skystitch/map/map_export.h"
#include "skystitch/map/mapper.h"
#include "skystitch/map/tile_map.h"
#include "skystitch/station/map_session.h"
#include "skystitch/station/map_sources.h"
#include "skystitch/util/status.h"

namespace skystitch {

Status write_rasters(TileMap& tiles, const cv::Rect& extent, const Mapper& mapper, const MapSources& scene,
                     const std::string& out_dir, const MapSessionOptions& o, MapSummary* s,
                     MapGeoref* georef);

}  // namespace skystitch
