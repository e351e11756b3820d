#include "skystitch/sim/terrain.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>

#include "skystitch/sim/noise_process.h"

namespace skystitch {

namespace {

// The terrace levels, in units of the height, repeating every four terraces.
double step_level(int64_t k) {
  static constexpr double kLevels[] = {0.0, 0.5, 1.0, 0.5};
  return kLevels[((k % 4) + 4) % 4] - 0.5;
}

double smoothstep(double x) {
  x = std::clamp(x, 0.0, 1.0);
  return x * x * (3.0 - 2.0 * x);
}

}  // namespace

Terrain::Terrain(const ReliefOptions& options, uint64_t seed) : options_(options) {
  std::mt19937_64 rng(mix_seed(seed, 0x7E44A1, 0));
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  static constexpr double kWavelengthRatio[] = {1.0, 1.0 / 1.7, 1.0 / 2.9};
  static constexpr double kAmplitude[] = {1.0, 0.5, 0.25};
  for (size_t i = 0; i < 3; ++i) {
    const double angle = unit(rng) * 2.0 * std::numbers::pi;
    direction_[i] = {std::cos(angle), std::sin(angle)};
    wavenumber_[i] = 2.0 * std::numbers::pi / (options.scale_m * kWavelengthRatio[i]);
    amplitude_[i] = kAmplitude[i] / 1.75;  // the amplitudes sum to 1: heights within +-height/2
    phase_[i] = unit(rng) * 2.0 * std::numbers::pi;
  }
}

Result<Terrain> Terrain::from_json(const nlohmann::json& j) {
  Terrain t;
  try {
    const std::string shape = j.at("shape").get<std::string>();
    const auto names = enum_map(kReliefShapeNames);
    const auto parsed = names.find(shape);
    if (parsed == names.end()) return Status::error("relief: unknown shape '" + shape + "'");
    t.options_.shape = parsed->second;
    if (t.options_.shape == ReliefShape::kFlat) return t;
    t.options_.height_m = j.at("height_m").get<double>();
    t.options_.scale_m = j.at("scale_m").get<double>();
    const nlohmann::json& waves = j.at("waves");
    if (!waves.is_array() || waves.size() != 3) return Status::error("relief: 'waves' must hold three waves");
    for (size_t i = 0; i < 3; ++i) {
      const nlohmann::json& w = waves[i];
      t.direction_[i] = {w.at("direction").at(0).get<double>(), w.at("direction").at(1).get<double>()};
      t.wavenumber_[i] = w.at("wavenumber_rad_per_m").get<double>();
      t.amplitude_[i] = w.at("amplitude").get<double>();
      t.phase_[i] = w.at("phase_rad").get<double>();
    }
  } catch (const nlohmann::json::exception& e) {
    return Status::error(std::string("relief: ") + e.what());
  }
  const ReliefOptions& o = t.options_;
  if (!(o.height_m >= 0.0 && o.height_m <= 1000.0) || !(o.scale_m >= 1.0 && o.scale_m <= 1e5))
    return Status::error("relief: height_m must be in [0, 1000] and scale_m in [1, 1e5]");
  return t;
}

nlohmann::json Terrain::to_json() const {
  nlohmann::json j = {{"shape", enum_name(kReliefShapeNames, options_.shape)}};
  if (options_.shape == ReliefShape::kFlat) return j;
  j["height_m"] = options_.height_m;
  j["scale_m"] = options_.scale_m;
  j["step_wall_m"] = kStepWallM;
  nlohmann::json waves = nlohmann::json::array();
  for (size_t i = 0; i < 3; ++i) {
    waves.push_back({{"direction", {direction_[i].x(), direction_[i].y()}},
                     {"wavenumber_rad_per_m", wavenumber_[i]},
                     {"amplitude", amplitude_[i]},
                     {"phase_rad", phase_[i]}});
  }
  j["waves"] = waves;
  j["definition"] =
      options_.shape == ReliefShape::kHills
          ? "h = height_m / 2 * sum(amplitude * sin(wavenumber * dot(direction, (E, N)) + phase))"
          : "terraces of width scale_m along waves[0].direction, levels (0, 1/2, 1, 1/2) * height_m "
            "- height_m / 2, walls smoothsteps step_wall_m wide";
  return j;
}

double Terrain::height(double e, double n) const {
  if (flat()) return 0.0;
  const double half = 0.5 * options_.height_m;
  if (options_.shape == ReliefShape::kHills) {
    double h = 0.0;
    for (size_t i = 0; i < 3; ++i)
      h += amplitude_[i] *
           std::sin(wavenumber_[i] * (direction_[i].x() * e + direction_[i].y() * n) + phase_[i]);
    return half * h;
  }
  const double u = (direction_[0].x() * e + direction_[0].y() * n) / options_.scale_m;
  const double k = std::floor(u);
  const double into = (u - k) * options_.scale_m;  // metres into terrace k
  const int64_t ki = static_cast<int64_t>(k);
  const double level = step_level(ki);
  if (into >= kStepWallM) return options_.height_m * level;
  const double previous = step_level(ki - 1);
  return options_.height_m * (previous + (level - previous) * smoothstep(into / kStepWallM));
}

double Terrain::max_slope() const {
  if (flat()) return 0.0;
  const double half = 0.5 * options_.height_m;
  if (options_.shape == ReliefShape::kHills) {
    double s = 0.0;
    for (size_t i = 0; i < 3; ++i) s += amplitude_[i] * wavenumber_[i];
    return half * s;
  }
  // The steepest wall rises half the height; a smoothstep's slope peaks at 1.5 x its mean.
  return 1.5 * 0.5 * options_.height_m / kStepWallM;
}

std::optional<Eigen::Vector3d> Terrain::intersect(const Eigen::Vector3d& origin,
                                                  const Eigen::Vector3d& dir) const {
  if (flat()) {
    if (!(dir.z() < -1e-12)) return std::nullopt;
    const double t = origin.z() / -dir.z();
    if (t <= 0) return std::nullopt;
    return Eigen::Vector3d(origin + t * dir);
  }
  return trace_height_field(origin, dir, min_height(), max_height(), max_slope(),
                            [this](double e, double n) { return height(e, n); });
}

}  // namespace skystitch
