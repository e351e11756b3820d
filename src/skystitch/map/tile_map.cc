#include "skystitch/map/tile_map.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>

#include <Eigen/Dense>
#include <opencv2/imgproc.hpp>

#include "skystitch/geometry/polygon.h"

namespace skystitch {

namespace fs = std::filesystem;

namespace {

constexpr char kSpillMagic[4] = {'S', 'K', 'T', '1'};

int64_t floor_div(int64_t a, int64_t b) { return a >= 0 ? a / b : -((-a + b - 1) / b); }

// A frame's blend weight: 255 times its distance to the nearest border over the feather, at most
// 255 (every pixel of a frame narrower than two feathers weighs less than 255).
cv::Mat feather_weight(int width, int height, int feather) {
  cv::Mat w(height, width, CV_8U);
  for (int y = 0; y < height; ++y) {
    uchar* row = w.ptr<uchar>(y);
    const int dy = std::min(y + 1, height - y);
    for (int x = 0; x < width; ++x) {
      const int d = std::min(dy, std::min(x + 1, width - x));
      row[x] = static_cast<uchar>(std::min(255, (255 * d + feather - 1) / feather));
    }
  }
  return w;
}

}  // namespace

OptionProblems TileMapOptions::check() const {
  return OptionProblems()
      .in_range("tile_px", tile_px, 16, 4096)
      .above("max_memory_bytes", max_memory_bytes, int64_t{0})
      .at_least("feather_px", feather_px, 1)
      .at_least("seam.feather_px", seam.feather_px, 1)
      .above("seam.max_megapixels", seam.max_megapixels, 0.0)
      .at_least("seam.max_region_megapixels", seam.max_region_megapixels, 0.0);
}

TileMap::TileMap(TileMapOptions options) : options_(std::move(options)) {
  options_.check().throw_if_invalid("TileMap");
}

TileMap::~TileMap() {
  for (const auto& [key, tile] : tiles_) {
    if (!tile.on_disk) continue;
    std::error_code ec;
    fs::remove(spill_path(key), ec);
  }
}

int64_t TileMap::tile_bytes() const { return int64_t{options_.tile_px} * options_.tile_px * 4; }

std::string TileMap::spill_path(const TileKey& key) const {
  return (fs::path(options_.spill_dir) /
          ("tile_" + std::to_string(key.tx) + "_" + std::to_string(key.ty) + ".bin"))
      .string();
}

Status TileMap::make_room() {
  // The most recently used tile (the one being worked on) is never spilled.
  while (stats_.resident_bytes > options_.max_memory_bytes && lru_.size() > 1) {
    const TileKey key = lru_.back();
    Tile& t = tiles_.at(key);
    if (options_.spill_dir.empty())
      return Status::error("the map needs more than its memory bound (" +
                           std::to_string(options_.max_memory_bytes >> 20) +
                           " MiB) and has no spill directory");
    std::error_code ec;
    fs::create_directories(options_.spill_dir, ec);
    const std::string path = spill_path(key);
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    const int32_t side = options_.tile_px;
    out.write(kSpillMagic, 4);
    out.write(reinterpret_cast<const char*>(&side), sizeof side);
    out.write(reinterpret_cast<const char*>(t.colour.data),
              static_cast<std::streamsize>(t.colour.total() * 3));
    out.write(reinterpret_cast<const char*>(t.weight.data), static_cast<std::streamsize>(t.weight.total()));
    out.close();
    if (!out) return Status::error("cannot spill a map tile to " + path + " (disk full or not writable)");
    t.colour.release();
    t.weight.release();
    t.on_disk = true;
    lru_.pop_back();
    stats_.resident_bytes -= tile_bytes();
    --stats_.resident;
    ++stats_.spilled;
  }
  return Status();
}

Result<TileMap::Tile*> TileMap::fetch(const TileKey& key, bool create) {
  auto it = tiles_.find(key);
  if (it == tiles_.end()) {
    if (!create) return static_cast<Tile*>(nullptr);
    it = tiles_.emplace(key, Tile{}).first;
    it->second.colour = cv::Mat::zeros(options_.tile_px, options_.tile_px, CV_8UC3);
    it->second.weight = cv::Mat::zeros(options_.tile_px, options_.tile_px, CV_8U);
    ++stats_.tiles;
  } else if (!it->second.colour.empty()) {
    lru_.erase(it->second.lru);  // resident: to the front below
    lru_.push_front(key);
    it->second.lru = lru_.begin();
    return &it->second;
  } else {
    const std::string path = spill_path(key);
    std::ifstream in(path, std::ios::binary);
    char magic[4] = {};
    int32_t side = 0;
    in.read(magic, 4);
    in.read(reinterpret_cast<char*>(&side), sizeof side);
    cv::Mat colour(options_.tile_px, options_.tile_px, CV_8UC3),
        weight(options_.tile_px, options_.tile_px, CV_8U);
    in.read(reinterpret_cast<char*>(colour.data), static_cast<std::streamsize>(colour.total() * 3));
    in.read(reinterpret_cast<char*>(weight.data), static_cast<std::streamsize>(weight.total()));
    if (!in || !std::equal(magic, magic + 4, kSpillMagic) || side != options_.tile_px)
      return Status::error("spilled map tile " + path + " is missing or damaged");
    it->second.colour = colour;
    it->second.weight = weight;
    ++stats_.reloaded;
  }
  lru_.push_front(key);
  it->second.lru = lru_.begin();
  ++stats_.resident;
  stats_.resident_bytes += tile_bytes();
  if (Status s = make_room(); !s.ok()) return s;
  stats_.peak_resident_bytes = std::max(stats_.peak_resident_bytes, stats_.resident_bytes);
  return &it->second;
}

namespace {

// A frame and its feather weight warped into the map pixels of size `size` whose top-left is (u0, v0):
// through the placement, or through `lookup` where there is one.
void warp_into(const cv::Mat& frame, const cv::Mat& feather, const Eigen::Matrix3d& map_from_cam,
               const TileMap::FrameLookup& lookup, int64_t u0, int64_t v0, cv::Size size, cv::Mat* colour,
               cv::Mat* weight) {
  if (lookup) {
    // The caller's per-pixel positions in the frame (over relief: each map pixel's ground point).
    cv::Mat map_x(size, CV_32F), map_y(size, CV_32F);
    lookup(u0, v0, &map_x, &map_y);
    cv::remap(frame, *colour, map_x, map_y, cv::INTER_LINEAR, cv::BORDER_REPLICATE);
    cv::remap(feather, *weight, map_x, map_y, cv::INTER_LINEAR, cv::BORDER_CONSTANT, 0);
    return;
  }
  Eigen::Matrix3d tile_from_cam = map_from_cam;
  tile_from_cam.row(0) -= static_cast<double>(u0) * map_from_cam.row(2);
  tile_from_cam.row(1) -= static_cast<double>(v0) * map_from_cam.row(2);
  cv::Matx33d m;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) m(r, c) = tile_from_cam(r, c);
  cv::warpPerspective(frame, *colour, m, size, cv::INTER_LINEAR, cv::BORDER_REPLICATE);
  cv::warpPerspective(feather, *weight, m, size, cv::INTER_LINEAR, cv::BORDER_CONSTANT, 0);
}

}  // namespace

