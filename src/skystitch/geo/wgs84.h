// WGS84 geodetic coordinates, Earth-centred Earth-fixed (ECEF) and local east-north-up (ENU) frames.
//
// Every skystitch world coordinate is ENU in metres around a reference point (scene.json "reference"):
// x = east, y = north, z = up. LocalEnu converts between that frame and WGS84 latitude, longitude and
// ellipsoidal height with exact formulas (no flat-Earth approximation), so round trips stay at the
// micrometre level over tens of kilometres.
#pragma once

#include <Eigen/Core>

namespace skystitch {

struct Geodetic {
  double lat_deg = 0.0;  // WGS84 latitude, degrees north
  double lon_deg = 0.0;  // WGS84 longitude, degrees east
  double alt_m = 0.0;    // height above the WGS84 ellipsoid, metres
};

namespace wgs84 {
constexpr double kSemiMajorAxis = 6378137.0;            // a, metres
constexpr double kFlattening = 1.0 / 298.257223563;     // f
constexpr double kEccentricitySq = kFlattening * (2.0 - kFlattening);  // e^2
constexpr double kSemiMinorAxis = kSemiMajorAxis * (1.0 - kFlattening);  // b, metres
}  // namespace wgs84

// ECEF metres from geodetic coordinates.
Eigen::Vector3d ecef_from_geodetic(const Geodetic& g);
// Geodetic coordinates from ECEF metres (iterative, converged to well below a micrometre).
Geodetic geodetic_from_ecef(const Eigen::Vector3d& ecef);

// A local tangent-plane ENU frame whose origin is `reference`.
class LocalEnu {
 public:
  explicit LocalEnu(const Geodetic& reference);

  const Geodetic& reference() const { return reference_; }
  // ENU metres (east, north, up) of a geodetic point.
  Eigen::Vector3d enu_from_geodetic(const Geodetic& g) const;
  // Geodetic point of ENU metres.
  Geodetic geodetic_from_enu(const Eigen::Vector3d& enu) const;
  // The rotation that takes ECEF vectors to ENU vectors (rows: east, north, up).
  const Eigen::Matrix3d& enu_from_ecef_rotation() const { return enu_from_ecef_; }

 private:
  Geodetic reference_;
  Eigen::Vector3d origin_ecef_;
  Eigen::Matrix3d enu_from_ecef_;
};

}  // namespace skystitch
