#include "skystitch/sensor/misb.h"

#include <cmath>
#include <limits>

#include <Eigen/Dense>

#include "skystitch/geo/utm.h"
#include "skystitch/util/units.h"

namespace skystitch {
namespace {

constexpr double kNoValue = std::numeric_limits<double>::quiet_NaN();

std::optional<Geodetic> geodetic(const std::optional<double>& lat, const std::optional<double>& lon,
                                 const std::optional<double>& alt) {
  if (!lat || !lon) return std::nullopt;
  return Geodetic{*lat, *lon, alt.value_or(kNoValue)};
}

}  // namespace

MisbView view_from_0601(const klv::Uas0601& m) {
  MisbView v;
  if (m.precision_time_us) v.time_us = static_cast<int64_t>(*m.precision_time_us);
  v.sensor = geodetic(m.sensor_latitude_deg, m.sensor_longitude_deg, m.sensor_altitude_m);
  const std::optional<double> pitch = m.platform_pitch_full_deg ? m.platform_pitch_full_deg : m.platform_pitch_deg;
  const std::optional<double> roll = m.platform_roll_full_deg ? m.platform_roll_full_deg : m.platform_roll_deg;
  if (m.platform_heading_deg) v.platform = Attitude{roll.value_or(0.0), pitch.value_or(0.0), *m.platform_heading_deg};
  if (v.platform && m.sensor_relative_azimuth_deg && m.sensor_relative_elevation_deg) {
    const Attitude relative{m.sensor_relative_roll_deg.value_or(0.0), *m.sensor_relative_elevation_deg,
                            *m.sensor_relative_azimuth_deg};
    v.pointing = attitude_from_rotation(ned_from_body(*v.platform) * ned_from_body(relative));
  }
  v.hfov_deg = m.sensor_hfov_deg;
  v.vfov_deg = m.sensor_vfov_deg;
  v.slant_range_m = m.slant_range_m;
  v.frame_center = geodetic(m.frame_center_latitude_deg, m.frame_center_longitude_deg, m.frame_center_elevation_m);
  if (m.corners_deg) {
    v.corners_deg = m.corners_deg;
  } else if (m.corner_offsets_deg && v.frame_center) {
    std::array<double, 8> c = *m.corner_offsets_deg;
    for (size_t k = 0; k < 8; ++k) c[k] += k % 2 == 0 ? v.frame_center->lat_deg : v.frame_center->lon_deg;
    v.corners_deg = c;
  }
  return v;
}

MisbView view_from_0104(const klv::Eg0104& m, NorthReference north) {
  MisbView v;
  if (m.time_us) v.time_us = static_cast<int64_t>(*m.time_us);
  v.sensor = geodetic(m.sensor_latitude_deg, m.sensor_longitude_deg, m.sensor_altitude_m);
  if (m.platform_heading_deg)
    v.platform = Attitude{m.platform_roll_deg.value_or(0.0), m.platform_pitch_deg.value_or(0.0), *m.platform_heading_deg};
  if (m.angle_to_north_deg && m.obliquity_deg) {
    double azimuth = *m.angle_to_north_deg;
    if (north == NorthReference::kUtmGrid && v.sensor)
      azimuth += utm_convergence_deg(v.sensor->lat_deg, v.sensor->lon_deg);
    v.pointing = Attitude{m.sensor_roll_deg.value_or(0.0), *m.obliquity_deg, azimuth};
  }
  v.hfov_deg = m.hfov_deg;
  v.vfov_deg = m.vfov_deg;
  v.slant_range_m = m.slant_range_m;
  v.frame_center = geodetic(m.frame_center_latitude_deg, m.frame_center_longitude_deg, m.frame_center_elevation_m);
  v.corners_deg = m.corners_deg;
  return v;
}

std::optional<double> ground_elevation(const MisbView& view) {
  if (view.frame_center && std::isfinite(view.frame_center->alt_m)) return view.frame_center->alt_m;
  if (!view.sensor || !std::isfinite(view.sensor->alt_m) || !view.pointing || !view.slant_range_m) return std::nullopt;
  const double down = -std::sin(view.pointing->pitch_deg * kDegToRad);  // of the line of sight, per metre
  if (down <= 0.0) return std::nullopt;
  return view.sensor->alt_m - *view.slant_range_m * down;
}

std::optional<MisbCamera> camera_of(const MisbView& view, int width, int height, const LocalEnu& enu) {
  if (!view.sensor || !std::isfinite(view.sensor->alt_m) || !view.pointing || !view.hfov_deg || !view.vfov_deg ||
      *view.hfov_deg <= 0.0 || *view.vfov_deg <= 0.0 || width <= 0 || height <= 0)
    return std::nullopt;
  MisbCamera c;
  c.intrinsics = intrinsics_from_fov(width, height, *view.hfov_deg, *view.vfov_deg);
  c.pose.position = enu.enu_from_geodetic(*view.sensor);
  c.pose.enu_from_cam = enu_from_ned() * ned_from_body(*view.pointing) * pointing_from_camera();
  return c;
}

std::optional<std::array<Eigen::Vector2d, 4>> project_footprint(const MisbCamera& camera, double ground_elevation_m,
                                                                const LocalEnu& enu) {
  const double w = camera.intrinsics.width, h = camera.intrinsics.height;
  const Eigen::Vector2d pixels[4] = {{-0.5, -0.5}, {w - 0.5, -0.5}, {w - 0.5, h - 0.5}, {-0.5, h - 0.5}};
  const Eigen::Matrix3d cam_from_pixel = camera.intrinsics.camera_matrix.inverse();
  // The ground plane's height in `enu`: an elevation above the reference's, less the curvature
  // (ENU's up drops away from the tangent point), taken at the camera's own position.
  const Eigen::Vector3d& c = camera.pose.position;
  const Geodetic below = enu.geodetic_from_enu(c);
  const double ground_z = enu.enu_from_geodetic({below.lat_deg, below.lon_deg, ground_elevation_m}).z();
  std::array<Eigen::Vector2d, 4> out;
  for (int k = 0; k < 4; ++k) {
    const Eigen::Vector3d ray = camera.pose.enu_from_cam * (cam_from_pixel * pixels[k].homogeneous());
    if (ray.z() >= -1e-9) return std::nullopt;
    const double t = (ground_z - c.z()) / ray.z();
    if (t <= 0.0) return std::nullopt;
    out[static_cast<size_t>(k)] = (c + t * ray).head<2>();
  }
  return out;
}

TelemetrySample telemetry_from_view(const MisbView& view, int64_t frame, int64_t t_us) {
  TelemetrySample s;
  s.frame = frame;
  s.t_us = t_us;
  s.lat_deg = view.sensor ? view.sensor->lat_deg : kNoValue;
  s.lon_deg = view.sensor ? view.sensor->lon_deg : kNoValue;
  const std::optional<double> ground = ground_elevation(view);
  s.alt_agl_m = view.sensor && ground ? view.sensor->alt_m - *ground : kNoValue;
  s.attitude = view.platform ? *view.platform : Attitude{kNoValue, kNoValue, kNoValue};
  if (view.pointing) {
    s.gimbal = {GimbalMode::kAbsolute, view.pointing->roll_deg, view.pointing->pitch_deg,
                wrap_degrees_360(view.pointing->yaw_deg)};
  }
  return s;
}

std::optional<MisbView> view_from_packet(const klv::Packet& p, std::span<const uint8_t> bytes, bool* refused) {
  *refused = false;
  if (p.key == klv::kUasLocalSetKey) {
    auto m = klv::decode_0601(bytes);
    if (m.ok()) return view_from_0601(*m);
    *refused = true;
  } else if (klv::same_key(p.key, klv::kEg0104SetKey)) {
    auto m = klv::decode_eg0104(bytes);
    if (m.ok()) return view_from_0104(*m);
    *refused = true;
  }
  return std::nullopt;
}

bool MisbTrack::read(std::span<const std::vector<uint8_t>> units) {
  bool fresh = false;
  for (const std::vector<uint8_t>& unit : units) {
    std::string error;
    for (const klv::Packet& p : klv::split_packets(unit, &error)) {
      const std::span<const uint8_t> bytes = std::span<const uint8_t>(unit).subspan(p.offset, p.size());
      bool refused = false;
      const std::optional<MisbView> v = view_from_packet(p, bytes, &refused);
      bad_units_ += refused;  // a checksum that fails: the whole packet is refused, never half read
      if (!v) continue;
      view_ = v;
      fresh = true;
      if (const auto g = ground_elevation(*v)) ground_ = g;
      if (v->hfov_deg && v->vfov_deg && *v->hfov_deg > 0 && *v->vfov_deg > 0 && *v->hfov_deg < 180 &&
          *v->vfov_deg < 180) {
        hfov_.push_back(*v->hfov_deg);
        vfov_.push_back(*v->vfov_deg);
      }
    }
    if (!error.empty()) ++bad_units_;
  }
  return fresh;
}

}  // namespace skystitch