Status TileMap::blend(const cv::Mat& frame, const Eigen::Matrix3d& map_from_cam, int* tiles_touched) {
  return blend(frame, map_from_cam, FrameLookup(), 0.0, tiles_touched);
}

Status TileMap::blend(const cv::Mat& frame, const Eigen::Matrix3d& map_from_cam, const FrameLookup& lookup,
                      double margin_px, int* tiles_touched) {
  if (tiles_touched != nullptr) *tiles_touched = 0;
  if (frame.empty() || frame.type() != CV_8UC3)
    return Status::error("map blend: the frame is empty or not 8-bit BGR");
  if (!map_from_cam.allFinite() || std::abs(map_from_cam.determinant()) < 1e-12)
    return Status::error("map blend: the placement is not finite or is singular");
  const double w = frame.cols, h = frame.rows;
  const Eigen::Vector2d corners[4] = {{-0.5, -0.5}, {w - 0.5, -0.5}, {w - 0.5, h - 0.5}, {-0.5, h - 0.5}};
  const double z0 = (map_from_cam * Eigen::Vector3d(corners[0].x(), corners[0].y(), 1.0)).z();
  Polygon quad;
  for (const Eigen::Vector2d& c : corners) {
    const Eigen::Vector3d q = map_from_cam * Eigen::Vector3d(c.x(), c.y(), 1.0);
    if (q.z() * z0 <= 0)
      return Status::error("map blend: the placement folds the frame (it reaches the horizon)");
    quad.emplace_back(q.x() / q.z(), q.y() / q.z());
  }
  double u0 = 1e300, v0 = 1e300, u1 = -1e300, v1 = -1e300;
  for (const Eigen::Vector2d& p : quad)
    u0 = std::min(u0, p.x()), v0 = std::min(v0, p.y()), u1 = std::max(u1, p.x()), v1 = std::max(v1, p.y());
  u0 -= margin_px, v0 -= margin_px, u1 += margin_px, v1 += margin_px;
  if (u1 - u0 > kMaxFootprintPx || v1 - v0 > kMaxFootprintPx)
    return Status::error("map blend: the footprint spans more than " + std::to_string(kMaxFootprintPx) +
                         " map px");
  const int side = options_.tile_px;
  // A video's frames share one size: its weight is made once.
  if (feather_.size() != frame.size()) feather_ = feather_weight(frame.cols, frame.rows, options_.feather_px);
  const cv::Mat& feather = feather_;
  // Cut in over the footprint where it is not too large for that; else averaged in tile by tile.
  const cv::Rect region(static_cast<int>(std::floor(u0)), static_cast<int>(std::floor(v0)),
                        static_cast<int>(std::ceil(u1) - std::floor(u0)) + 1,
                        static_cast<int>(std::ceil(v1) - std::floor(v0)) + 1);
  // (The area as a double: a footprint may span kMaxFootprintPx on a side, whose int area overflows.)
  const bool cut = options_.seam_cut && static_cast<double>(region.width) * region.height <=
                                            options_.seam.max_region_megapixels * 1e6;
  int touched = 0;
  Status result;
  if (cut) result = blend_cut(frame, map_from_cam, lookup, region, &touched);
  for (int64_t ty = floor_div(static_cast<int64_t>(std::floor(v0)), side); !cut && ty * side <= v1; ++ty) {
    for (int64_t tx = floor_div(static_cast<int64_t>(std::floor(u0)), side); tx * side <= u1; ++tx) {
      const double x0 = static_cast<double>(tx * side) - 0.5, y0 = static_cast<double>(ty * side) - 0.5;
      if (!lookup && polygon_area(clip_convex(quad, rectangle(x0, y0, x0 + side, y0 + side))) <= 0.0)
        continue;
      cv::Mat colour, weight;
      warp_into(frame, feather, map_from_cam, lookup, tx * side, ty * side, cv::Size(side, side), &colour,
                &weight);
      if (cv::countNonZero(weight) == 0) continue;
      auto fetched = fetch({tx, ty}, true);
      if (!fetched.ok()) {
        result = fetched.status();
        continue;
      }
      Tile& t = **fetched;
      for (int y = 0; y < side; ++y) {
        const uchar* nw = weight.ptr<uchar>(y);
        const cv::Vec3b* nc = colour.ptr<cv::Vec3b>(y);
        uchar* ow = t.weight.ptr<uchar>(y);
        cv::Vec3b* oc = t.colour.ptr<cv::Vec3b>(y);
        for (int x = 0; x < side; ++x) {
          if (nw[x] == 0) continue;
          const int a = ow[x], b = nw[x], sum = a + b;
          for (int k = 0; k < 3; ++k)
            oc[x][k] = static_cast<uchar>((oc[x][k] * a + nc[x][k] * b + sum / 2) / sum);
          ow[x] = static_cast<uchar>(std::min(255, sum));
        }
      }
      ++touched;
    }
  }
  ++stats_.frames;
  stats_.tiles_touched += touched;
  if (tiles_touched != nullptr) *tiles_touched = touched;
  return result;
}

