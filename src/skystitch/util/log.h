// Logging set-up: every component logs through spdlog's default logger, to stderr.
#pragma once

#include <string>

#include <spdlog/spdlog.h>

#include "skystitch/util/status.h"

namespace skystitch {

// Sets the default logger to a coloured stderr sink at `level` ("trace", "debug", "info", "warn",
// "error", "off"). Fails on an unknown level name.
Status setup_logging(const std::string& level);

}  // namespace skystitch
