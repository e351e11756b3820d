// MAVLink 1 and 2 (mavlink.io, "Packet Serialization"): framing, the X.25 checksum seeded with each
// message's CRC_EXTRA, MAVLink 2's truncated payloads and its 13-byte signature (skipped: frames are
// counted as signed, their signature is not checked), and the messages that place a camera:
// HEARTBEAT (#0), SYSTEM_TIME (#2), GPS_RAW_INT (#24), ATTITUDE (#30), ATTITUDE_QUATERNION (#31),
// GLOBAL_POSITION_INT (#33), DISTANCE_SENSOR (#132), CAMERA_IMAGE_CAPTURED (#263),
// MOUNT_ORIENTATION (#265), GIMBAL_DEVICE_ATTITUDE_STATUS (#285).
// A frame of a known message is taken only when its checksum holds; a frame of another message is
// counted by id but never decoded (its CRC_EXTRA is unknown here, so its bytes are unchecked).
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <map>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "skystitch/sensor/telemetry.h"
#include "skystitch/util/status.h"

namespace skystitch::mavlink {

constexpr uint8_t kMagicV1 = 0xFE, kMagicV2 = 0xFD;

namespace msg {
constexpr uint32_t kHeartbeat = 0, kSystemTime = 2, kGpsRawInt = 24, kAttitude = 30, kAttitudeQuaternion = 31,
                   kGlobalPositionInt = 33, kDistanceSensor = 132, kCameraImageCaptured = 263,
                   kMountOrientation = 265, kGimbalDeviceAttitudeStatus = 285;
}  // namespace msg

// CRC-16/MCRF4XX (the "X.25" of MAVLink's docs): polynomial 0x1021 reflected, seed 0xFFFF.
uint16_t crc_accumulate(uint8_t byte, uint16_t crc);
uint16_t crc_x25(std::span<const uint8_t> bytes, uint16_t crc = 0xFFFF);
// The CRC_EXTRA of a message this reader decodes; nullopt for any other id.
std::optional<uint8_t> crc_extra(uint32_t msgid);
// The payload length of such a message with all its extension fields (a shorter payload is padded).
std::optional<size_t> full_length(uint32_t msgid);

struct Frame {
  int version = 2;  // 1 or 2
  uint8_t seq = 0, sysid = 0, compid = 0;
  uint32_t msgid = 0;
  std::vector<uint8_t> payload;  // as sent (MAVLink 2 drops trailing zeros; readers pad)
  bool is_signed = false;
  bool crc_checked = false;  // false for messages whose CRC_EXTRA is not known here
};

enum class ParseStatus { kOk, kNeedMore, kNotMagic, kBadCrc };

struct ParsedFrame {
  ParseStatus status = ParseStatus::kNeedMore;
  size_t size = 0;  // bytes the frame takes (with its signature), for kOk and kBadCrc
  Frame frame;
};

// Reads one frame at data[0]; never reads past the span.
ParsedFrame parse_frame(std::span<const uint8_t> data);

// One frame serialised (for tests and for the simulator's telemetry out); `payload` as given, the
// checksum from the message's CRC_EXTRA (which must be known).
std::vector<uint8_t> encode_frame(int version, uint8_t seq, uint8_t sysid, uint8_t compid, uint32_t msgid,
                                  std::span<const uint8_t> payload);

struct Stats {
  int64_t frames = 0;          // frames taken (checked or of unknown id)
  int64_t crc_failures = 0;    // known messages whose checksum failed
  int64_t unknown_frames = 0;  // frames of ids not decoded here (counted, not checked)
  int64_t signed_frames = 0;
  int64_t skipped_bytes = 0;  // bytes between frames: damage, or another protocol
  int64_t bad_values = 0;     // checked frames whose values are out of range (NaN, latitude > 90)
  int64_t bad_times = 0;      // .tlog records whose own time stamp is damaged (the last good one used)
  std::map<uint32_t, int64_t> by_id;
};

// Typed messages. `time_us` is when the log or the receiver saw the frame (microseconds since 1970),
// `sysid` the sender, `boot_ms` the sender's own clock where the message carries one.
struct Heartbeat {
  int64_t time_us = 0;
  uint8_t sysid = 0, type = 0, autopilot = 0, base_mode = 0, system_status = 0;
};
struct SystemTime {
  int64_t time_us = 0;
  uint8_t sysid = 0;
  uint64_t unix_us = 0;
  uint32_t boot_ms = 0;
};
struct GpsRaw {
  int64_t time_us = 0;
  uint8_t sysid = 0;
  uint64_t usec = 0;
  double lat_deg = 0, lon_deg = 0, alt_msl_m = 0;
  uint8_t fix_type = 0, satellites = 0;
  std::optional<double> h_acc_m;  // extension field
};
struct AttitudeMsg {
  int64_t time_us = 0;
  uint8_t sysid = 0;
  uint32_t boot_ms = 0;
  double roll_deg = 0, pitch_deg = 0, yaw_deg = 0;  // yaw in [0, 360)
};
struct AttitudeQuaternion {
  int64_t time_us = 0;
  uint8_t sysid = 0;
  uint32_t boot_ms = 0;
  std::array<double, 4> q{};
};  // w, x, y, z
struct GlobalPosition {
  int64_t time_us = 0;
  uint8_t sysid = 0;
  uint32_t boot_ms = 0;
  double lat_deg = 0, lon_deg = 0, alt_msl_m = 0, relative_alt_m = 0;
  std::optional<double> heading_deg;  // absent when the sender says "unknown"
};
struct DistanceSensor {
  int64_t time_us = 0;
  uint8_t sysid = 0;
  uint32_t boot_ms = 0;
  double distance_m = 0, min_m = 0, max_m = 0;
  uint8_t orientation = 0;
};
struct CameraImageCaptured {
  int64_t time_us = 0;
  uint8_t sysid = 0;
  uint32_t boot_ms = 0;
  uint64_t time_utc_us = 0;
  double lat_deg = 0, lon_deg = 0, alt_msl_m = 0, relative_alt_m = 0;
  std::array<double, 4> q{};
  int32_t image_index = 0;
  int8_t capture_result = 0;
  std::string file_url;
};
struct MountOrientation {
  int64_t time_us = 0;
  uint8_t sysid = 0;
  uint32_t boot_ms = 0;
  double roll_deg = 0, pitch_deg = 0, yaw_deg = 0;
  std::optional<double> yaw_absolute_deg;
};
struct GimbalAttitude {
  int64_t time_us = 0;
  uint8_t sysid = 0;
  uint32_t boot_ms = 0;
  std::array<double, 4> q{};
  uint16_t flags = 0;
};

// Everything one log or one port delivered, by message.
struct Log {
  Stats stats;
  std::vector<Heartbeat> heartbeats;
  std::vector<SystemTime> system_times;
  std::vector<GpsRaw> gps_raw;
  std::vector<AttitudeMsg> attitudes;
  std::vector<AttitudeQuaternion> attitude_quaternions;
  std::vector<GlobalPosition> positions;
  std::vector<DistanceSensor> distances;
  std::vector<CameraImageCaptured> captures;
  std::vector<MountOrientation> mounts;
  std::vector<GimbalAttitude> gimbals;

