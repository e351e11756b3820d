// This process's memory, from /proc/self/status (Linux): resident and peak resident (MB; 0 where
// unknown).
#pragma once

#include <cstdlib>
#include <fstream>
#include <string>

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
inline double peak_resident_mb() { return proc_status_mb("VmHWM"); }

}  // namespace skystitch
