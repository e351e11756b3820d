#include "skystitch/geo/utm.h"

#include <cmath>

#include <gtest/gtest.h>

namespace skystitch {
namespace {

TEST(Utm, ZonesAndCentralMeridians) {
  EXPECT_EQ(utm_zone(-77.37), 18);
  EXPECT_DOUBLE_EQ(utm_central_meridian_deg(18), -75.0);
  EXPECT_EQ(utm_zone(2.23), 31);
  EXPECT_DOUBLE_EQ(utm_central_meridian_deg(31), 3.0);
  EXPECT_EQ(utm_zone(-180.0), 1);
  EXPECT_EQ(utm_zone(179.99), 60);
  EXPECT_EQ(utm_zone(180.0), 1);  // the same meridian as -180
}

// gamma = atan(tan(dlon) sin(lat)), worked by hand: zero on the central meridian and the equator,
// negative west of the meridian in the north, positive in the south.
TEST(Utm, ConvergenceOfHandWorkedPoints) {
  EXPECT_NEAR(utm_convergence_deg(38.25, -75.0), 0.0, 1e-12);
  EXPECT_NEAR(utm_convergence_deg(0.0, -77.0), 0.0, 1e-12);
  // tan(-2.37 deg) = -0.041390, sin(38.25 deg) = 0.619094: atan(-0.025624) = -1.4678 deg.
  EXPECT_NEAR(utm_convergence_deg(38.25, -77.37), -1.4678, 1e-3);
  EXPECT_NEAR(utm_convergence_deg(-38.25, -77.37), 1.4678, 1e-3);
  EXPECT_NEAR(utm_convergence_deg(60.0, 3.0 + 2.9), 2.512, 1e-3);  // atan(tan(2.9) * 0.866)
}

}  // namespace
}  // namespace skystitch
