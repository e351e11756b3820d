#include "skystitch/klv/klv.h"

#include <algorithm>

namespace skystitch::klv {

void append_ber_length(size_t length, std::vector<uint8_t>* out) {
  if (length < 128) {
    out->push_back(static_cast<uint8_t>(length));
    return;
  }
  int bytes = 0;
  for (size_t v = length; v > 0; v >>= 8) ++bytes;
  out->push_back(static_cast<uint8_t>(0x80 | bytes));
  for (int k = bytes - 1; k >= 0; --k) out->push_back(static_cast<uint8_t>(length >> (8 * k)));
}

void append_ber_oid(uint64_t tag, std::vector<uint8_t>* out) {
  uint8_t groups[10];
  int n = 0;
  do {
    groups[n++] = static_cast<uint8_t>(tag & 0x7F);
    tag >>= 7;
  } while (tag > 0);
  for (int k = n - 1; k >= 0; --k) out->push_back(static_cast<uint8_t>(groups[k] | (k > 0 ? 0x80 : 0)));
}

bool read_ber_length(std::span<const uint8_t> data, size_t* pos, size_t* length) {
  if (*pos >= data.size()) return false;
  const uint8_t first = data[(*pos)++];
  if (first < 0x80) {
    *length = first;
    return true;
  }
  const int bytes = first & 0x7F;
  if (bytes == 0 || bytes > 8 || *pos + bytes > data.size()) return false;
  uint64_t v = 0;
  for (int k = 0; k < bytes; ++k) v = (v << 8) | data[(*pos)++];
  *length = static_cast<size_t>(v);
  return true;
}

bool read_ber_oid(std::span<const uint8_t> data, size_t* pos, uint64_t* tag) {
  uint64_t v = 0;
  for (int k = 0; k < 9; ++k) {
    if (*pos >= data.size()) return false;
    const uint8_t b = data[(*pos)++];
    v = (v << 7) | (b & 0x7F);
    if ((b & 0x80) == 0) {
      *tag = v;
      return true;
    }
  }
  return false;
}

std::vector<Packet> split_packets(std::span<const uint8_t> data, std::string* error) {
  std::vector<Packet> out;
  size_t pos = 0;
  while (pos < data.size()) {
    Packet p;
    p.offset = pos;
    if (data.size() - pos < 17) {
      if (error) *error = "truncated key at byte " + std::to_string(pos);
      break;
    }
    std::copy_n(data.begin() + static_cast<std::ptrdiff_t>(pos), 16, p.key.begin());
    pos += 16;
    size_t length = 0;
    if (!read_ber_length(data, &pos, &length) || length > data.size() - pos) {
      if (error) *error = "truncated packet at byte " + std::to_string(p.offset);
      break;
    }
    p.value_offset = pos;
    p.length = length;
    pos += length;
    out.push_back(p);
  }
  return out;
}

Result<std::vector<Item>> parse_local_set(std::span<const uint8_t> value) {
  std::vector<Item> items;
  size_t pos = 0;
  while (pos < value.size()) {
    Item it;
    it.offset = pos;
    if (!read_ber_oid(value, &pos, &it.tag)) return Status::error("local set: truncated tag at byte " + std::to_string(it.offset));
    size_t length = 0;
    if (!read_ber_length(value, &pos, &length) || length > value.size() - pos)
      return Status::error("local set: tag " + std::to_string(it.tag) + " at byte " + std::to_string(it.offset) +
                           " runs past the end of the set");
    it.value_offset = pos;
    it.length = length;
    pos += length;
    items.push_back(it);
  }
  return items;
}

Result<LocalSetPacket> open_local_set(std::span<const uint8_t> packet, const Key& key, const std::string& name) {
  if (packet.size() < 17) return Status::error(name + ": packet of " + std::to_string(packet.size()) + " bytes is too short");
  if (!std::equal(key.begin(), key.end(), packet.begin())) return Status::error(name + ": not this packet's key");
  size_t pos = 16, length = 0;
  if (!read_ber_length(packet, &pos, &length) || length > packet.size() - pos)
    return Status::error(name + ": length runs past the packet");
  LocalSetPacket out;
  out.value_offset = pos;
  out.value = packet.subspan(pos, length);
  auto items = parse_local_set(out.value);
  if (!items.ok()) return Status::error(name + ": " + items.status().message());
  out.items = std::move(*items);
  return out;
}

uint64_t read_uint(std::span<const uint8_t> bytes) {
  uint64_t v = 0;
  for (uint8_t b : bytes.first(std::min<size_t>(bytes.size(), 8))) v = (v << 8) | b;
  return v;
}

int64_t read_int(std::span<const uint8_t> bytes) {
  const size_t n = std::min<size_t>(bytes.size(), 8);
  if (n == 0) return 0;
  uint64_t v = read_uint(bytes);
  if (n < 8 && (bytes[0] & 0x80)) v |= ~uint64_t{0} << (8 * n);  // sign-extend
  return static_cast<int64_t>(v);
}

void append_uint(uint64_t value, int bytes, std::vector<uint8_t>* out) {
  for (int k = bytes - 1; k >= 0; --k) out->push_back(static_cast<uint8_t>(value >> (8 * k)));
}

}  // namespace skystitch::klv
