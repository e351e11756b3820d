// The keyframes' pictures (JPEG) and features (issue 15). Matching a loop, refining a tie, the dense
// heights, the composition and the live preview's redraws read them again long after their keyframe
// came, so a map that grows keeps them all; held in memory, they grew the process with the map
// (about 200 KB a keyframe at 640 x 512). The store keeps them in memory up to a bound and writes the
// least recently used beyond it to a spill directory, once (they never change), reading them back
// when they are wanted: its memory stays within the bound however long the flight.
#pragma once

#include <cstdint>
#include <list>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "skystitch/feature/feature_set.h"
#include "skystitch/util/status.h"

namespace skystitch {

struct KeyframeData {
  std::vector<uint8_t> jpeg;  // the undistorted picture, BGR, JPEG-compressed
  FeatureSet features;
  int64_t bytes() const;  // memory held (B)
};

struct KeyframeStoreOptions {
  int64_t max_memory_bytes = 0;  // kept in memory at most (0: no bound, nothing spilled)
  std::string spill_dir;         // where spilled keyframes go (created on first spill); a bound needs one
};

struct KeyframeStoreStats {
  int64_t keyframes = 0;
  int64_t bytes = 0;           // of all of them, in memory or not
  int64_t resident_bytes = 0;  // in memory now
  int64_t peak_resident_bytes = 0;
  int64_t spilled = 0;   // keyframes written to the spill directory
  int64_t reloaded = 0;  // reads of a spilled keyframe back
};

// Thread-safe: get() may run on many threads at once (the dense heights), add() on one.
class KeyframeStore {
 public:
  explicit KeyframeStore(KeyframeStoreOptions options = {});
  ~KeyframeStore();  // removes the spill files it wrote
  KeyframeStore(const KeyframeStore&) = delete;
  KeyframeStore& operator=(const KeyframeStore&) = delete;

  // Appends the next keyframe's data (its index: size() before the call). An error where the bound
  // needs a spill that cannot be written (no spill directory, disk full); the data is kept then.
  Status add(KeyframeData data);
  // Keyframe k's data, read back from the spill directory when it was spilled (then kept as the
  // most recently used; keep false: read for this once, as a pass over all of them does, leaving the
  // store's keyframes as they were); an error for an index out of range or a missing or damaged
  // spill file. What it returns stays valid while held, even if the store spills it meanwhile.
  Result<std::shared_ptr<const KeyframeData>> get(size_t k, bool keep = true) const;
  KeyframeStoreStats stats() const;
  // Spills keyframes until at most `bytes` stay in memory (0: all of them), as when they are no longer
  // wanted and their memory is for something else; nothing without a spill directory.
  Status trim(int64_t bytes) const;
  // A new bound (as the memory beside the store changes), spilling down to it now.
  Status set_max_memory(int64_t bytes);

 private:
  struct Entry {
    std::shared_ptr<const KeyframeData> data;  // null while spilled
    int64_t bytes = 0;
    bool on_disk = false;
    std::list<size_t>::iterator lru;  // in lru_ while resident
  };
  std::string spill_path(size_t k) const;
  Status write_spill(size_t k, const KeyframeData& data) const;
  Result<std::shared_ptr<const KeyframeData>> read_spill(size_t k) const;
  // Spills the least recently used until within the bound (never the most recent one).
  Status make_room() const { return spill_down_to(options_.max_memory_bytes, 1); }
  Status spill_down_to(int64_t bytes, size_t keep) const;

  KeyframeStoreOptions options_;
  mutable std::mutex mutex_;
  mutable std::vector<Entry> entries_;
  mutable std::list<size_t> lru_;  // resident keyframes, most recently used first
  mutable KeyframeStoreStats stats_;
};

}  // namespace skystitch
