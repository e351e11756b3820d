// The map driver's steps that a map session (map_session.cc) strings together: a packet as the
// mapper's input, the run's figures, and every file of the map (map_driver.cc).
#pragma once

#include <string>
#include <vector>

#include "skystitch/feature/feature_set.h"
#include "skystitch/geo/wgs84.h"
#include "skystitch/map/mapper.h"
#include "skystitch/station/frame_packet.h"
#include "skystitch/station/map_session.h"
#include "skystitch/station/map_sources.h"
#include "skystitch/station/map_terrain.h"
#include "skystitch/util/status.h"
#include "skystitch/util/thread_pool.h"

namespace skystitch {

// A packet as the mapper's input (its features decoded into *features, which must outlive it).
Result<MapFrameInput> mapper_input(const FramePacket& p, int source, const CameraCalibration& c,
                                   const LocalEnu& enu, FeatureSet* features);
// The summary's figures from the mapper after its final solve (frame_ms: the mapper's time per frame).
void summarise(const Mapper& mapper, const std::vector<double>& frame_ms, MapSummary* s);
// The seams before the final solve (MapSummary::built_seam_px).
void summarise_seams_as_built(const Mapper& mapper, MapSummary* s);
// Means over items 1-100, 101-1000, 1001-5000.
void bucket_means(const std::vector<double>& v, double out[3]);
// Blends the keyframes, renders the map and writes its files.
Status write_map(const Mapper& mapper, const MapSources& scene, const std::string& out_dir,
                 const MapSessionOptions& o, const std::vector<MapFrameRecord>& records, MapSummary* s,
                 ThreadPool* pool);

}  // namespace skystitch
