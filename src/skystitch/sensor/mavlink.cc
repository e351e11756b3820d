#include "skystitch/sensor/mavlink.h"

#include <algorithm>
#include <fstream>
#include <iterator>

namespace skystitch::mavlink {
namespace {

struct Known {
  uint32_t id;
  uint8_t crc_extra;
  size_t length;  // with every extension field: the length a truncated payload is padded to
};

// From the MAVLink common message set (common.xml, minimal.xml).
constexpr Known kKnown[] = {
    {msg::kHeartbeat, 50, 9},
    {msg::kSystemTime, 137, 12},
    {msg::kGpsRawInt, 24, 52},
    {msg::kAttitude, 39, 28},
    {msg::kAttitudeQuaternion, 246, 48},
    {msg::kGlobalPositionInt, 104, 28},
    {msg::kDistanceSensor, 85, 39},
    {msg::kCameraImageCaptured, 133, 255},
    {msg::kMountOrientation, 26, 20},
    {msg::kGimbalDeviceAttitudeStatus, 137, 49},
};

const Known* known(uint32_t id) {
  for (const Known& k : kKnown)
    if (k.id == id) return &k;
  return nullptr;
}

constexpr size_t kHeaderV1 = 6, kHeaderV2 = 10, kSignature = 13;
constexpr uint8_t kIncompatSigned = 0x01;

}  // namespace

uint16_t crc_accumulate(uint8_t byte, uint16_t crc) {
  uint8_t t = static_cast<uint8_t>(byte ^ (crc & 0xFF));
  t = static_cast<uint8_t>(t ^ (t << 4));
  return static_cast<uint16_t>((crc >> 8) ^ (t << 8) ^ (t << 3) ^ (t >> 4));
}

uint16_t crc_x25(std::span<const uint8_t> bytes, uint16_t crc) {
  for (uint8_t b : bytes) crc = crc_accumulate(b, crc);
  return crc;
}

std::optional<uint8_t> crc_extra(uint32_t msgid) {
  const Known* k = known(msgid);
  return k ? std::optional<uint8_t>(k->crc_extra) : std::nullopt;
}

std::optional<size_t> full_length(uint32_t msgid) {
  const Known* k = known(msgid);
  return k ? std::optional<size_t>(k->length) : std::nullopt;
}

ParsedFrame parse_frame(std::span<const uint8_t> data) {
  ParsedFrame out;
  if (data.empty()) return out;
  if (data[0] != kMagicV1 && data[0] != kMagicV2) {
    out.status = ParseStatus::kNotMagic;
    return out;
  }
  const bool v2 = data[0] == kMagicV2;
  const size_t header = v2 ? kHeaderV2 : kHeaderV1;
  if (data.size() < header) return out;  // kNeedMore
  const size_t length = data[1];
  if (v2 && (data[2] & ~kIncompatSigned) != 0) {
    out.status =
        ParseStatus::kNotMagic;  // an incompatibility flag this reader does not know: not a frame for it
    return out;
  }
  const bool is_signed = v2 && (data[2] & kIncompatSigned) != 0;
  const size_t size = header + length + 2 + (is_signed ? kSignature : 0);
  if (data.size() < size) return out;
  Frame& f = out.frame;
  f.version = v2 ? 2 : 1;
  f.is_signed = is_signed;
  f.seq = data[v2 ? 4 : 2];
  f.sysid = data[v2 ? 5 : 3];
  f.compid = data[v2 ? 6 : 4];
  f.msgid = v2 ? (data[7] | (data[8] << 8) | (static_cast<uint32_t>(data[9]) << 16)) : data[5];
  f.payload.assign(data.begin() + static_cast<std::ptrdiff_t>(header),
                   data.begin() + static_cast<std::ptrdiff_t>(header + length));
  out.size = size;
  if (const Known* k = known(f.msgid)) {
    uint16_t crc = crc_x25(data.subspan(1, header - 1 + length));
    crc = crc_accumulate(k->crc_extra, crc);
    const uint16_t sent = static_cast<uint16_t>(data[header + length] | (data[header + length + 1] << 8));
    // A MAVLink 1 frame carries the base fields at full length; anything longer than the message is damage.
    if (crc != sent || length > k->length) {
      out.status = ParseStatus::kBadCrc;
      return out;
    }
    f.crc_checked = true;
  }
  out.status = ParseStatus::kOk;
  return out;
}

std::vector<uint8_t> encode_frame(int version, uint8_t seq, uint8_t sysid, uint8_t compid, uint32_t msgid,
                                  std::span<const uint8_t> payload) {
  const std::optional<uint8_t> extra = crc_extra(msgid);
  if (!extra || payload.size() > 255 || (version == 1 && msgid > 255))
    throw std::logic_error("encode_frame: message " + std::to_string(msgid) + " cannot be encoded");
  std::vector<uint8_t> out;
  if (version == 1) {
    out = {kMagicV1, static_cast<uint8_t>(payload.size()), seq, sysid, compid, static_cast<uint8_t>(msgid)};
  } else {
    out = {kMagicV2,
           static_cast<uint8_t>(payload.size()),
           0,
           0,
           seq,
           sysid,
           compid,
           static_cast<uint8_t>(msgid),
           static_cast<uint8_t>(msgid >> 8),
           static_cast<uint8_t>(msgid >> 16)};
  }
  out.insert(out.end(), payload.begin(), payload.end());
  const uint16_t crc = crc_accumulate(*extra, crc_x25(std::span<const uint8_t>(out).subspan(1)));
  out.push_back(static_cast<uint8_t>(crc & 0xFF));
  out.push_back(static_cast<uint8_t>(crc >> 8));
  return out;
}

void StreamParser::feed(std::span<const uint8_t> bytes, int64_t time_us) {
  pending_.insert(pending_.end(), bytes.begin(), bytes.end());
  size_t pos = 0;
  while (pos < pending_.size()) {
    const ParsedFrame p = parse_frame(std::span<const uint8_t>(pending_).subspan(pos));
    if (p.status == ParseStatus::kNeedMore) break;
    if (p.status == ParseStatus::kOk) {
      log_->add(p.frame, time_us);
      pos += p.size;
      continue;
    }
    // Not a frame here, or a damaged one whose length may be damaged too: step one byte on.
    if (p.status == ParseStatus::kBadCrc)
      ++log_->stats.crc_failures;
    else
      ++log_->stats.skipped_bytes;
    ++pos;
  }
  pending_.erase(pending_.begin(), pending_.begin() + static_cast<std::ptrdiff_t>(pos));
}

namespace {

constexpr size_t kStamp = 8;
constexpr int64_t kMaxBackwardUs = 1000000, kMaxForwardUs = 600000000, kConfirmJumpUs = 10000000;

int64_t read_stamp(std::span<const uint8_t> d, size_t pos) {
  uint64_t v = 0;
  for (size_t i = 0; i < kStamp; ++i) v = (v << 8) | d[pos + i];
  return static_cast<int64_t>(v);
}

bool near_in_time(int64_t t, int64_t last_us) {
  return t >= last_us - kMaxBackwardUs && t <= last_us + kMaxForwardUs;
}

// Whether a record starts at `pos` with a time near `t` (or the log ends there): a frame that reads,
// or one whose checksum fails (that frame is damaged, not the one before it).
bool lines_up(std::span<const uint8_t> d, size_t pos, int64_t t) {
  if (pos == d.size()) return true;
  if (pos + kStamp >= d.size()) return false;
  const ParseStatus s = parse_frame(d.subspan(pos + kStamp)).status;
  return (s == ParseStatus::kOk || s == ParseStatus::kBadCrc) && near_in_time(read_stamp(d, pos), t);
}

// The log's time at its start: the median of the first records' times, so that one damaged time
// stamp at the start does not set the clock.
int64_t initial_time(std::span<const uint8_t> d) {
  std::vector<int64_t> stamps;
  for (size_t pos = 0; pos + kStamp < d.size() && stamps.size() < 9;) {
    const ParsedFrame p = parse_frame(d.subspan(pos + kStamp));
    if (p.status != ParseStatus::kOk) break;
    stamps.push_back(read_stamp(d, pos));
    pos += kStamp + p.size;
  }
  if (stamps.empty()) return 0;
  std::nth_element(stamps.begin(), stamps.begin() + static_cast<std::ptrdiff_t>(stamps.size() / 2),
                   stamps.end());
  return stamps[stamps.size() / 2];
}

// The record at `pos`, when one is there: a frame that reads (of a known message with its checksum,
// or of another whose next record lines up) and its time, or the last time where its own is damaged.
bool take_record(std::span<const uint8_t> d, size_t pos, int64_t* last_us, Log* log, size_t* size) {
  const ParsedFrame p = parse_frame(d.subspan(pos + kStamp));
  if (p.status != ParseStatus::kOk) {
    if (p.status == ParseStatus::kBadCrc) ++log->stats.crc_failures;
    return false;
  }
  const size_t next = pos + kStamp + p.size;
  int64_t t = read_stamp(d, pos);
  bool time_ok = *last_us == 0 || near_in_time(t, *last_us);
  if (time_ok && *last_us != 0 && t > *last_us + kConfirmJumpUs) time_ok = lines_up(d, next, t);
  if (!p.frame.crc_checked && !lines_up(d, next, time_ok ? t : *last_us)) return false;
  if (!time_ok) {
    ++log->stats.bad_times;
    t = *last_us;
  }
  *last_us = t;
  log->add(p.frame, t);
  *size = kStamp + p.size;
  return true;
}

}  // namespace

Log parse_tlog(std::span<const uint8_t> d) {
  Log log;
  size_t pos = 0;
  int64_t last_us = initial_time(d);
  bool reanchored = false;
  while (pos + kStamp < d.size()) {
    size_t size = 0;
    if (take_record(d, pos, &last_us, &log, &size)) {
      pos += size;
      continue;
    }
    // Resynchronise on the next position where a frame that reads follows a time near the last one.
    // Should none follow (the log jumps in time right after the damage), the next frame sets the time.
    auto candidate = [&](size_t q, bool any_time) {
      return parse_frame(d.subspan(q + kStamp)).status == ParseStatus::kOk &&
             (any_time || near_in_time(read_stamp(d, q), last_us));
    };
    size_t next = pos + 1;
    while (next + kStamp < d.size() && !candidate(next, false)) ++next;
    if (next + kStamp >= d.size() && !reanchored) {
      reanchored = true;
      for (next = pos + 1; next + kStamp < d.size() && !candidate(next, true);) ++next;
      if (next + kStamp < d.size()) last_us = read_stamp(d, next);
    }
    log.stats.skipped_bytes += static_cast<int64_t>(next - pos);
    pos = next;
  }
  log.stats.skipped_bytes += static_cast<int64_t>(d.size() - std::min(pos, d.size()));
  return log;
}

Result<Log> read_tlog(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::error(path + ": cannot open MAVLink telemetry log");
  const std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) return Status::error(path + ": read error");
  Log log = parse_tlog(bytes);
  if (log.stats.frames == 0)
    return Status::error(path + ": no MAVLink frame found (not a .tlog: each frame after an 8-byte time)");
  return log;
}

}  // namespace skystitch::mavlink
