// The mapper's height samples (mapper.h): rangefinder readings registered onto the map, and the
// ground points its ties triangulate.
#include <algorithm>
#include <cmath>
#include <map>

#include "skystitch/geometry/rotation.h"
#include "skystitch/map/mapper.h"
#include "skystitch/util/statistics.h"

namespace skystitch {

std::vector<HeightSample> Mapper::range_samples() const {
  std::vector<HeightSample> out;
  if (options_.positioning == Positioning::kImages) return out;
  // Each source's placed keyframes by frame.
  std::map<int, std::map<int64_t, size_t>> placed;
  for (size_t k = 0; k < keyframes_.size(); ++k) {
    if (keyframes_[k].state != KeyframeState::kUnplaced)
      placed[keyframes_[k].source][keyframes_[k].frame] = k;
  }
  for (const RangeReading& r : readings_) {
    const auto source = placed.find(r.source);
    if (source == placed.end()) continue;
    const std::map<int64_t, size_t>& frames = source->second;
    // The keyframes at or after, and before, the reading's frame: the centre between them.
    auto after = frames.lower_bound(r.frame);
    Eigen::Vector3d centre;
    if (after != frames.end() && after->first == r.frame) {
      centre = keyframes_[after->second].pose.centre();
    } else if (after != frames.end() && after != frames.begin()) {
      const auto before = std::prev(after);
      const double w =
          static_cast<double>(r.frame - before->first) / static_cast<double>(after->first - before->first);
      centre =
          (1.0 - w) * keyframes_[before->second].pose.centre() + w * keyframes_[after->second].pose.centre();
    } else {
      continue;  // beyond the source's first or last keyframe: nothing places it
    }
    if (!options_.ranger_on_map_altitude && std::isfinite(r.altitude_m)) centre.z() = r.altitude_m;
    const Eigen::Vector3d axis =
        enu_from_camera(r.attitude, Eigen::Matrix3d::Identity()) * Eigen::Vector3d::UnitZ();
    if (!(axis.z() < -0.5)) continue;  // pointing more than 60 degrees off the vertical
    const Eigen::Vector3d echo = centre + r.range_m * axis;
    out.push_back({echo.head<2>(), echo.z()});
  }
  return out;
}

std::vector<HeightSample> Mapper::parallax_samples(double max_px) const {
  std::vector<HeightSample> out;
  for (const TiePoints& t : ties_) {
    const MapKeyframe& a = keyframes_[static_cast<size_t>(t.i)];
    const MapKeyframe& b = keyframes_[static_cast<size_t>(t.j)];
    if (a.state == KeyframeState::kUnplaced || b.state == KeyframeState::kUnplaced) continue;
    for (size_t q = 0; q < t.points.size(); ++q) {
      if (t.carried(q) || t.is_rejected(q)) continue;  // its root gives it; left out
      const auto [ra, rb] = point_errors_px(t, q);
      if (!(ra <= max_px && rb <= max_px)) continue;
      out.push_back({Eigen::Vector2d(t.points[q][0], t.points[q][1]), t.points[q][2]});
    }
  }
  return out;
}

Mapper::ReprojectionStats Mapper::reprojection_stats() const {
  std::vector<double> own, carried;
  int64_t rejected = 0;
  for (const TiePoints& t : ties_) {
    const MapKeyframe& a = keyframes_[static_cast<size_t>(t.i)];
    const MapKeyframe& b = keyframes_[static_cast<size_t>(t.j)];
    if (a.state == KeyframeState::kUnplaced || b.state == KeyframeState::kUnplaced) continue;
    for (size_t q = 0; q < t.points.size(); ++q) {
      if (t.is_rejected(q)) {
        ++rejected;
        continue;
      }
      const Eigen::Vector3d p(t.points[q][0], t.points[q][1], t.points[q][2]);
      if (!p.allFinite()) continue;
      const auto [ra, rb] = point_errors_px(t, q);
      if (t.carried(q)) {
        carried.push_back(ra);
        continue;
      }
      own.push_back(ra);
      own.push_back(rb);
    }
  }
  ReprojectionStats s;
  s.rejected = rejected;
  auto fill = [](std::vector<double>& v, int64_t* n, double* med, double* p95, double* mx, double* beyond) {
    *n = static_cast<int64_t>(v.size());
    if (v.empty()) return;
    *mx = *std::max_element(v.begin(), v.end());
    *beyond = static_cast<double>(std::count_if(v.begin(), v.end(), [](double x) { return x > 3.0; })) /
              static_cast<double>(v.size());
    *med = median(v);
    *p95 = quantile(v, 0.95);
  };
  fill(own, &s.own, &s.own_median_px, &s.own_p95_px, &s.own_max_px, &s.own_beyond_3px);
  fill(carried, &s.carried, &s.carried_median_px, &s.carried_p95_px, &s.carried_max_px,
       &s.carried_beyond_3px);
  return s;
}

}  // namespace skystitch