Status TileMap::blend_cut(const cv::Mat& frame, const Eigen::Matrix3d& map_from_cam,
                          const FrameLookup& lookup, const cv::Rect& region, int* touched) {
  cv::Mat colour, weight;
  warp_into(frame, feather_, map_from_cam, lookup, region.x, region.y, region.size(), &colour, &weight);
  if (cv::countNonZero(weight) == 0) return Status();
  cv::Mat old_colour, old_weight;
  if (Status s = render(region, &old_colour, &old_weight); !s) return s;
  const cv::Mat share = seam_cut_share(old_colour, old_weight, colour, weight, options_.seam, &stats_.seams);
  const int side = options_.tile_px;
  Status result;
  for (int64_t ty = floor_div(region.y, side); ty * side < int64_t{region.y} + region.height; ++ty) {
    for (int64_t tx = floor_div(region.x, side); tx * side < int64_t{region.x} + region.width; ++tx) {
      const cv::Rect tile_rect(static_cast<int>(tx * side), static_cast<int>(ty * side), side, side);
      const cv::Rect both = tile_rect & region;
      const cv::Rect in_region = both - region.tl();
      if (both.empty() || cv::countNonZero(weight(in_region)) == 0) continue;
      auto fetched = fetch({tx, ty}, true);
      if (!fetched.ok()) {
        result = fetched.status();
        continue;
      }
      Tile& t = **fetched;
      const cv::Point at = both.tl() - tile_rect.tl();
      for (int y = 0; y < both.height; ++y) {
        const uchar* nw = weight.ptr<uchar>(in_region.y + y) + in_region.x;
        const cv::Vec3b* nc = colour.ptr<cv::Vec3b>(in_region.y + y) + in_region.x;
        const float* s = share.ptr<float>(in_region.y + y) + in_region.x;
        uchar* ow = t.weight.ptr<uchar>(at.y + y) + at.x;
        cv::Vec3b* oc = t.colour.ptr<cv::Vec3b>(at.y + y) + at.x;
        for (int x = 0; x < both.width; ++x) {
          if (nw[x] == 0 || s[x] <= 0.0f) continue;
          for (int k = 0; k < 3; ++k)
            oc[x][k] = static_cast<uchar>(std::lround(oc[x][k] + s[x] * (nc[x][k] - oc[x][k])));
          ow[x] = std::max(ow[x], nw[x]);
        }
      }
      ++*touched;
    }
  }
  return result;
}

