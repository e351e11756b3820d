// telemetry_at(): the messages of a MAVLink log resampled at video frame times.
#include <algorithm>
#include <cmath>
#include <limits>
#include <map>

#include <Eigen/Geometry>

#include "skystitch/geometry/rotation.h"
#include "skystitch/sensor/mavlink.h"

namespace skystitch::mavlink {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr uint8_t kSensorOrientationDown = 25;  // MAV_SENSOR_ROTATION_PITCH_270
constexpr uint16_t kGimbalYawInEarthFrame = 64, kGimbalYawLock = 16;

// A time series of one message: the sender's times and the values taken from each message.
template <int N>
struct Series {
  std::vector<int64_t> t;
  std::vector<std::array<double, N>> v;
  std::array<bool, N> angle{};  // interpolated the short way round

  // Interpolated values at `time`; false when the nearer sample is more than `max_gap` away.
  bool at(int64_t time, int64_t max_gap, std::array<double, N>* out) const {
    if (t.empty()) return false;
    const auto it = std::lower_bound(t.begin(), t.end(), time);
    const size_t b = static_cast<size_t>(
        std::min<std::ptrdiff_t>(it - t.begin(), static_cast<std::ptrdiff_t>(t.size()) - 1));
    const size_t a = b > 0 && t[b] > time ? b - 1 : b;
    const int64_t nearest = std::min(std::llabs(time - t[a]), std::llabs(time - t[b]));
    if (nearest > max_gap) return false;
    const double f = (t[b] == t[a] || time <= t[a]) ? 0.0
                     : time >= t[b]                 ? 1.0
                                    : static_cast<double>(time - t[a]) / static_cast<double>(t[b] - t[a]);
    for (int k = 0; k < N; ++k)
      (*out)[k] = angle[k] ? interpolate_degrees(v[a][k], v[b][k], f) : v[a][k] + f * (v[b][k] - v[a][k]);
    return true;
  }
  void add(int64_t time, const std::array<double, N>& value) {
    if (!t.empty() && time < t.back()) return;  // out of order: the sender's clock stepped back
    t.push_back(time);
    v.push_back(value);
  }
};

// Roll, pitch, yaw (degrees) of a w-x-y-z quaternion that rotates the gimbal frame into NED.
std::array<double, 3> euler_of(const std::array<double, 4>& q) {
  const Eigen::Quaterniond quat(q[0], q[1], q[2], q[3]);
  const Attitude a = attitude_from_rotation(quat.normalized().toRotationMatrix());
  return {a.roll_deg, a.pitch_deg, a.yaw_deg};
}

}  // namespace

int vehicle_sysid(const Log& log) {
  std::map<int, int64_t> count;
  for (const AttitudeMsg& a : log.attitudes) ++count[a.sysid];
  int best = -1;
  for (const auto& [id, n] : count)
    if (best < 0 || n > count[best]) best = id;
  return best;
}

std::vector<TelemetrySample> telemetry_at(const Log& log, const std::vector<int64_t>& t_us, int sysid,
                                          int64_t max_gap_us) {
  if (sysid < 0) sysid = vehicle_sysid(log);
  Series<4> position;  // lat, lon, relative altitude, sender's heading (unused)
  for (const GlobalPosition& p : log.positions)
    if (p.sysid == sysid)
      position.add(log.unix_us(p.sysid, p.boot_ms, p.time_us), {p.lat_deg, p.lon_deg, p.relative_alt_m, 0.0});
  Series<3> attitude;
  attitude.angle = {true, false, true};
  for (const AttitudeMsg& a : log.attitudes)
    if (a.sysid == sysid)
      attitude.add(log.unix_us(a.sysid, a.boot_ms, a.time_us), {a.roll_deg, a.pitch_deg, a.yaw_deg});
  Series<1> accuracy;
  for (const GpsRaw& g : log.gps_raw)
    if (g.sysid == sysid && g.h_acc_m) accuracy.add(g.time_us, {*g.h_acc_m});
  Series<1> range;
  for (const DistanceSensor& d : log.distances)
    if (d.sysid == sysid && d.orientation == kSensorOrientationDown && d.distance_m >= d.min_m &&
        d.distance_m <= d.max_m)
      range.add(log.unix_us(d.sysid, d.boot_ms, d.time_us), {d.distance_m});
  // Gimbal: roll, pitch, yaw, and 1 when the yaw is already absolute.
  Series<4> gimbal;
  gimbal.angle = {true, false, true, false};
  for (const GimbalAttitude& g : log.gimbals) {
    if (g.sysid != sysid) continue;
    const auto e = euler_of(g.q);
    const bool earth = (g.flags & (kGimbalYawInEarthFrame | kGimbalYawLock)) != 0;
    gimbal.add(log.unix_us(g.sysid, g.boot_ms, g.time_us), {e[0], e[1], e[2], earth ? 1.0 : 0.0});
  }
  if (log.gimbals.empty()) {
    for (const MountOrientation& m : log.mounts)
      if (m.sysid == sysid)
        gimbal.add(log.unix_us(m.sysid, m.boot_ms, m.time_us),
                   {m.roll_deg, m.pitch_deg, m.yaw_absolute_deg.value_or(m.yaw_deg),
                    m.yaw_absolute_deg ? 1.0 : 0.0});
  }
  std::vector<TelemetrySample> out;
  out.reserve(t_us.size());
  for (size_t i = 0; i < t_us.size(); ++i) {
    TelemetrySample s;
    s.frame = static_cast<int64_t>(i);
    s.t_us = t_us[i];
    std::array<double, 4> p{kNaN, kNaN, kNaN, kNaN};
    std::array<double, 3> a{kNaN, kNaN, kNaN};
    std::array<double, 1> r{kNaN}, h{kNaN};
    position.at(t_us[i], max_gap_us, &p);
    attitude.at(t_us[i], max_gap_us, &a);
    range.at(t_us[i], max_gap_us, &r);
    accuracy.at(t_us[i], 5 * max_gap_us, &h);  // GPS_RAW_INT comes at a few hertz
    s.lat_deg = p[0];
    s.lon_deg = p[1];
    s.alt_agl_m = p[2];
    s.attitude = {a[0], a[1], wrap_degrees_360(a[2])};
    s.range_m = r[0];
    s.h_acc_m = h[0];
    std::array<double, 4> g{};
    if (gimbal.at(t_us[i], max_gap_us, &g) && (g[3] > 0.5 || std::isfinite(a[2]))) {
      s.gimbal = {GimbalMode::kAbsolute, g[0], g[1], wrap_degrees_360(g[3] > 0.5 ? g[2] : g[2] + a[2])};
    }
    out.push_back(s);
  }
  return out;
}

}  // namespace skystitch::mavlink
