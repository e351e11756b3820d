#include "skystitch/eval/map_eval.h"

#include <cmath>
#include <complex>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>

#include <Eigen/Dense>

#include "skystitch/geometry/homography.h"
#include "skystitch/geometry/rotation.h"
#include "skystitch/io/recorded_scene.h"
#include "skystitch/map/map_export.h"
#include "skystitch/map/pose_graph.h"
#include "skystitch/sim/terrain.h"
#include "skystitch/sim/truth.h"
#include "skystitch/util/statistics.h"

namespace skystitch {

namespace fs = std::filesystem;

namespace {

// One keyframe's grid: where the map puts each point and where it truly is (ENU metres).
struct KeyframeGrid {
  int source = 0;
  std::vector<Eigen::Vector2d> mapped, truth;
  Eigen::Vector2d mapped_centre, true_centre;  // camera centres' E, N
  bool has_fix = false;                        // the telemetry's GPS fix for this frame
  Eigen::Vector2d fix = Eigen::Vector2d::Zero();
};

using Alignment = Eigen::Matrix3d;  // truth_from_map, 2D homogeneous

Alignment fit_similarity(const std::vector<KeyframeGrid>& grids, bool scale_and_rotation) {
  std::vector<Eigen::Vector2d> a, b;
  for (const KeyframeGrid& g : grids) {
    a.insert(a.end(), g.mapped.begin(), g.mapped.end());
    b.insert(b.end(), g.truth.begin(), g.truth.end());
  }
  Alignment t = Alignment::Identity();
  if (a.empty()) return t;
  if (!scale_and_rotation) {
    Eigen::Vector2d d = Eigen::Vector2d::Zero();
    for (size_t i = 0; i < a.size(); ++i) d += (b[i] - a[i]) / static_cast<double>(a.size());
    t.block<2, 1>(0, 2) = d;
    return t;
  }
  // Least squares b = z * a + w over complex numbers (z: scale and rotation).
  std::complex<double> ma(0, 0), mb(0, 0);
  for (size_t i = 0; i < a.size(); ++i) {
    ma += std::complex<double>(a[i].x(), a[i].y()) / static_cast<double>(a.size());
    mb += std::complex<double>(b[i].x(), b[i].y()) / static_cast<double>(a.size());
  }
  std::complex<double> num(0, 0);
  double den = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    const std::complex<double> da = std::complex<double>(a[i].x(), a[i].y()) - ma;
    num += std::conj(da) * (std::complex<double>(b[i].x(), b[i].y()) - mb);
    den += std::norm(da);
  }
  const std::complex<double> z = den > 0 ? num / den : std::complex<double>(1, 0);
  const std::complex<double> w = mb - z * ma;
  t << z.real(), -z.imag(), w.real(), z.imag(), z.real(), w.imag(), 0, 0, 1;
  return t;
}

void point_statistics(const std::vector<double>& errors, double gsd_m, MapErrorStats* s) {
  s->points = static_cast<int>(errors.size());
  s->median_m = median(errors);
  s->p95_m = quantile(errors, 0.95);
  for (double e : errors) s->max_m = std::max(s->max_m, e);
  s->median_gsd = s->median_m / gsd_m;
  s->p95_gsd = s->p95_m / gsd_m;
}

// "local": each keyframe's points after a similarity fitted to it and its neighbours along the
// path (`reach` keyframes either side): how true the map is over a few footprints, which no GPS
// can make it at the scale of the whole path.
// locals (optional): each keyframe's mapped centre and its local alignment.
MapErrorStats measure_local(const std::vector<KeyframeGrid>& grids, int reach, double gsd_m,
                            std::vector<std::pair<Eigen::Vector2d, Alignment>>* locals = nullptr) {
  MapErrorStats s;
  s.alignment = "local";
  std::vector<double> errors;
  if (locals) locals->clear();
  for (size_t k = 0; k < grids.size(); ++k) {
    std::vector<KeyframeGrid> near;
    for (size_t n = k >= static_cast<size_t>(reach) ? k - reach : 0;
         n < std::min(grids.size(), k + reach + 1); ++n) {
      if (grids[n].source == grids[k].source) near.push_back(grids[n]);
    }
    const Alignment t = fit_similarity(near, true);
    if (locals) locals->push_back({grids[k].mapped_centre, t});
    for (size_t i = 0; i < grids[k].mapped.size(); ++i)
      errors.push_back((apply_homography(t, grids[k].mapped[i]) - grids[k].truth[i]).norm());
  }
  point_statistics(errors, gsd_m, &s);
  return s;
}

MapErrorStats measure(const std::vector<KeyframeGrid>& grids, const Alignment& t, const std::string& name,
                      double gsd_m, const std::map<int, double>& path_length) {
  MapErrorStats s;
  s.alignment = name;
  std::vector<double> errors;
  std::map<int, const KeyframeGrid*> last;
  for (const KeyframeGrid& g : grids) {
    for (size_t i = 0; i < g.mapped.size(); ++i)
      errors.push_back((apply_homography(t, g.mapped[i]) - g.truth[i]).norm());
    last[g.source] = &g;
  }
  point_statistics(errors, gsd_m, &s);
  for (const auto& [source, g] : last) {
    const double e = (apply_homography(t, g->mapped_centre) - g->true_centre).norm();
    const double length = path_length.count(source) ? path_length.at(source) : 0.0;
    if (e >= s.end_error_m) {
      s.end_error_m = e;
      s.end_error_share = length > 0 ? e / length : 0.0;
    }
  }
  return s;
}

Result<std::map<int64_t, TruthSample>> truth_of(const std::string& scene_dir, const std::string& id) {
  auto rows = read_truth_csv((fs::path(scene_dir) / "truth" / (id + ".csv")).string());
  if (!rows.ok()) return rows.status();
  std::map<int64_t, TruthSample> by_frame;
  for (const TruthSample& t : *rows) by_frame[t.frame] = t;
  return by_frame;
}

Result<nlohmann::json> read_json(const std::string& path) {
  std::ifstream in(path);
  if (!in) return Status::error(path + ": cannot open (run `skystitch map` first)");
  try {
    return nlohmann::json::parse(in);
  } catch (const std::exception& e) {
    return Status::error(path + ": not valid JSON: " + e.what());
  }
}

// What the truth says of the ground beyond the cameras' poses: its relief and the cameras' mounting.
struct TrueGround {
  Terrain terrain;
  Eigen::Matrix3d body_from_camera = default_body_from_camera();
};

Result<TrueGround> true_ground(const std::string& scene_dir) {
  TrueGround g;
  auto truth = read_scene_truth(scene_dir);
  if (!truth.ok()) return truth.status();
  try {
    if (truth->contains("ground") && truth->at("ground").contains("relief")) {
      auto t = Terrain::from_json(truth->at("ground").at("relief"));
      if (!t.ok()) return t.status();
      g.terrain = std::move(*t);
    }
    const nlohmann::json& m = truth->at("camera").at("body_from_camera");
    for (int i = 0; i < 9; ++i) g.body_from_camera(i / 3, i % 3) = m.at(static_cast<size_t>(i)).get<double>();
  } catch (const nlohmann::json::exception& e) {
    return Status::error(std::string("scene_truth.json: ") + e.what());
  }
  return g;
}

// Where the map draws pixel x of a keyframe: its ray met with the keyframe's plane, or, where the
// map was drawn over heights, with the height raster (fixed-point iteration from the plane).
Eigen::Vector2d drawn_point(const Eigen::Matrix3d& k, const MapPose& pose, const Eigen::Vector2d& x,
                            double plane_m, const GeoHeights* heights) {
  const Eigen::Vector3d c = pose.centre();
  const Eigen::Vector3d dir = pose.enu_from_cam() * k.inverse() * x.homogeneous();
  if (!(dir.z() < -1e-9)) return c.head<2>();
  double h = plane_m;
  Eigen::Vector3d p = c + dir * ((c.z() - h) / -dir.z());
  for (int i = 0; heights && i < 20; ++i) {
    const double next = heights->at(p.x(), p.y());
    if (!std::isfinite(next)) break;
    h = 0.5 * (h + next);  // damped: converges where the slope times the ray's offset is below 1
    p = c + dir * ((c.z() - h) / -dir.z());
  }
  return p.head<2>();
}

// The point the true camera sees at pixel x.
Eigen::Vector2d true_point(const TruthSample& t, const Eigen::Matrix3d& k, const TrueGround& ground,
                           const Eigen::Vector2d& x) {
  if (ground.terrain.flat()) return apply_homography(t.ground_from_cam, x);
  const Eigen::Vector3d dir =
      enu_from_camera(t.attitude, ground.body_from_camera) * k.inverse() * x.homogeneous();
  const auto hit = ground.terrain.intersect(t.position, dir);
  return hit ? Eigen::Vector2d(hit->head<2>()) : apply_homography(t.ground_from_cam, x);
}

// Every placed keyframe's grid against the truth.
Result<std::vector<KeyframeGrid>> grids_of(const std::string& scene_dir, const RecordedScene& scene,
                                           const nlohmann::json& map, int grid,
                                           std::map<int, double>* path_length, const GeoHeights* heights) {
  auto ground = true_ground(scene_dir);
  if (!ground.ok()) return ground.status();
  std::map<std::string, std::map<int64_t, TruthSample>> truth;
  std::map<std::string, int> index;
  for (size_t s = 0; s < scene.uavs().size(); ++s) index[scene.uavs()[s].id] = static_cast<int>(s);
  std::vector<KeyframeGrid> out;
  std::map<int, Eigen::Vector2d> previous;
  const LocalEnu enu(scene.info().reference);
  try {
    for (const nlohmann::json& f : map.at("frames")) {
      if (f.at("state") == "unplaced") continue;
      const std::string id = f.at("source");
      if (!index.count(id)) return Status::error("map.json names source '" + id + "', which the scene lacks");
      if (!truth.count(id)) {
        auto t = truth_of(scene_dir, id);
        if (!t.ok()) return t.status();
        truth[id] = std::move(*t);
      }
      const auto row = truth[id].find(f.at("frame").get<int64_t>());
      if (row == truth[id].end()) continue;
      const RecordedUav& uav = scene.uavs()[static_cast<size_t>(index[id])];
      MapPose pose;
      for (size_t q = 0; q < 6; ++q) pose.p[q] = f.at("pose").at(q).get<double>();
      const Eigen::Matrix3d& k = uav.calibration.intrinsics.camera_matrix;
      KeyframeGrid g;
      g.source = index[id];
      for (int gy = 0; gy < grid; ++gy) {
        for (int gx = 0; gx < grid; ++gx) {
          const Eigen::Vector2d x((gx + 0.5) * uav.calibration.intrinsics.width / grid,
                                  (gy + 0.5) * uav.calibration.intrinsics.height / grid);
          g.mapped.push_back(drawn_point(k, pose, x, f.value("ground_height_m", 0.0), heights));
          g.truth.push_back(true_point(row->second, k, *ground, x));
        }
      }
      g.mapped_centre = pose.centre().head<2>();
      for (const TelemetrySample& t : uav.telemetry) {
        if (t.frame != row->first || !t.is_finite()) continue;
        g.fix = enu.enu_from_geodetic({t.lat_deg, t.lon_deg, enu.reference().alt_m}).head<2>();
        g.has_fix = map.value("positioning", "") != "images";
        break;
      }
      g.true_centre = row->second.position.head<2>();
      if (previous.count(g.source)) (*path_length)[g.source] += (g.true_centre - previous[g.source]).norm();
      previous[g.source] = g.true_centre;
      out.push_back(std::move(g));
    }
  } catch (const nlohmann::json::exception& e) {
    return Status::error(std::string("map.json: ") + e.what());
  }
  return out;
}

// The GPS fixes of the evaluated keyframes against their true centres.
double gps_error_median_m(const std::vector<KeyframeGrid>& grids) {
  std::vector<double> errors;
  for (const KeyframeGrid& g : grids) {
    if (g.has_fix) errors.push_back((g.fix - g.true_centre).norm());
  }
  return median(errors);
}

}  // namespace

