// This process's memory, from /proc/self/status (Linux): resident and peak resident (MB; 0 where
// unknown).
#pragma once

#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <string>

#include <malloc.h>

namespace skystitch {

inline double proc_status_mb(const char* field) {
  std::ifstream in("/proc/self/status");
  std::string line;
  const std::string key = std::string(field) + ":";
  while (std::getline(in, line))
    if (line.rfind(key, 0) == 0) return std::atof(line.c_str() + key.size()) / 1024.0;  // kB
  return 0.0;
}

inline double resident_mb() { return proc_status_mb("VmRSS"); }
inline int64_t resident_bytes() { return static_cast<int64_t>(resident_mb() * 1048576.0); }
inline double peak_resident_mb() { return proc_status_mb("VmHWM"); }

// Starts peak_resident_mb() over from the resident memory now (Linux 4.0 and later; elsewhere
// nothing), so that one phase's peak can be read.
inline void reset_peak_resident() { std::ofstream("/proc/self/clear_refs") << "5"; }

// Hands the heap's free memory back to the system (glibc), so that the resident memory after a
// phase shows what the next one holds rather than what the last one freed.
inline void return_free_memory() { malloc_trim(0); }

}  // namespace skystitch
