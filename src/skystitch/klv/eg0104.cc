#include "skystitch/klv/eg0104.h"

#include <cmath>
#include <cstring>

namespace skystitch::klv {

const Key kEg0104SetKey = {0x06, 0x0E, 0x2B, 0x34, 0x02, 0x01, 0x01, 0x01,
                           0x0E, 0x01, 0x01, 0x02, 0x01, 0x01, 0x00, 0x00};

namespace {

// An RP 210 element key: the registry version byte and the eight bytes that name the element.
struct Element {
  uint8_t version;
  std::array<uint8_t, 8> name;
  std::optional<double> Eg0104::*field;  // numeric items; nullptr for the others
};

Key key_of(const Element& e) {
  Key k = {0x06, 0x0E, 0x2B, 0x34, 0x01, 0x01, 0x01, e.version};
  std::memcpy(k.data() + 8, e.name.data(), 8);
  return k;
}

constexpr std::array<uint8_t, 8> kTimeStamp = {0x07, 0x02, 0x01, 0x01, 0x01, 0x05, 0x00, 0x00};
constexpr std::array<uint8_t, 8> kEpisode = {0x01, 0x05, 0x05, 0x00, 0x00, 0x00, 0x00, 0x00};
constexpr std::array<uint8_t, 8> kDesignation = {0x01, 0x01, 0x20, 0x01, 0x00, 0x00, 0x00, 0x00};
// Corner latitudes 1-4 end 07..0A 01 00, longitudes 0B..0E 01 00.
constexpr uint8_t kCornerVersion = 0x03;

const Element kElements[] = {
    {0x07, {0x07, 0x01, 0x10, 0x01, 0x06, 0x00, 0x00, 0x00}, &Eg0104::platform_heading_deg},
    {0x07, {0x07, 0x01, 0x10, 0x01, 0x05, 0x00, 0x00, 0x00}, &Eg0104::platform_pitch_deg},
    {0x07, {0x07, 0x01, 0x10, 0x01, 0x04, 0x00, 0x00, 0x00}, &Eg0104::platform_roll_deg},
    {0x03, {0x07, 0x01, 0x02, 0x01, 0x02, 0x04, 0x02, 0x00}, &Eg0104::sensor_latitude_deg},
    {0x03, {0x07, 0x01, 0x02, 0x01, 0x02, 0x06, 0x02, 0x00}, &Eg0104::sensor_longitude_deg},
    {0x01, {0x07, 0x01, 0x02, 0x01, 0x02, 0x02, 0x00, 0x00}, &Eg0104::sensor_altitude_m},
    {0x02, {0x04, 0x20, 0x02, 0x01, 0x01, 0x08, 0x00, 0x00}, &Eg0104::hfov_deg},
    {0x07, {0x04, 0x20, 0x02, 0x01, 0x01, 0x0A, 0x01, 0x00}, &Eg0104::vfov_deg},
    {0x01, {0x07, 0x01, 0x08, 0x01, 0x01, 0x00, 0x00, 0x00}, &Eg0104::slant_range_m},
    {0x01, {0x07, 0x01, 0x10, 0x01, 0x01, 0x00, 0x00, 0x00}, &Eg0104::sensor_roll_deg},
    {0x01, {0x07, 0x01, 0x10, 0x01, 0x02, 0x00, 0x00, 0x00}, &Eg0104::angle_to_north_deg},
    {0x01, {0x07, 0x01, 0x10, 0x01, 0x03, 0x00, 0x00, 0x00}, &Eg0104::obliquity_deg},
    {0x01, {0x07, 0x01, 0x02, 0x01, 0x03, 0x02, 0x00, 0x00}, &Eg0104::frame_center_latitude_deg},
    {0x01, {0x07, 0x01, 0x02, 0x01, 0x03, 0x04, 0x00, 0x00}, &Eg0104::frame_center_longitude_deg},
    {0x0A, {0x07, 0x01, 0x02, 0x01, 0x03, 0x16, 0x00, 0x00}, &Eg0104::frame_center_elevation_m},
};

// A big-endian IEEE float or double.
std::optional<double> read_ieee(std::span<const uint8_t> v) {
  if (v.size() == 8) {
    const uint64_t bits = read_uint(v);
    double d;
    std::memcpy(&d, &bits, 8);
    return std::isfinite(d) ? std::optional<double>(d) : std::nullopt;
  }
  if (v.size() == 4) {
    const uint32_t bits = static_cast<uint32_t>(read_uint(v));
    float f;
    std::memcpy(&f, &bits, 4);
    return std::isfinite(f) ? std::optional<double>(f) : std::nullopt;
  }
  return std::nullopt;
}

bool name_is(const Key& key, const std::array<uint8_t, 8>& name) {
  return key[0] == 0x06 && key[1] == 0x0E && key[2] == 0x2B && key[3] == 0x34 &&
         std::memcmp(key.data() + 8, name.data(), 8) == 0;
}

// Corner k (0..7: lat1, lon1, lat2, ...) of a corner key, or -1.
int corner_index(const Key& key) {
  const uint8_t last[] = {0x07, 0x01, 0x02, 0x01, 0x03};
  if (std::memcmp(key.data() + 8, last, 5) != 0 || key[14] != 0x01 || key[15] != 0x00) return -1;
  if (key[13] >= 0x07 && key[13] <= 0x0A) return 2 * (key[13] - 0x07);
  if (key[13] >= 0x0B && key[13] <= 0x0E) return 2 * (key[13] - 0x0B) + 1;
  return -1;
}

void decode_item(const Key& key, std::span<const uint8_t> v, Eg0104* out) {
  if (name_is(key, kTimeStamp)) {
    if (v.size() == 8) out->time_us = read_uint(v);
    else ++out->bad_items;
    return;
  }
  if (name_is(key, kEpisode)) return void(out->episode = std::string(v.begin(), v.end()));
  if (name_is(key, kDesignation)) return void(out->platform_designation = std::string(v.begin(), v.end()));
  for (const Element& e : kElements) {
    if (!name_is(key, e.name)) continue;
    const std::optional<double> d = read_ieee(v);
    if (d) out->*e.field = d;
    else ++out->bad_items;
    return;
  }
  if (const int k = corner_index(key); k >= 0) {
    const std::optional<double> d = read_ieee(v);
    if (!d) return void(++out->bad_items);
    if (!out->corners_deg) {
      out->corners_deg = std::array<double, 8>{};
      out->corners_deg->fill(std::nan(""));
    }
    (*out->corners_deg)[static_cast<size_t>(k)] = *d;
    return;
  }
  ++out->unknown_items;
}

void append_item(const Key& key, std::span<const uint8_t> value, std::vector<uint8_t>* out) {
  out->insert(out->end(), key.begin(), key.end());
  append_ber_length(value.size(), out);
  out->insert(out->end(), value.begin(), value.end());
}

void append_double(const Key& key, double d, std::vector<uint8_t>* out) {
  uint64_t bits;
  std::memcpy(&bits, &d, 8);
  std::vector<uint8_t> v;
  append_uint(bits, 8, &v);
  append_item(key, v, out);
}

}  // namespace

bool same_key(const Key& a, const Key& b) {
  for (size_t i = 0; i < a.size(); ++i)
    if (i != 7 && a[i] != b[i]) return false;
  return true;
}

Result<Eg0104> decode_eg0104(std::span<const uint8_t> packet) {
  if (packet.size() < 17) return Status::error("EG 0104: packet of " + std::to_string(packet.size()) + " bytes is too short");
  Key key;
  std::memcpy(key.data(), packet.data(), 16);
  if (!same_key(key, kEg0104SetKey)) return Status::error("EG 0104: not this packet's key");
  size_t pos = 16, length = 0;
  if (!read_ber_length(packet, &pos, &length) || length > packet.size() - pos)
    return Status::error("EG 0104: length runs past the packet");
  const std::span<const uint8_t> value = packet.subspan(pos, length);
  std::string error;
  const std::vector<Packet> items = split_packets(value, &error);
  if (!error.empty()) return Status::error("EG 0104: " + error);
  Eg0104 out;
  for (const Packet& it : items) decode_item(it.key, value.subspan(it.value_offset, it.length), &out);
  return out;
}

std::vector<uint8_t> encode_eg0104(const Eg0104& v) {
  std::vector<uint8_t> items;
  if (v.time_us) {
    std::vector<uint8_t> t;
    append_uint(*v.time_us, 8, &t);
    append_item(key_of({0x03, kTimeStamp, nullptr}), t, &items);
  }
  for (const Element& e : kElements)
    if (const std::optional<double>& d = v.*e.field) append_double(key_of(e), *d, &items);
  if (v.corners_deg) {
    for (int k = 0; k < 8; ++k) {
      const uint8_t code = static_cast<uint8_t>(k % 2 == 0 ? 0x07 + k / 2 : 0x0B + k / 2);
      append_double(key_of({kCornerVersion, {0x07, 0x01, 0x02, 0x01, 0x03, code, 0x01, 0x00}, nullptr}),
                    (*v.corners_deg)[static_cast<size_t>(k)], &items);
    }
  }
  std::vector<uint8_t> out(kEg0104SetKey.begin(), kEg0104SetKey.end());
  append_ber_length(items.size(), &out);
  out.insert(out.end(), items.begin(), items.end());
  return out;
}

}  // namespace skystitch::klv
