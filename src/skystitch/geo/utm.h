// UTM zones (the standard 6-degree zones; the Norway and Svalbard exceptions are not applied) and
// the meridian convergence: the angle between true north and a zone's grid north at a point.
#pragma once

namespace skystitch {

// The zone (1..60) of a longitude in degrees.
int utm_zone(double lon_deg);
// The zone's central meridian, degrees.
double utm_central_meridian_deg(int zone);
// The convergence gamma, degrees, at a point of its own zone: a grid azimuth plus gamma is the true
// azimuth (gamma = atan(tan(lon - lon0) sin lat), negative west of the central meridian in the north).
double utm_convergence_deg(double lat_deg, double lon_deg);

}  // namespace skystitch
