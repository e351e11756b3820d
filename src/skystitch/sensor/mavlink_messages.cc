// The typed messages of mavlink.h: little-endian fields at their wire offsets (fields sorted by size,
// as MAVLink serialises them), a truncated MAVLink 2 payload padded with zeros first.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <iterator>

#include "skystitch/geometry/rotation.h"
#include "skystitch/sensor/mavlink.h"
#include "skystitch/util/units.h"

namespace skystitch::mavlink {
namespace {

// A payload padded to its message's full length.
class Fields {
 public:
  Fields(const std::vector<uint8_t>& payload, size_t length) : bytes_(payload) {
    if (bytes_.size() < length) bytes_.resize(length, 0);
  }
  template <typename T>
  T get(size_t offset) const {
    T v;
    std::memcpy(&v, bytes_.data() + offset, sizeof(T));  // MAVLink is little-endian, as are our targets
    return v;
  }
  double f32(size_t offset) const { return static_cast<double>(get<float>(offset)); }
  double deg_e7(size_t offset) const { return 1e-7 * static_cast<double>(get<int32_t>(offset)); }
  double mm(size_t offset) const { return 1e-3 * static_cast<double>(get<int32_t>(offset)); }
  std::array<double, 4> quaternion(size_t offset) const {
    return {f32(offset), f32(offset + 4), f32(offset + 8), f32(offset + 12)};
  }

