// The simulated ground's relief: a height field over the ENU plane (heights above the reference,
// metres), flat by default. Hills are a sum of three sinusoids of random directions and phases (rolling
// ground); steps are terraces (levels 0, 1/2, 1, 1/2 of the height repeating along one random
// direction) whose walls are smoothsteps 0.3 m wide. Both span [-height/2, +height/2]. The renderer,
// the rangefinder and the truth (scene_truth.json, `ground.relief`) share this one definition.
#pragma once

#include <array>
#include <cstdint>
#include <optional>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "skystitch/util/enum_names.h"
#include "skystitch/util/status.h"

namespace skystitch {

enum class ReliefShape { kFlat, kHills, kSteps };
inline constexpr EnumName<ReliefShape> kReliefShapeNames[] = {
    {ReliefShape::kFlat, "flat"}, {ReliefShape::kHills, "hills"}, {ReliefShape::kSteps, "steps"}};

struct ReliefOptions {
  ReliefShape shape = ReliefShape::kFlat;
  double height_m = 2.0;  // hills: trough to crest; steps: lowest to highest terrace
  double scale_m = 25.0;  // hills: the longest wavelength; steps: the width of a terrace
};

class Terrain {
 public:
  Terrain() = default;  // flat
  Terrain(const ReliefOptions& options, uint64_t seed);
  // The form to_json() writes (scene_truth.json's ground.relief).
  static Result<Terrain> from_json(const nlohmann::json& j);
  nlohmann::json to_json() const;

  bool flat() const { return options_.shape == ReliefShape::kFlat || options_.height_m <= 0.0; }
  const ReliefOptions& options() const { return options_; }
  double height(double e, double n) const;
  double min_height() const { return flat() ? 0.0 : -0.5 * options_.height_m; }
  double max_height() const { return flat() ? 0.0 : 0.5 * options_.height_m; }
  // A bound on the slope |grad h| (a Lipschitz constant of height()).
  double max_slope() const;
  // The first point where origin + t * dir (t > 0) meets the surface; nullopt when the ray never
  // reaches it (pointing up, or level).
  std::optional<Eigen::Vector3d> intersect(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir) const;

 private:
  ReliefOptions options_;
  // Hills: unit directions (E, N), wave numbers (rad/m), amplitudes and phases of the three waves;
  // steps: direction 0 is the direction the terraces change along.
  std::array<Eigen::Vector2d, 3> direction_ = {Eigen::Vector2d::Zero(), Eigen::Vector2d::Zero(),
                                               Eigen::Vector2d::Zero()};
  std::array<double, 3> wavenumber_{};
  std::array<double, 3> amplitude_{};
  std::array<double, 3> phase_{};
};

// The wall width of steps (m).
constexpr double kStepWallM = 0.3;

// Sphere tracing of a ray against a height field `height(e, n)` whose values lie in [h_min, h_max]
// and whose slope is at most `slope`: steps along the ray by the vertical gap over the most the gap
// can close per unit length, so that it never passes the first intersection. Stops within 1 mm.
template <typename HeightFn>
std::optional<Eigen::Vector3d> trace_height_field(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir,
                                                  double h_min, double h_max, double slope,
                                                  const HeightFn& height) {
  if (!(dir.z() < -1e-9)) return std::nullopt;
  const double down = -dir.z();
  const double across = dir.head<2>().norm();
  // Start where the ray enters the slab [h_min, h_max].
  double t = origin.z() > h_max ? (origin.z() - h_max) / down : 0.0;
  const double t_end = (origin.z() - h_min) / down;
  const double closing = down + slope * across;
  for (int i = 0; i < 400 && t <= t_end + 1e-6; ++i) {
    const Eigen::Vector3d p = origin + t * dir;
    const double gap = p.z() - height(p.x(), p.y());
    if (gap < 1e-3) return Eigen::Vector3d(p.x(), p.y(), p.z() - gap);
    t += gap / closing;
  }
  const Eigen::Vector3d p = origin + std::min(t, t_end) * dir;
  return Eigen::Vector3d(p.x(), p.y(), height(p.x(), p.y()));
}

}  // namespace skystitch
