#include "skystitch/geo/wgs84.h"

#include <random>

#include <Eigen/Dense>

#include <gtest/gtest.h>

namespace skystitch {
namespace {

TEST(Wgs84, EcefOfHandComputedPoints) {
  const Eigen::Vector3d equator = ecef_from_geodetic({0.0, 0.0, 0.0});
  EXPECT_NEAR(equator.x(), 6378137.0, 1e-6);
  EXPECT_NEAR(equator.y(), 0.0, 1e-6);
  EXPECT_NEAR(equator.z(), 0.0, 1e-6);

  const Eigen::Vector3d east = ecef_from_geodetic({0.0, 90.0, 100.0});
  EXPECT_NEAR(east.x(), 0.0, 1e-6);
  EXPECT_NEAR(east.y(), 6378237.0, 1e-6);

  const Eigen::Vector3d pole = ecef_from_geodetic({90.0, 0.0, 0.0});
  EXPECT_NEAR(pole.x(), 0.0, 1e-6);
  EXPECT_NEAR(pole.z(), 6356752.314245, 1e-5);  // semi-minor axis b
}

TEST(Wgs84, GeodeticEcefRoundTripEverywhere) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> lat(-90.0, 90.0), lon(-180.0, 180.0), alt(-500.0, 12000.0);
  for (int i = 0; i < 2000; ++i) {
    const Geodetic g{lat(rng), lon(rng), alt(rng)};
    const Geodetic back = geodetic_from_ecef(ecef_from_geodetic(g));
    EXPECT_NEAR(back.lat_deg, g.lat_deg, 1e-11);
    if (std::abs(g.lat_deg) < 89.9999) {
      EXPECT_NEAR(back.lon_deg, g.lon_deg, 1e-10);
    }
    EXPECT_NEAR(back.alt_m, g.alt_m, 1e-6);
  }
  // Exactly at a pole the height must still be right.
  EXPECT_NEAR(geodetic_from_ecef(ecef_from_geodetic({-90.0, 0.0, 42.0})).alt_m, 42.0, 1e-6);
}

TEST(LocalEnu, HandComputedOffsetsAtTheEquator) {
  const LocalEnu enu({0.0, 0.0, 0.0});
  // One thousandth of a degree of latitude at the equator: meridian radius a(1-e^2) times the angle,
  // 110.574 m; of longitude: a times the angle, 111.319 m.
  const Eigen::Vector3d north = enu.enu_from_geodetic({0.001, 0.0, 0.0});
  EXPECT_NEAR(north.x(), 0.0, 1e-6);
  EXPECT_NEAR(north.y(), 110.574, 0.001);
  EXPECT_LT(north.z(), 0.0);  // the Earth curves away below the tangent plane
  EXPECT_GT(north.z(), -0.002);
  const Eigen::Vector3d east = enu.enu_from_geodetic({0.0, 0.001, 0.0});
  EXPECT_NEAR(east.x(), 111.319, 0.001);
  EXPECT_NEAR(east.y(), 0.0, 1e-6);
  const Eigen::Vector3d up = enu.enu_from_geodetic({0.0, 0.0, 25.0});
  EXPECT_NEAR(up.z(), 25.0, 1e-9);
  EXPECT_NEAR(up.head<2>().norm(), 0.0, 1e-9);
}

TEST(LocalEnu, RoundTripsAtMillimetreLevelOverTenKilometres) {
  const Geodetic ref{1.2966, 103.7764, 15.0};
  const LocalEnu enu(ref);
  double worst_m = 0.0;
  for (double e = -10000.0; e <= 10000.0; e += 1250.0) {
    for (double n = -10000.0; n <= 10000.0; n += 1250.0) {
      for (double u : {-50.0, 0.0, 20.0, 500.0}) {
        const Eigen::Vector3d p(e, n, u);
        const Eigen::Vector3d back = enu.enu_from_geodetic(enu.geodetic_from_enu(p));
        worst_m = std::max(worst_m, (back - p).norm());
      }
    }
  }
  EXPECT_LT(worst_m, 1e-3);
  // And the other way: geodetic -> ENU -> geodetic for points 10 km away.
  const Geodetic far{ref.lat_deg + 0.09, ref.lon_deg - 0.09, 120.0};
  const Geodetic back = enu.geodetic_from_enu(enu.enu_from_geodetic(far));
  EXPECT_NEAR(back.lat_deg, far.lat_deg, 1e-10);
  EXPECT_NEAR(back.lon_deg, far.lon_deg, 1e-10);
  EXPECT_NEAR(back.alt_m, far.alt_m, 1e-6);
}

TEST(LocalEnu, ReferenceMapsToOriginAndAxesAreOrthonormal) {
  const LocalEnu enu({47.3769, 8.5417, 408.0});
  EXPECT_LT(enu.enu_from_geodetic(enu.reference()).norm(), 1e-9);
  const Eigen::Matrix3d r = enu.enu_from_ecef_rotation();
  EXPECT_LT((r * r.transpose() - Eigen::Matrix3d::Identity()).norm(), 1e-12);
  EXPECT_NEAR(r.determinant(), 1.0, 1e-12);
}

}  // namespace
}  // namespace skystitch
