#include "skystitch/util/log.h"

#include <spdlog/sinks/stdout_color_sinks.h>

namespace skystitch {

Status setup_logging(const std::string& level) {
  const spdlog::level::level_enum parsed = spdlog::level::from_str(level);
  // from_str maps unknown names to "off"; only "off" itself may mean off.
  if (parsed == spdlog::level::off && level != "off") {
    return Status::error("unknown log level '" + level + "' (use trace, debug, info, warn, error, off)");
  }
  auto logger = spdlog::stderr_color_mt("skystitch");
  logger->set_pattern("[%H:%M:%S.%e] [%^%l%$] %v");
  logger->set_level(parsed);
  spdlog::set_default_logger(logger);
  return Status();
}

}  // namespace skystitch
