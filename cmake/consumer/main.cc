// Uses a few public headers of an installed skystitch and checks a known value.
#include <cmath>
#include <cstdio>

#include "skystitch/geo/wgs84.h"
#include "skystitch/sim/scenario.h"

int main() {
  const skystitch::LocalEnu enu({0.0, 0.0, 0.0});
  const Eigen::Vector3d p = enu.enu_from_geodetic({0.001, 0.0, 0.0});
  const skystitch::Scenario scenario{skystitch::SimulatorOptions{}};
  const bool ok = std::abs(p.y() - 110.574) < 0.001 && scenario.uav_count() == 12;
  std::printf("consumer: north %.3f m, %d UAVs: %s\n", p.y(), scenario.uav_count(), ok ? "ok" : "WRONG");
  return ok ? 0 : 1;
}
