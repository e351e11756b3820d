// The accumulating map (issue 15): an unbounded mosaic made of square tiles created on demand,
// with a bound on the memory its tiles take. A frame blends only into the tiles its footprint
// touches, so the cost of a frame does not grow with the map; tiles beyond the memory bound are
// spilled to files in a spill directory (least recently used first) and read back when a frame or
// an export touches them again.
//
// Map pixels: u = (E - e0) / gsd, v = (n0 - N) / gsd (the canvas convention, DESIGN.md), with the
// origin (e0, n0) fixed when the map is made; tile (tx, ty) covers u in [tx * side, (tx + 1) * side)
// and v likewise, for any sign of tx and ty.
//
// Each tile holds a colour (CV_8UC3) and a weight (CV_8UC1, 0: nothing mapped there). A frame is
// cut in (seam_cut, the default): where it comes down on map already drawn, a seam through where
// the two agree divides them (map/seam_cut.h), each side keeps its own and the frame is faded in
// across the seam and over its own feather (its distance to its border, ramped over feather_px).
// Without seam_cut (and for a footprint beyond the cut's size) it blends as a running weighted
// mean: new = (old * w_old + frame * w_frame) / (w_old + w_frame), the weight saturating at 255,
// w_frame the frame's feather.
#pragma once

#include <cstdint>
#include <functional>
#include <list>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "skystitch/map/seam_cut.h"
#include "skystitch/util/options.h"
#include "skystitch/util/status.h"

namespace skystitch {

struct TileMapOptions {
  int tile_px = 256;  // side of a square tile (px)
  int64_t max_memory_bytes =
      512ll << 20;        // tiles kept in memory at most (colour and weight); beyond, spilled
  std::string spill_dir;  // where spilled tiles go (created on first spill); empty: none may spill
  int feather_px = 32;    // ramp of a frame's weight from its border inwards (px of the frame)
  bool seam_cut = true;   // frames cut in along seams (else averaged in)
  SeamCutOptions seam;
  OptionProblems check() const;
};

struct TileMapStats {
  int64_t tiles = 0;     // created so far
  int64_t resident = 0;  // in memory now
  int64_t resident_bytes = 0;
  int64_t peak_resident_bytes = 0;
  int64_t spilled = 0;        // writes of a tile to the spill directory
  int64_t reloaded = 0;       // reads of a spilled tile back
  int64_t frames = 0;         // frames blended
  int64_t tiles_touched = 0;  // tile blends, all frames
  SeamCutStats seams;         // of the frames cut in
};

struct TileKey {
  int64_t tx = 0, ty = 0;
  bool operator<(const TileKey& o) const { return tx != o.tx ? tx < o.tx : ty < o.ty; }
  bool operator==(const TileKey& o) const { return tx == o.tx && ty == o.ty; }
};

class TileMap {
 public:
  explicit TileMap(TileMapOptions options);
  ~TileMap();
  TileMap(const TileMap&) = delete;
  TileMap& operator=(const TileMap&) = delete;

  // Blends a BGR frame (CV_8UC3) placed by map_from_cam (frame pixels to map pixels). An error (and
  // nothing changed) for an empty or non-BGR frame, a non-finite or singular placement, a footprint
  // that the placement folds (a camera seeing the horizon) or one larger than max_footprint_px on a
  // side (these refusals begin "map blend: "); an error from the memory bound or the spill directory
  // is returned as well (the frame is then partly blended).
  // `tiles_touched` (optional): how many tiles it blended into.
  Status blend(const cv::Mat& frame, const Eigen::Matrix3d& map_from_cam, int* tiles_touched = nullptr);
  // The same, with the frame position of every map pixel given by `lookup` (called per tile or per
  // footprint with the top-left map pixel of CV_32F maps of their own size, which it fills: negative
  // or beyond the frame where the frame does not see the pixel): an orthorectified frame.
  // map_from_cam still bounds the footprint, grown by margin_px on every side.
  using FrameLookup = std::function<void(int64_t u0, int64_t v0, cv::Mat* map_x, cv::Mat* map_y)>;
  Status blend(const cv::Mat& frame, const Eigen::Matrix3d& map_from_cam, const FrameLookup& lookup,
               double margin_px, int* tiles_touched = nullptr);

  // The map over rect (map pixels, any position): colour CV_8UC3 and weight CV_8UC1 (0 where
  // nothing was mapped). Tiles not yet created read as empty; spilled ones are read back.
  Status render(const cv::Rect& rect, cv::Mat* colour, cv::Mat* weight);

  // The smallest rectangle of map pixels holding every created tile (empty when none).
  cv::Rect extent() const;
  // Every created tile's key, in (tx, ty) order.
  std::vector<TileKey> keys() const;

  const TileMapStats& stats() const { return stats_; }
  const TileMapOptions& options() const { return options_; }
  static constexpr int kMaxFootprintPx = 1 << 20;  // a footprint wider than this is refused

 private:
  struct Tile {
    cv::Mat colour, weight;  // empty while spilled
    bool on_disk = false;    // a spilled copy exists (and is current when colour is empty)
    std::list<TileKey>::iterator lru;
  };
  Result<Tile*> fetch(const TileKey& key, bool create);
  // The frame warped over `region` (map px) and cut in there (seam_cut.h).
  Status blend_cut(const cv::Mat& frame, const Eigen::Matrix3d& map_from_cam, const FrameLookup& lookup,
                   const cv::Rect& region, int* touched);
  Status make_room();
  std::string spill_path(const TileKey& key) const;
  int64_t tile_bytes() const;

  TileMapOptions options_;
  std::map<TileKey, Tile> tiles_;
  std::list<TileKey> lru_;  // resident tiles, most recently used first
  TileMapStats stats_;
  cv::Mat feather_;  // the last frame size's blend weight (feather_weight in tile_map.cc)
};

}  // namespace skystitch