  // Decodes a taken frame into its vector (frames of other ids only count).
  void add(const Frame& frame, int64_t time_us);
  // The UNIX time of a sender's boot clock: from that sender's SYSTEM_TIME nearest in time where it
  // has both clocks, else the time the frame was seen.
  int64_t unix_us(uint8_t sysid, uint32_t boot_ms, int64_t seen_us) const;
};

// Scans a byte stream (a serial line or UDP datagrams) for frames across calls: damaged or foreign
// bytes are skipped and counted, a frame split between calls is joined.
class StreamParser {
 public:
  explicit StreamParser(Log* log) : log_(log) {}
  void feed(std::span<const uint8_t> bytes, int64_t time_us);

 private:
  Log* log_;
  std::vector<uint8_t> pending_;
};

// A QGroundControl telemetry log: each frame preceded by its 8-byte big-endian UNIX time in
// microseconds. Damaged records are skipped (counted); the reader resynchronises on the next record.
Result<Log> read_tlog(const std::string& path);
Log parse_tlog(std::span<const uint8_t> bytes);

// Telemetry at UNIX times `t_us` (a video's frame times, shifted by the user's offset where the clocks
// differ): position and height above home from GLOBAL_POSITION_INT, attitude from ATTITUDE, the
// horizontal accuracy from GPS_RAW_INT, the gimbal from GIMBAL_DEVICE_ATTITUDE_STATUS or
// MOUNT_ORIENTATION (as absolute angles: their pitch and roll are from the horizon, and a yaw given
// in the vehicle's frame gets the vehicle's yaw added), a downward DISTANCE_SENSOR's range. Each
// value is interpolated between the two messages around the time (angles the short way round); one
// whose nearer message is more than `max_gap_us` away is NaN (the gimbal: absent). Frame numbers
// count from 0 in the order of `t_us`. Only messages of `sysid` count (-1: the sender of the most
// ATTITUDE messages, the vehicle of a one-vehicle log).
std::vector<TelemetrySample> telemetry_at(const Log& log, const std::vector<int64_t>& t_us, int sysid = -1,
                                          int64_t max_gap_us = 500000);
// The sender of the most ATTITUDE messages; -1 when there are none.
int vehicle_sysid(const Log& log);

}  // namespace skystitch::mavlink