Status TileMap::render(const cv::Rect& rect, cv::Mat* colour, cv::Mat* weight) {
  *colour = cv::Mat::zeros(rect.size(), CV_8UC3);
  *weight = cv::Mat::zeros(rect.size(), CV_8U);
  if (rect.empty()) return Status();
  const int side = options_.tile_px;
  for (int64_t ty = floor_div(rect.y, side); ty * side < int64_t{rect.y} + rect.height; ++ty) {
    for (int64_t tx = floor_div(rect.x, side); tx * side < int64_t{rect.x} + rect.width; ++tx) {
      auto fetched = fetch({tx, ty}, false);
      if (!fetched.ok()) return fetched.status();
      if (*fetched == nullptr) continue;
      const cv::Rect tile_rect(static_cast<int>(tx * side), static_cast<int>(ty * side), side, side);
      const cv::Rect both = tile_rect & rect;
      const cv::Rect in_tile = both - tile_rect.tl(), in_out = both - rect.tl();
      (*fetched)->colour(in_tile).copyTo((*colour)(in_out));
      (*fetched)->weight(in_tile).copyTo((*weight)(in_out));
    }
  }
  return Status();
}

cv::Rect TileMap::extent() const {
  if (tiles_.empty()) return {};
  int64_t x0 = INT64_MAX, y0 = INT64_MAX, x1 = INT64_MIN, y1 = INT64_MIN;
  for (const auto& [key, tile] : tiles_) {
    x0 = std::min(x0, key.tx), y0 = std::min(y0, key.ty), x1 = std::max(x1, key.tx),
    y1 = std::max(y1, key.ty);
  }
  const int side = options_.tile_px;
  return {static_cast<int>(x0 * side), static_cast<int>(y0 * side), static_cast<int>((x1 - x0 + 1) * side),
          static_cast<int>((y1 - y0 + 1) * side)};
}

std::vector<TileKey> TileMap::keys() const {
  std::vector<TileKey> out;
  for (const auto& [key, tile] : tiles_) out.push_back(key);
  return out;
}

}  // namespace skystitch
