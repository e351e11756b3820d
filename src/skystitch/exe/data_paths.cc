#include "skystitch/exe/data_paths.h"

#include <unistd.h>

#include <cstdlib>
#include <filesystem>

namespace skystitch {

namespace fs = std::filesystem;

namespace {
constexpr const char* kTextureName = "brighton_DJI_0018.jpg";

fs::path executable_dir() {
  std::error_code ec;
  const fs::path self = fs::read_symlink("/proc/self/exe", ec);
  return ec ? fs::path() : self.parent_path();
}
}  // namespace

std::string bundled_data_dir() {
  std::error_code ec;
  if (const char* env = std::getenv("SKYSTITCH_DATA_DIR"); env && *env) return env;
  const fs::path installed = executable_dir() / ".." / "share" / "skystitch";
  if (fs::exists(installed / kTextureName, ec)) return fs::weakly_canonical(installed, ec).string();
  if (fs::exists(fs::path(SKYSTITCH_INSTALL_DATA_DIR) / kTextureName, ec)) return SKYSTITCH_INSTALL_DATA_DIR;
  if (fs::exists(fs::path(SKYSTITCH_SOURCE_DATA_DIR) / kTextureName, ec)) return SKYSTITCH_SOURCE_DATA_DIR;
  return "";
}

std::string default_texture_path() {
  const std::string dir = bundled_data_dir();
  return dir.empty() ? std::string("data/") + kTextureName : (fs::path(dir) / kTextureName).string();
}

}  // namespace skystitch
