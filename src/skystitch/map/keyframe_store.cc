#include "skystitch/map/keyframe_store.h"

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "skystitch/util/checksum.h"

namespace skystitch {

namespace fs = std::filesystem;

namespace {

// A spilled keyframe (little-endian): "SKKF" | u32 version | u32 jpeg bytes | u32 feature bytes
// | the JPEG | the features' wire form (feature_set.h) | u32 FNV-1a of every byte before it.
constexpr char kMagic[4] = {'S', 'K', 'K', 'F'};
constexpr uint32_t kVersion = 1;
constexpr size_t kHeaderBytes = 16;

void put_u32(std::vector<uint8_t>* out, uint32_t v) {
  for (int b = 0; b < 4; ++b) out->push_back(static_cast<uint8_t>(v >> (8 * b)));
}

uint32_t get_u32(const uint8_t* p) {
  return static_cast<uint32_t>(p[0]) | static_cast<uint32_t>(p[1]) << 8 | static_cast<uint32_t>(p[2]) << 16 |
         static_cast<uint32_t>(p[3]) << 24;
}

}  // namespace

int64_t KeyframeData::bytes() const {
  return static_cast<int64_t>(jpeg.capacity() + features.keypoints.capacity() * sizeof(Keypoint) +
                              features.descriptors.total() * features.descriptors.elemSize() + sizeof(*this));
}

KeyframeStore::KeyframeStore(KeyframeStoreOptions options) : options_(std::move(options)) {}

KeyframeStore::~KeyframeStore() {
  std::error_code ec;
  for (size_t k = 0; k < entries_.size(); ++k)
    if (entries_[k].on_disk) fs::remove(spill_path(k), ec);
}

std::string KeyframeStore::spill_path(size_t k) const {
  return (fs::path(options_.spill_dir) / ("keyframe_" + std::to_string(k) + ".bin")).string();
}

Status KeyframeStore::add(KeyframeData data) {
  const std::lock_guard<std::mutex> lock(mutex_);
  Entry e;
  e.bytes = data.bytes();
  e.data = std::make_shared<const KeyframeData>(std::move(data));
  const size_t k = entries_.size();
  lru_.push_front(k);
  e.lru = lru_.begin();
  entries_.push_back(std::move(e));
  ++stats_.keyframes;
  stats_.bytes += entries_[k].bytes;
  stats_.resident_bytes += entries_[k].bytes;
  Status s = make_room();
  stats_.peak_resident_bytes = std::max(stats_.peak_resident_bytes, stats_.resident_bytes);
  return s;
}

Result<std::shared_ptr<const KeyframeData>> KeyframeStore::get(size_t k, bool keep) const {
  std::unique_lock<std::mutex> lock(mutex_);
  if (k >= entries_.size()) return Status::error("map: no keyframe " + std::to_string(k) + " in the store");
  Entry& e = entries_[k];
  if (e.data) {
    if (keep) lru_.splice(lru_.begin(), lru_, e.lru);  // to the front: the most recently used
    return e.data;
  }
  ++stats_.reloaded;
  if (!keep) {
    lock.unlock();  // a spill file is written once, before its entry lets go of the data
    return read_spill(k);
  }
  auto read = read_spill(k);
  if (!read) return read.status();
  e.data = read.value();
  lru_.push_front(k);
  e.lru = lru_.begin();
  stats_.resident_bytes += e.bytes;
  Status s = make_room();
  stats_.peak_resident_bytes = std::max(stats_.peak_resident_bytes, stats_.resident_bytes);
  if (!s) return s;
  return e.data;
}

KeyframeStoreStats KeyframeStore::stats() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return stats_;
}

Status KeyframeStore::trim(int64_t bytes) const {
  const std::lock_guard<std::mutex> lock(mutex_);
  if (options_.spill_dir.empty()) return Status();
  return spill_down_to(std::max<int64_t>(0, bytes), 0);
}

Status KeyframeStore::set_max_memory(int64_t bytes) {
  const std::lock_guard<std::mutex> lock(mutex_);
  options_.max_memory_bytes = std::max<int64_t>(0, bytes);
  return make_room();
}

Status KeyframeStore::spill_down_to(int64_t bytes, size_t keep) const {
  if (options_.max_memory_bytes <= 0 && keep > 0) return Status();  // no bound
  while (stats_.resident_bytes > bytes && lru_.size() > keep) {
    const size_t k = lru_.back();
    Entry& e = entries_[k];
    if (!e.on_disk) {
      if (Status s = write_spill(k, *e.data); !s) return s;
      e.on_disk = true;
      ++stats_.spilled;
    }
    lru_.pop_back();
    e.data.reset();
    stats_.resident_bytes -= e.bytes;
  }
  return Status();
}

Status KeyframeStore::write_spill(size_t k, const KeyframeData& data) const {
  if (options_.spill_dir.empty())
    return Status::error("map: the keyframes outgrew their memory bound (" +
                         std::to_string(options_.max_memory_bytes >> 20) +
                         " MiB) and have no spill directory");
  std::error_code ec;
  fs::create_directories(options_.spill_dir, ec);
  const std::vector<uint8_t> features = serialize_features(data.features);
  std::vector<uint8_t> head(kMagic, kMagic + 4);
  put_u32(&head, kVersion);
  put_u32(&head, static_cast<uint32_t>(data.jpeg.size()));
  put_u32(&head, static_cast<uint32_t>(features.size()));
  uint32_t sum = fnv1a(head.data(), head.size());
  sum = fnv1a(data.jpeg.data(), data.jpeg.size(), sum);
  sum = fnv1a(features.data(), features.size(), sum);
  std::vector<uint8_t> tail;
  put_u32(&tail, sum);
  const std::string path = spill_path(k);
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  const std::vector<uint8_t>* parts[] = {&head, &data.jpeg, &features, &tail};
  for (const std::vector<uint8_t>* part : parts)
    out.write(reinterpret_cast<const char*>(part->data()), static_cast<std::streamsize>(part->size()));
  out.close();
  if (!out) return Status::error("map: cannot spill a keyframe to " + path + " (disk full or not writable)");
  return Status();
}

Result<std::shared_ptr<const KeyframeData>> KeyframeStore::read_spill(size_t k) const {
  const std::string path = spill_path(k);
  const Status damaged = Status::error("map: spilled keyframe " + path + " is missing or damaged");
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  const std::streamoff size = in ? static_cast<std::streamoff>(in.tellg()) : -1;
  if (size < static_cast<std::streamoff>(kHeaderBytes + 4)) return damaged;
  std::vector<uint8_t> bytes(static_cast<size_t>(size));
  in.seekg(0);
  in.read(reinterpret_cast<char*>(bytes.data()), size);
  if (!in || std::memcmp(bytes.data(), kMagic, 4) != 0 || get_u32(bytes.data() + 4) != kVersion)
    return damaged;
  const uint64_t jpeg = get_u32(bytes.data() + 8), features = get_u32(bytes.data() + 12);
  if (kHeaderBytes + jpeg + features + 4 != bytes.size() ||
      fnv1a(bytes.data(), bytes.size() - 4) != get_u32(bytes.data() + bytes.size() - 4))
    return damaged;
  auto data = std::make_shared<KeyframeData>();
  const uint8_t* p = bytes.data() + kHeaderBytes;
  data->jpeg.assign(p, p + jpeg);
  auto f = deserialize_features(p + jpeg, features);
  if (!f) return Status::error("map: spilled keyframe " + path + ": " + f.status().message());
  data->features = std::move(f.value());
  return std::shared_ptr<const KeyframeData>(std::move(data));
}

}  // namespace skystitch
