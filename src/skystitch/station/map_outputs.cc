#include "skystitch/station/map_outputs.h"

#include <algorithm>
#include <filesystem>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "skystitch/station/map_terrain.h"

namespace skystitch {

namespace fs = std::filesystem;

namespace {

// The preview (already shrunk by read_local_preview), transparent where nothing was mapped.
Status write_preview(const std::string& path, const cv::Mat& colour, const cv::Mat& weight) {
  cv::Mat bgra;
  cv::cvtColor(colour, bgra, cv::COLOR_BGR2BGRA);
  cv::insertChannel(weight > 0, bgra, 3);
  try {
    if (!cv::imwrite(path, bgra)) return Status::error(path + ": cannot write the preview");
  } catch (const cv::Exception& e) {
    return Status::error(path + ": cannot write the preview: " + e.what());
  }
  return Status();
}

// The pixels of `extent` that hold any of the map, found a band of rows at a time.
Result<cv::Rect> mapped_rect(TileMap& tiles, const cv::Rect& extent) {
  cv::Rect used;
  constexpr int kBand = 512;
  for (int y = 0; y < extent.height; y += kBand) {
    cv::Mat colour, weight;
    const cv::Rect band(extent.x, extent.y + y, extent.width, std::min(kBand, extent.height - y));
    if (Status st = tiles.render(band, &colour, &weight); !st) return st;
    const cv::Rect r = cv::boundingRect(weight > 0);
    if (!r.empty()) used = used.empty() ? r + cv::Point(0, y) : (used | (r + cv::Point(0, y)));
  }
  return used;
}

}  // namespace

Status write_rasters(TileMap& tiles, const cv::Rect& extent, const Mapper& mapper, const MapSources& scene,
                     const std::string& out_dir, const MapSessionOptions& o, MapSummary* s,
                     MapGeoref* georef) {
  auto used = mapped_rect(tiles, extent);
  if (!used.ok()) return used.status();
  if (used->empty()) return Status::error("map: no keyframe was blended: nothing to write");
  s->width = used->width;
  s->height = used->height;
  *georef =
      MapGeoref{scene.reference, (extent.x + used->x) * s->gsd_m, -(extent.y + used->y) * s->gsd_m, s->gsd_m};
  const std::string local = (fs::path(out_dir) / "map.local.tif").string();
  // The intermediate file goes whether the outputs are made or not.
  struct RemoveOnExit {
    std::string path;
    ~RemoveOnExit() {
      std::error_code ec;
      fs::remove(path, ec);
    }
  } remove_local{local};
  const cv::Point at = extent.tl() + used->tl();
  auto rows = [&](int y0, int n, cv::Mat* colour, cv::Mat* weight) {
    return tiles.render(cv::Rect(at.x, at.y + y0, used->width, n), colour, weight);
  };
  if (Status st = write_local_geotiff(local, used->width, used->height, rows, *georef); !st) return st;
  std::error_code ec;
  if (o.geotiff) {
    if (Status st =
            write_geotiff_from((fs::path(out_dir) / "map.tif").string(), local, *georef, o.crs, &s->epsg);
        !st)
      return st;
  }
  cv::Mat colour, weight;
  if (Status st = read_local_preview(local, o.preview_max_px, &colour, &weight); !st) return st;
  if (Status st = write_preview((fs::path(out_dir) / "map.png").string(), colour, weight); !st) return st;
  MapGeoref preview = *georef;
  preview.gsd_m *= static_cast<double>(used->width) / colour.cols;
  if (Status st = write_terrain_picture((fs::path(out_dir) / "terrain.png").string(), colour, weight, preview,
                                        mapper, o.preview_max_px);
      !st)
    return st;
  if (o.xyz_tiles) {
    const fs::path xyz = fs::path(out_dir) / "xyz";
    fs::remove_all(xyz, ec);
    auto written = write_xyz_tiles_from(xyz.string(), local, *georef);
    if (!written.ok()) return written.status();
    s->xyz = *written;
  }
  return Status();
}

}  // namespace skystitch
