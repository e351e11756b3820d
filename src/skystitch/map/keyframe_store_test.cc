#include "skystitch/map/keyframe_store.h"

#include <filesystem>
#include <fstream>
#include <random>

#include <gtest/gtest.h>

#include "skystitch/util/testing.h"

namespace skystitch {
namespace {

namespace fs = std::filesystem;

// Keyframe k's data: `jpeg_bytes` bytes that say which keyframe they are (not a real JPEG: the store
// keeps bytes) and 200 features with descriptors drawn from k.
KeyframeData data_of(int k, size_t jpeg_bytes = 20000) {
  KeyframeData d;
  std::mt19937 rng(static_cast<uint32_t>(k));
  d.jpeg.resize(jpeg_bytes);
  for (uint8_t& b : d.jpeg) b = static_cast<uint8_t>(rng());
  d.features.image_width = 640;
  d.features.image_height = 512;
  d.features.detect_scale = 2.0f;
  d.features.descriptors = cv::Mat(200, 32, CV_8U);
  for (int i = 0; i < 200; ++i) {
    Keypoint p;
    p.x = static_cast<float>(rng() % 64000) / 100.0f;
    p.y = static_cast<float>(rng() % 51200) / 100.0f;
    p.size = 31.0f;
    p.response = static_cast<float>(k + i);
    d.features.keypoints.push_back(p);
    for (int c = 0; c < 32; ++c) d.features.descriptors.at<uint8_t>(i, c) = static_cast<uint8_t>(rng());
  }
  return d;
}

void expect_same(const KeyframeData& a, const KeyframeData& b) {
  ASSERT_EQ(a.jpeg, b.jpeg);
  ASSERT_EQ(a.features.size(), b.features.size());
  EXPECT_EQ(a.features.detect_scale, b.features.detect_scale);
  for (size_t i = 0; i < a.features.size(); ++i) {
    EXPECT_EQ(a.features.keypoints[i].x, b.features.keypoints[i].x);
    EXPECT_EQ(a.features.keypoints[i].y, b.features.keypoints[i].y);
  }
  EXPECT_EQ(cv::norm(a.features.descriptors, b.features.descriptors, cv::NORM_L1), 0.0);
}

TEST(KeyframeStore, KeepsWithinItsBoundAndReadsSpilledKeyframesBackWhole) {
  const testing::TempDir dir("keyframes");
  const int64_t one = data_of(0).bytes();
  KeyframeStoreOptions o;
  o.max_memory_bytes = 5 * one;
  o.spill_dir = dir.file("spill");
  KeyframeStore store(o);
  for (int k = 0; k < 60; ++k) {
    ASSERT_TRUE(store.add(data_of(k)).ok());
    ASSERT_LE(store.stats().resident_bytes, o.max_memory_bytes);
  }
  EXPECT_EQ(store.stats().spilled, 55);  // each once
  EXPECT_EQ(store.stats().bytes, 60 * one);
  // Every one comes back as it went in, the oldest from disk; the bound holds throughout.
  for (int k = 59; k >= 0; --k) {
    auto got = store.get(static_cast<size_t>(k));
    ASSERT_TRUE(got.ok()) << got.status().message();
    expect_same(*got.value(), data_of(k));
    ASSERT_LE(store.stats().resident_bytes, o.max_memory_bytes);
  }
  EXPECT_EQ(store.stats().reloaded, 55);
  // 55-59 made room for the older ones; each written once: a keyframe spilled again is not rewritten.
  EXPECT_EQ(store.stats().spilled, 60);
  EXPECT_LE(store.stats().peak_resident_bytes, o.max_memory_bytes);
  // A pass that does not keep (the composition's) leaves the resident keyframes (0-4 now) as they were.
  for (size_t k = 0; k < 60; ++k) ASSERT_TRUE(store.get(k, false).ok());
  const int64_t reloaded = store.stats().reloaded;
  for (size_t k = 0; k < 5; ++k) ASSERT_TRUE(store.get(k).ok());
  EXPECT_EQ(store.stats().reloaded, reloaded);
  EXPECT_FALSE(store.get(60).ok());
  // A lower bound (the rest of the process grew) spills down to it at once.
  ASSERT_TRUE(store.set_max_memory(2 * one).ok());
  EXPECT_LE(store.stats().resident_bytes, 2 * one);
  expect_same(*store.get(0).value(), data_of(0));
}

TEST(KeyframeStore, ADamagedOrMissingSpillFileIsAnErrorNotGarbage) {
  const testing::TempDir dir("keyframes");
  KeyframeStoreOptions o;
  o.max_memory_bytes = 1;  // all but the newest spilled
  o.spill_dir = dir.file("spill");
  KeyframeStore store(o);
  for (int k = 0; k < 4; ++k) ASSERT_TRUE(store.add(data_of(k)).ok());
  const fs::path spill(o.spill_dir);
  {
    std::fstream f(spill / "keyframe_0.bin", std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(5000);
    f.put('\x5a');
  }
  fs::resize_file(spill / "keyframe_1.bin", fs::file_size(spill / "keyframe_1.bin") - 100);
  fs::remove(spill / "keyframe_2.bin");
  for (size_t k = 0; k < 3; ++k) {
    auto got = store.get(k);
    ASSERT_FALSE(got.ok()) << k;
    EXPECT_NE(got.status().message().find("missing or damaged"), std::string::npos) << got.status().message();
  }
  EXPECT_TRUE(store.get(3).ok());
  // Trimmed to nothing, the newest is spilled too.
  ASSERT_TRUE(store.trim(0).ok());
  EXPECT_TRUE(fs::exists(spill / "keyframe_3.bin"));
}

TEST(KeyframeStore, WithoutASpillDirectoryABoundIsAnErrorAndNothingIsLost) {
  KeyframeStoreOptions o;
  o.max_memory_bytes = 1;
  KeyframeStore store(o);
  ASSERT_TRUE(store.add(data_of(0)).ok());  // the newest always stays
  const Status s = store.add(data_of(1));
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("no spill directory"), std::string::npos) << s.message();
  for (int k = 0; k < 2; ++k) {
    auto got = store.get(static_cast<size_t>(k));
    ASSERT_TRUE(got.ok());
    expect_same(*got.value(), data_of(k));
  }
}

TEST(KeyframeStore, RemovesItsSpillFilesWhenDestroyed) {
  const testing::TempDir dir("keyframes");
  KeyframeStoreOptions o;
  o.max_memory_bytes = 1;
  o.spill_dir = dir.file("spill");
  {
    KeyframeStore store(o);
    for (int k = 0; k < 3; ++k) ASSERT_TRUE(store.add(data_of(k)).ok());
    ASSERT_TRUE(store.trim(0).ok());
    EXPECT_EQ(std::distance(fs::directory_iterator(o.spill_dir), fs::directory_iterator()), 3);
  }
  EXPECT_EQ(std::distance(fs::directory_iterator(o.spill_dir), fs::directory_iterator()), 0);
}

}  // namespace
}  // namespace skystitch