const MapErrorStats* MapEvalReport::find(const std::string& alignment) const {
  for (const MapErrorStats& s : alignments) {
    if (s.alignment == alignment) return &s;
  }
  return nullptr;
}

nlohmann::json MapEvalReport::to_json() const {
  nlohmann::json j = {{"positioning", positioning},     {"gsd_m", gsd_m},
                      {"keyframes", keyframes},         {"evaluated", evaluated},
                      {"path_length_m", path_length_m}, {"gps_error_median_m", gps_error_median_m}};
  nlohmann::json list = nlohmann::json::array();
  for (const MapErrorStats& s : alignments) {
    list.push_back({{"alignment", s.alignment},
                    {"points", s.points},
                    {"median_m", s.median_m},
                    {"p95_m", s.p95_m},
                    {"max_m", s.max_m},
                    {"median_gsd", s.median_gsd},
                    {"p95_gsd", s.p95_gsd},
                    {"end_error_m", s.end_error_m},
                    {"end_error_share", s.end_error_share}});
  }
  j["alignments"] = std::move(list);
  nlohmann::json heights = nlohmann::json::array();
  for (const HeightErrorStats& h : this->heights) {
    heights.push_back({{"raster", h.raster},
                       {"cells", h.cells},
                       {"rmse_m", h.rmse_m},
                       {"median_abs_m", h.median_abs_m},
                       {"georef_rmse_m", h.georef_rmse_m},
                       {"under_path_cells", h.under_path},
                       {"rmse_under_path_m", h.rmse_under_path_m},
                       {"median_abs_under_path_m", h.median_abs_under_path_m},
                       {"bias_under_path_m", h.bias_under_path_m},
                       {"fitted_scale", h.fitted_scale},
                       {"fitted_offset_m", h.fitted_offset_m}});
  }
  j["heights"] = std::move(heights);
  return j;
}

