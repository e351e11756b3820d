// KLV (SMPTE ST 336) as MISB uses it: 16-byte universal keys, BER lengths, and local sets of
// BER-OID tags with BER lengths (MISB ST 0107). Decoding never reads past its input: a truncated or
// damaged packet is an error with a reason, never an out-of-bounds read.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "skystitch/util/status.h"

namespace skystitch::klv {

using Key = std::array<uint8_t, 16>;

// Appends the BER length of `length` (short form under 128, else 0x80 | n followed by n bytes).
void append_ber_length(size_t length, std::vector<uint8_t>* out);
// Appends a BER-OID tag (7 bits per byte, high bit set on all but the last).
void append_ber_oid(uint64_t tag, std::vector<uint8_t>* out);

// Reads a BER length at data[*pos]; advances *pos. False on truncation or a length over 8 bytes.
bool read_ber_length(std::span<const uint8_t> data, size_t* pos, size_t* length);
// Reads a BER-OID tag at data[*pos]; advances *pos. False on truncation or more than 9 bytes.
bool read_ber_oid(std::span<const uint8_t> data, size_t* pos, uint64_t* tag);

// One key-length-value unit: where its value lies in the input.
struct Packet {
  Key key{};
  size_t offset = 0;        // of the key in the input
  size_t value_offset = 0;  // of the value
  size_t length = 0;        // of the value
  size_t size() const { return value_offset - offset + length; }
};

// Splits a byte stream (for example one PES payload of a KLV data stream) into packets with
// 16-byte keys. A truncated last packet is reported through `error` and not returned.
std::vector<Packet> split_packets(std::span<const uint8_t> data, std::string* error = nullptr);

// The items of a local set value: tag and the span of its value.
struct Item {
  uint64_t tag = 0;
  size_t offset = 0;        // of the tag in the set's value
  size_t value_offset = 0;  // of the item's value in the set's value
  size_t length = 0;
};
Result<std::vector<Item>> parse_local_set(std::span<const uint8_t> value);

// One whole packet (key through value) that must carry `key` and hold a local set: where its value
// starts in the packet, the value, and its items. Errors start with `name`.
struct LocalSetPacket {
  size_t value_offset = 0;
  std::span<const uint8_t> value;
  std::vector<Item> items;
};
Result<LocalSetPacket> open_local_set(std::span<const uint8_t> packet, const Key& key, const std::string& name);

// Big-endian unsigned and two's-complement integers of 1-8 bytes.
uint64_t read_uint(std::span<const uint8_t> bytes);
int64_t read_int(std::span<const uint8_t> bytes);
void append_uint(uint64_t value, int bytes, std::vector<uint8_t>* out);

}  // namespace skystitch::klv
