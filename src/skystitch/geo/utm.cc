#include "skystitch/geo/utm.h"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace skystitch {

int utm_zone(double lon_deg) {
  const double wrapped = lon_deg - 360.0 * std::floor((lon_deg + 180.0) / 360.0);
  return std::clamp(static_cast<int>(std::floor((wrapped + 180.0) / 6.0)) + 1, 1, 60);
}

double utm_central_meridian_deg(int zone) { return -183.0 + 6.0 * zone; }

double utm_convergence_deg(double lat_deg, double lon_deg) {
  constexpr double kRad = std::numbers::pi / 180.0;
  double d = lon_deg - utm_central_meridian_deg(utm_zone(lon_deg));
  d -= 360.0 * std::round(d / 360.0);
  return std::atan(std::tan(d * kRad) * std::sin(lat_deg * kRad)) / kRad;
}

}  // namespace skystitch