Result<MapEvalReport> evaluate_map(const std::string& scene_dir, const std::string& out_dir, int grid) {
  auto map = read_json((fs::path(out_dir) / "map.json").string());
  if (!map.ok()) return map.status();
  RecordedSceneOptions so;
  so.need_video = false;
  auto scene = RecordedScene::open(scene_dir, so);
  if (!scene.ok()) return scene.status();
  MapEvalReport r;
  std::map<int, double> path_length;
  std::optional<GeoHeights> heights;
  if (map->value("drawn_on", "planes") == "heights") {
    auto h = GeoHeights::open((fs::path(out_dir) / "heights.tif").string(), scene->info().reference);
    if (!h.ok()) return h.status();
    heights = std::move(*h);
  }
  auto grids =
      grids_of(scene_dir, *scene, *map, std::max(2, grid), &path_length, heights ? &*heights : nullptr);
  if (!grids.ok()) return grids.status();
  if (grids->empty()) return Status::error(out_dir + "/map.json: no placed keyframe has a truth row");
  r.positioning = map->value("positioning", "");
  r.gsd_m = map->value("gsd_m", 0.0);
  if (!(r.gsd_m > 0)) return Status::error(out_dir + "/map.json: no positive gsd_m");
  r.keyframes = static_cast<int>(map->at("frames").size());
  r.evaluated = static_cast<int>(grids->size());
  for (const auto& [source, length] : path_length) r.path_length_m = std::max(r.path_length_m, length);
  // The start: the first tenth of the keyframes (at least two).
  const size_t start = std::max<size_t>(2, grids->size() / 10);
  const std::vector<KeyframeGrid> first(grids->begin(),
                                        grids->begin() + static_cast<long>(std::min(start, grids->size())));
  const std::vector<KeyframeGrid> one(grids->begin(), grids->begin() + 1);
  r.alignments.push_back(measure(*grids, Alignment::Identity(), "none", r.gsd_m, path_length));
  r.alignments.push_back(measure(*grids, fit_similarity(one, false), "start-offset", r.gsd_m, path_length));
  r.alignments.push_back(
      measure(*grids, fit_similarity(first, true), "start-similarity", r.gsd_m, path_length));
  r.alignments.push_back(measure(*grids, fit_similarity(*grids, true), "similarity", r.gsd_m, path_length));
  std::vector<std::pair<Eigen::Vector2d, Alignment>> locals;
  r.alignments.push_back(measure_local(*grids, 3, r.gsd_m, &locals));
  r.gps_error_median_m = gps_error_median_m(*grids);
  // A height cell is compared with the relief where the map shows that ground: through the local
  // alignment of the nearest keyframe (the map's own georeferencing error is reported above).
  auto truth_from_map = [&locals](const Eigen::Vector2d& p) {
    const std::pair<Eigen::Vector2d, Alignment>* best = nullptr;
    for (const auto& l : locals)
      if (!best || (l.first - p).squaredNorm() < (best->first - p).squaredNorm()) best = &l;
    return best ? apply_homography(best->second, p) : p;
  };
  auto height_errors = evaluate_heights(scene_dir, out_dir, truth_from_map, 1.0, r.positioning == "images");
  if (!height_errors.ok()) return height_errors.status();
  r.heights = std::move(*height_errors);
  return r;
}

