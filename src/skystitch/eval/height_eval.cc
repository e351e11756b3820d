// `eval` of a map's height rasters (map_eval.h): each against the simulated relief, everywhere and
// under the path.
#include <cmath>
#include <filesystem>
#include <map>
#include <unordered_set>

#include "skystitch/eval/map_eval.h"
#include "skystitch/io/recorded_scene.h"
#include "skystitch/map/map_export.h"
#include "skystitch/sim/terrain.h"
#include "skystitch/sim/truth.h"
#include "skystitch/util/statistics.h"

namespace skystitch {

namespace fs = std::filesystem;

namespace {

// Cells of `cell_m` that lie within about `reach_m` of the true flight paths.
class PathCells {
 public:
  PathCells(double cell_m, double reach_m) : cell_(cell_m), reach_(reach_m) {}
  void add_segment(const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
    const int steps = std::max(1, static_cast<int>(std::ceil((b - a).norm() / (0.25 * reach_))));
    for (int i = 0; i <= steps; ++i) {
      const Eigen::Vector2d p = a + (b - a) * (static_cast<double>(i) / steps);
      points_.push_back(p);
      cells_.insert(key(p));
    }
  }
  bool near(const Eigen::Vector2d& p) const {
    const int64_t cx = static_cast<int64_t>(std::floor(p.x() / cell_)),
                  cy = static_cast<int64_t>(std::floor(p.y() / cell_));
    const int64_t span = static_cast<int64_t>(std::ceil(reach_ / cell_));
    for (int64_t dy = -span; dy <= span; ++dy)
      for (int64_t dx = -span; dx <= span; ++dx)
        if (cells_.count(pack(cx + dx, cy + dy))) return near_exact(p);
    return false;
  }

 private:
  static int64_t pack(int64_t x, int64_t y) { return (x << 32) ^ (y & 0xffffffff); }
  int64_t key(const Eigen::Vector2d& p) const {
    return pack(static_cast<int64_t>(std::floor(p.x() / cell_)),
                static_cast<int64_t>(std::floor(p.y() / cell_)));
  }
  bool near_exact(const Eigen::Vector2d& p) const {
    for (const Eigen::Vector2d& q : points_)
      if ((q - p).squaredNorm() <= reach_ * reach_) return true;
    return false;
  }
  double cell_, reach_;
  std::vector<Eigen::Vector2d> points_;
  std::unordered_set<int64_t> cells_;
};

// truth = scale x map + offset over the cells, least squares (the relief where the map shows it).
void fit_height_scale(const std::vector<GeoSample>& samples, const LocalEnu& enu, const Terrain& terrain,
                      const std::function<Eigen::Vector2d(const Eigen::Vector2d&)>& truth_from_map,
                      HeightErrorStats* s) {
  double n = 0, sx = 0, sy = 0, sxx = 0, sxy = 0;
  for (const GeoSample& g : samples) {
    const Eigen::Vector3d p = enu.enu_from_geodetic({g.lat_deg, g.lon_deg, g.value});
    const Eigen::Vector2d shown = truth_from_map(p.head<2>());
    const double x = p.z(), y = terrain.height(shown.x(), shown.y());
    if (!std::isfinite(x) || !std::isfinite(y)) continue;
    n += 1, sx += x, sy += y, sxx += x * x, sxy += x * y;
  }
  const double var = n * sxx - sx * sx;
  if (n < 3 || !(var > 1e-12 * n * n)) return;
  s->fitted_scale = (n * sxy - sx * sy) / var;
  s->fitted_offset_m = (sy - s->fitted_scale * sx) / n;
}

}  // namespace

Result<std::vector<HeightErrorStats>> evaluate_heights(
    const std::string& scene_dir, const std::string& out_dir,
    const std::function<Eigen::Vector2d(const Eigen::Vector2d&)>& truth_from_map, double under_path_m,
    bool fit_scale) {
  std::vector<HeightErrorStats> out;
  auto truth = read_scene_truth(scene_dir);
  if (!truth.ok()) return truth.status();
  Terrain terrain;
  if (truth->contains("ground") && truth->at("ground").contains("relief")) {
    auto t = Terrain::from_json(truth->at("ground").at("relief"));
    if (!t.ok()) return t.status();
    terrain = std::move(*t);
  }
  RecordedSceneOptions so;
  so.need_video = false;
  auto scene = RecordedScene::open(scene_dir, so);
  if (!scene.ok()) return scene.status();
  const LocalEnu enu(scene->info().reference);
  // The near-path test is brute force within a 1 m grid's neighbours: fine for thousands of frames.
  PathCells path(1.0, under_path_m);
  for (const RecordedUav& uav : scene->uavs()) {
    auto rows = read_truth_csv((fs::path(scene_dir) / "truth" / (uav.id + ".csv")).string());
    if (!rows.ok()) return rows.status();
    for (size_t i = 1; i < rows->size(); ++i)
      path.add_segment((*rows)[i - 1].position.head<2>(), (*rows)[i].position.head<2>());
  }
  for (const char* name : {"heights.tif", "heights_ranger.tif", "heights_parallax.tif"}) {
    const std::string file = (fs::path(out_dir) / name).string();
    if (!fs::exists(file)) continue;
    auto samples = read_height_samples(file);
    if (!samples.ok()) return samples.status();
    HeightErrorStats s;
    s.raster = name;
    if (fit_scale) fit_height_scale(*samples, enu, terrain, truth_from_map, &s);
    std::vector<double> all, under, under_abs, all_abs, georef;
    for (const GeoSample& g : *samples) {
      Eigen::Vector3d p = enu.enu_from_geodetic({g.lat_deg, g.lon_deg, g.value});
      p.z() = s.fitted_scale * p.z() + s.fitted_offset_m;
      georef.push_back(p.z() - terrain.height(p.x(), p.y()));
      const Eigen::Vector2d shown = truth_from_map(p.head<2>());
      const double error = p.z() - terrain.height(shown.x(), shown.y());
      all.push_back(error);
      all_abs.push_back(std::abs(error));
      if (path.near(shown)) {
        under.push_back(error);
        under_abs.push_back(std::abs(error));
      }
    }
    auto rms = [](const std::vector<double>& v) {
      double sum = 0.0;
      for (const double x : v) sum += x * x;
      return v.empty() ? 0.0 : std::sqrt(sum / static_cast<double>(v.size()));
    };
    s.cells = static_cast<int64_t>(all.size());
    s.under_path = static_cast<int64_t>(under.size());
    s.rmse_m = rms(all);
    s.georef_rmse_m = rms(georef);
    s.median_abs_m = median(all_abs);
    s.rmse_under_path_m = rms(under);
    s.median_abs_under_path_m = median(under_abs);
    s.bias_under_path_m = median(under);
    out.push_back(s);
  }
  return out;
}

}  // namespace skystitch
