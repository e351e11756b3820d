// FNV-1a, 32 bits: the checksum of the project's own binary forms (feature wire form, spill files).
#pragma once

#include <cstddef>
#include <cstdint>

namespace skystitch {

inline uint32_t fnv1a(const uint8_t* data, size_t size, uint32_t h = 2166136261u) {
  for (size_t i = 0; i < size; ++i) {
    h ^= data[i];
    h *= 16777619u;
  }
  return h;
}

}  // namespace skystitch