std::string format_map_eval_table(const MapEvalReport& r) {
  std::string out;
  char line[256];
  std::snprintf(line, sizeof(line),
                "map of %d keyframes (%d with truth), positioning %s, %.2f cm/px, path %.1f m\n", r.keyframes,
                r.evaluated, r.positioning.c_str(), r.gsd_m * 100, r.path_length_m);
  out += line;
  if (r.gps_error_median_m > 0) {
    std::snprintf(line, sizeof(line), "the keyframes' GPS fixes are %.2f m (median) from the truth\n",
                  r.gps_error_median_m);
    out += line;
  }
  out += "alignment          median m   p95 m   median GSD   p95 GSD   end m   end % of path\n";
  for (const MapErrorStats& s : r.alignments) {
    std::snprintf(line, sizeof(line), "%-17s %9.3f %7.3f %12.2f %9.2f %7.2f %10.2f\n", s.alignment.c_str(),
                  s.median_m, s.p95_m, s.median_gsd, s.p95_gsd, s.end_error_m, 100.0 * s.end_error_share);
    out += line;
  }
  if (r.positioning == "images" && !r.heights.empty()) {
    std::snprintf(
        line, sizeof(line),
        "(positioning images: the heights up to the map's scale; each raster's errors after fitting "
        "truth = scale x map + offset, heights.tif: scale %.3f, offset %.2f m)\n",
        r.heights.front().fitted_scale, r.heights.front().fitted_offset_m);
    out += line;
  }
  if (!r.heights.empty())
    out +=
        "heights (m; where the map shows the ground, local alignment; georef: at the stated position)\n"
        "raster                 cells  RMSE  med|e|  georef RMSE   under the path: cells  RMSE  med|e|  "
        "bias\n";
  for (const HeightErrorStats& h : r.heights) {
    std::snprintf(line, sizeof(line), "%-20s %7lld %6.3f %6.3f %12.3f %23lld %6.3f %6.3f %6.3f\n",
                  h.raster.c_str(), static_cast<long long>(h.cells), h.rmse_m, h.median_abs_m,
                  h.georef_rmse_m, static_cast<long long>(h.under_path), h.rmse_under_path_m,
                  h.median_abs_under_path_m, h.bias_under_path_m);
    out += line;
  }
  return out;
}

int print_map_eval(const std::string& scene_dir, const std::string& out_dir) {
  auto report = evaluate_map(scene_dir, out_dir);
  if (!report.ok()) {
    std::fprintf(stderr, "skystitch eval: error: %s\n", report.status().message().c_str());
    return 1;
  }
  std::fputs(format_map_eval_table(*report).c_str(), stdout);
  const std::string path = (fs::path(out_dir) / "map_eval.json").string();
  std::ofstream f(path);
  f << report->to_json().dump(2) << '\n';
  if (!f) {
    std::fprintf(stderr, "skystitch eval: error: %s: cannot write\n", path.c_str());
    return 1;
  }
  std::printf("wrote %s\n", path.c_str());
  return 0;
}

}  // namespace skystitch