 private:
  std::vector<uint8_t> bytes_;
};

bool finite_all(std::initializer_list<double> values) {
  return std::all_of(values.begin(), values.end(), [](double v) { return std::isfinite(v); });
}
bool valid_position(double lat, double lon) { return std::abs(lat) <= 90.0 && std::abs(lon) <= 180.0; }
bool valid_quaternion(const std::array<double, 4>& q) {
  const double n = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  return std::isfinite(n) && std::abs(n - 1.0) < 1e-2;
}
// Each returns false when the values are out of range (counted as bad values, never stored).
bool add_position(const Fields& f, int64_t t, uint8_t s, Log* log) {
  GlobalPosition m{t, s, f.get<uint32_t>(0), f.deg_e7(4), f.deg_e7(8), f.mm(12), f.mm(16), std::nullopt};
  if (const uint16_t hdg = f.get<uint16_t>(26); hdg != UINT16_MAX) m.heading_deg = 0.01 * hdg;
  if (!valid_position(m.lat_deg, m.lon_deg)) return false;
  log->positions.push_back(m);
  return true;
}

bool add_gps(const Fields& f, int64_t t, uint8_t s, Log* log) {
  GpsRaw m{t,
           s,
           f.get<uint64_t>(0),
           f.deg_e7(8),
           f.deg_e7(12),
           f.mm(16),
           f.get<uint8_t>(28),
           f.get<uint8_t>(29),
           std::nullopt};
  if (const uint32_t h = f.get<uint32_t>(34); h != 0) m.h_acc_m = 1e-3 * h;
  if (!valid_position(m.lat_deg, m.lon_deg)) return false;
  log->gps_raw.push_back(m);
  return true;
}

bool add_attitude(const Fields& f, int64_t t, uint8_t s, Log* log) {
  const double r = f.f32(4), p = f.f32(8), y = f.f32(12);
  if (!finite_all({r, p, y}) || std::abs(r) > 7.0 || std::abs(p) > 7.0 || std::abs(y) > 7.0) return false;
  log->attitudes.push_back(
      {t, s, f.get<uint32_t>(0), r * kRadToDeg, p * kRadToDeg, wrap_degrees_360(y * kRadToDeg)});
  return true;
}

bool add_capture(const Fields& f, int64_t t, uint8_t s, Log* log) {
  CameraImageCaptured m{
      t,        s,        f.get<uint32_t>(8), f.get<uint64_t>(0), f.deg_e7(12),      f.deg_e7(16),
      f.mm(20), f.mm(24), f.quaternion(28),   f.get<int32_t>(44), f.get<int8_t>(49), {}};
  char text[206] = {};
  for (size_t i = 0; i < 205; ++i) text[i] = static_cast<char>(f.get<uint8_t>(50 + i));
  m.file_url = std::string(text, strnlen(text, 205));
  if (!valid_position(m.lat_deg, m.lon_deg) || !valid_quaternion(m.q)) return false;
  log->captures.push_back(std::move(m));
  return true;
}

bool add_mount(const Fields& f, int64_t t, uint8_t s, Log* log, size_t sent) {
  MountOrientation m{t, s, f.get<uint32_t>(0), f.f32(4), f.f32(8), f.f32(12), std::nullopt};
  if (sent > 16) m.yaw_absolute_deg = f.f32(16);
  if (!finite_all({m.roll_deg, m.pitch_deg, m.yaw_deg})) return false;
  log->mounts.push_back(m);
  return true;
}

bool add_decoded(const Frame& frame, size_t length, int64_t t, Log* log) {
  const Fields f(frame.payload, length);
  const uint8_t s = frame.sysid;
  switch (frame.msgid) {
    case msg::kHeartbeat:
      log->heartbeats.push_back(
          {t, frame.sysid, f.get<uint8_t>(4), f.get<uint8_t>(5), f.get<uint8_t>(6), f.get<uint8_t>(7)});
      return true;
    case msg::kSystemTime:
      log->system_times.push_back({t, s, f.get<uint64_t>(0), f.get<uint32_t>(8)});
      return true;
    case msg::kGpsRawInt:
      return add_gps(f, t, s, log);
    case msg::kAttitude:
      return add_attitude(f, t, s, log);
    case msg::kAttitudeQuaternion: {
      AttitudeQuaternion m{t, s, f.get<uint32_t>(0), f.quaternion(4)};
      if (!valid_quaternion(m.q)) return false;
      log->attitude_quaternions.push_back(m);
      return true;
    }
    case msg::kGlobalPositionInt:
      return add_position(f, t, s, log);
    case msg::kDistanceSensor:
      log->distances.push_back({t, s, f.get<uint32_t>(0), 0.01 * f.get<uint16_t>(8),
                                0.01 * f.get<uint16_t>(4), 0.01 * f.get<uint16_t>(6), f.get<uint8_t>(12)});
      return true;
    case msg::kCameraImageCaptured:
      return add_capture(f, t, s, log);
    case msg::kMountOrientation:
      return add_mount(f, t, s, log, frame.payload.size());
    case msg::kGimbalDeviceAttitudeStatus: {
      GimbalAttitude m{t, s, f.get<uint32_t>(0), f.quaternion(4), f.get<uint16_t>(36)};
      if (!valid_quaternion(m.q)) return false;
      log->gimbals.push_back(m);
      return true;
    }
    default:
      return true;
  }
}

}  // namespace

void Log::add(const Frame& frame, int64_t time_us) {
  ++stats.frames;
  ++stats.by_id[frame.msgid];
  if (frame.is_signed) ++stats.signed_frames;
  if (!frame.crc_checked) {
    ++stats.unknown_frames;
    return;
  }
  if (!add_decoded(frame, *full_length(frame.msgid), time_us, this)) ++stats.bad_values;
}

int64_t Log::unix_us(uint8_t sysid, uint32_t boot_ms, int64_t seen_us) const {
  // The sender's SYSTEM_TIME nearest to when the frame was seen (its boot clock restarts with it),
  // searched outward from that time; one without a UNIX time (no GPS yet) or without a boot time (a
  // ground station's) cannot map.
  auto usable = [&](const SystemTime& st) { return st.sysid == sysid && st.unix_us != 0 && st.boot_ms != 0; };
  const auto mid = std::lower_bound(system_times.begin(), system_times.end(), seen_us,
                                    [](const SystemTime& st, int64_t t) { return st.time_us < t; });
  auto after = mid;
  auto before = std::make_reverse_iterator(mid);
  while (after != system_times.end() && !usable(*after)) ++after;
  while (before != system_times.rend() && !usable(*before)) ++before;
  const SystemTime* best = nullptr;
  if (after != system_times.end()) best = &*after;
  if (before != system_times.rend() &&
      (best == nullptr || seen_us - before->time_us < best->time_us - seen_us))
    best = &*before;
  if (best == nullptr) return seen_us;
  return static_cast<int64_t>(best->unix_us) - static_cast<int64_t>(best->boot_ms) * 1000 +
         static_cast<int64_t>(boot_ms) * 1000;
}

}  // namespace skystitch::mavlink
