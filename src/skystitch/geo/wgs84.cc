#include "skystitch/geo/wgs84.h"

#include <cmath>
#include <numbers>

#include <Eigen/Dense>

#include "skystitch/util/units.h"

namespace skystitch {

Eigen::Vector3d ecef_from_geodetic(const Geodetic& g) {
  using namespace wgs84;
  const double lat = g.lat_deg * kDegToRad;
  const double lon = g.lon_deg * kDegToRad;
  const double sin_lat = std::sin(lat);
  const double cos_lat = std::cos(lat);
  // Prime-vertical radius of curvature.
  const double n = kSemiMajorAxis / std::sqrt(1.0 - kEccentricitySq * sin_lat * sin_lat);
  return {(n + g.alt_m) * cos_lat * std::cos(lon), (n + g.alt_m) * cos_lat * std::sin(lon),
          (n * (1.0 - kEccentricitySq) + g.alt_m) * sin_lat};
}

Geodetic geodetic_from_ecef(const Eigen::Vector3d& ecef) {
  using namespace wgs84;
  const double x = ecef.x(), y = ecef.y(), z = ecef.z();
  const double p = std::hypot(x, y);
  // Fixed-point iteration on latitude: lat = atan2(z + e^2 N sin(lat), p). It contracts by about
  // e^2 per step, so a dozen steps reach machine precision anywhere near the Earth's surface.
  double lat = std::atan2(z, p * (1.0 - kEccentricitySq));
  for (int i = 0; i < 12; ++i) {
    const double s = std::sin(lat);
    const double n = kSemiMajorAxis / std::sqrt(1.0 - kEccentricitySq * s * s);
    lat = std::atan2(z + kEccentricitySq * n * s, p);
  }
  const double s = std::sin(lat);
  const double c = std::cos(lat);
  // Height without dividing by cos(lat), so it stays exact at the poles.
  const double h = p * c + z * s - kSemiMajorAxis * std::sqrt(1.0 - kEccentricitySq * s * s);
  Geodetic g;
  g.lat_deg = lat * kRadToDeg;
  g.lon_deg = std::atan2(y, x) * kRadToDeg;
  g.alt_m = h;
  return g;
}

LocalEnu::LocalEnu(const Geodetic& reference)
    : reference_(reference), origin_ecef_(ecef_from_geodetic(reference)) {
  const double lat = reference.lat_deg * kDegToRad;
  const double lon = reference.lon_deg * kDegToRad;
  const double sl = std::sin(lat), cl = std::cos(lat), so = std::sin(lon), co = std::cos(lon);
  enu_from_ecef_ << -so, co, 0.0,  //
      -sl * co, -sl * so, cl,      //
      cl * co, cl * so, sl;
}

Eigen::Vector3d LocalEnu::enu_from_geodetic(const Geodetic& g) const {
  return enu_from_ecef_ * (ecef_from_geodetic(g) - origin_ecef_);
}

Geodetic LocalEnu::geodetic_from_enu(const Eigen::Vector3d& enu) const {
  return geodetic_from_ecef(origin_ecef_ + enu_from_ecef_.transpose() * enu);
}

}  // namespace skystitch
