// Helpers shared by the test suites (not installed).
#pragma once

#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

namespace skystitch::testing {

// A fresh directory under the system temp dir, removed with everything in it on destruction
// (kept, and its path printed, when SKYSTITCH_KEEP_TEST_DIRS is set: to read a failed run's logs).
class TempDir {
 public:
  explicit TempDir(const std::string& tag = "test") {
    static std::atomic<int> counter{0};
    path_ = std::filesystem::temp_directory_path() /
            ("skystitch_" + tag + "_" + std::to_string(::getpid()) + "_" + std::to_string(counter++));
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TempDir() {
    if (const char* keep = std::getenv("SKYSTITCH_KEEP_TEST_DIRS"); keep != nullptr && *keep != 0) {
      std::fprintf(stderr, "kept %s\n", path_.string().c_str());
      return;
    }
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;

  const std::filesystem::path& path() const { return path_; }
  std::string file(const std::string& name) const { return (path_ / name).string(); }
  // Writes `text` to a file in the directory and returns its path.
  std::string write(const std::string& name, const std::string& text) const {
    const std::string p = file(name);
    std::ofstream(p, std::ios::binary) << text;
    return p;
  }

 private:
  std::filesystem::path path_;
};

// The bundled data directory of the source tree.
inline std::string source_data_dir() { return std::string(SKYSTITCH_SOURCE_DIR) + "/data"; }

// The shared test data beside the checkout (../shared/data), or $SKYSTITCH_SHARED_DATA. Tests that
// need it skip with a message naming the path when it is absent.
inline std::string shared_data_dir() {
  if (const char* env = std::getenv("SKYSTITCH_SHARED_DATA"); env != nullptr && *env != 0) return env;
  return std::string(SKYSTITCH_SOURCE_DIR) + "/../shared/data";
}

}  // namespace skystitch::testing
