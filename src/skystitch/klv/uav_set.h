// skystitch's private KLV packet, sent by a UAV node next to its ST 0601 packet for every frame:
// the frame's ORB features (their checksummed wire form, feature/feature_set.h) and its inter-frame
// flow homography. The key is the 16 ASCII bytes "skystitch.uav.v1": not a SMPTE universal label,
// so it cannot collide with a registered one, and readers that do not know it skip it by its length.
// Items (BER-OID tag, BER length, value; integers and doubles big-endian):
//   2 frame index (int64), 3 capture time (uint64 us since 1970), 4 features (bytes),
//   5 flow (int64 from_frame, then 9 IEEE doubles of cam_now_from_cam_prev, row-major),
//   6 flow inliers (uint32), 7 telemetry at full precision (6 IEEE doubles: latitude, longitude,
//   altitude above ground, roll, pitch, yaw; ST 0601's 16-bit altitude steps 0.3 m),
//   8 chunk (uint16 index, uint16 count), 9 capture wall-clock time (uint64 us since 1970, for
//   latency), 10 gimbal (uint8 mode: 1 relative to the airframe, 2 absolute; then roll, pitch, yaw
//   as 3 IEEE doubles, degrees, sensor/telemetry.h's GimbalAngles), 11 accuracy (2 IEEE doubles:
//   stated horizontal accuracy and rangefinder distance, m, NaN: none), and last 1 CRC-32 (IEEE
//   802.3) of every byte before its value. Items 10 and 11 are absent when they hold nothing; a
//   reader that predates them skips them.
// A frame travels as one header packet (no chunk item: flow, telemetry, wall time, the chunk count
// in item 8 with index 0xFFFF) and `count` feature chunks (items 2, 3, 8 and 4, each a self-contained
// serialize_features() subset), each its own KLV packet in its own PES packet: a lost transport
// packet costs one chunk, not the frame's metadata. Frame and time are in every packet.
#pragma once

#include <array>
#include <cstdint>
#include <limits>
#include <span>
#include <vector>

#include "skystitch/klv/klv.h"
#include "skystitch/util/status.h"

namespace skystitch::klv {

extern const Key kUavSetKey;

struct UavSet {
  int64_t frame = -1;
  uint64_t t_us = 0;
  std::vector<uint8_t> features;  // serialize_features() bytes
  bool flow_valid = false;
  int64_t flow_from_frame = -1;
  std::array<double, 9> flow_now_from_prev{1, 0, 0, 0, 1, 0, 0, 0, 1};
  uint32_t flow_inliers = 0;
  bool telemetry_valid = false;
  std::array<double, 6> telemetry{};  // lat_deg, lon_deg, alt_agl_m, roll_deg, pitch_deg, yaw_deg
  // Chunking: -1 = no chunk item (a whole frame in one packet); kHeaderChunk = the frame's header
  // packet, chunk_count the number of feature chunks; 0..count-1 = a feature chunk.
  int chunk_index = -1;
  int chunk_count = 0;
  uint64_t wall_us = 0;  // capture wall-clock time, 0: not sent
  uint8_t gimbal_mode = 0;              // 0: no gimbal item (a camera fixed to the airframe), 1 relative, 2 absolute
  std::array<double, 3> gimbal{};       // roll, pitch, yaw (deg)
  double h_acc_m = std::numeric_limits<double>::quiet_NaN();  // stated horizontal accuracy (m), NaN: none
  double range_m = std::numeric_limits<double>::quiet_NaN();  // rangefinder distance (m), NaN: none
  static constexpr int kHeaderChunk = 0xFFFF;
};

uint32_t crc32(std::span<const uint8_t> bytes);
std::vector<uint8_t> encode_uav_set(const UavSet& set);
Result<UavSet> decode_uav_set(std::span<const uint8_t> packet);

}  // namespace skystitch::klv
