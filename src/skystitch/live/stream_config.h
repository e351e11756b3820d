// The streams a ground station receives, from the command line (--stream ID=URL) or a file.
#pragma once

#include <string>
#include <vector>

#include "skystitch/live/receiver.h"
#include "skystitch/util/status.h"

namespace skystitch {

// Parses "ID=URL" or a bare URL (id uavNN by position). Errors name the bad entry.
Result<GroundStream> parse_ground_stream(const std::string& text, int position);
// A config file: one stream per line ("ID=URL" or "ID URL"), '#' comments and blank lines ignored.
Result<std::vector<GroundStream>> read_ground_config(const std::string& path);

}  // namespace skystitch
