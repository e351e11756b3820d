// Where the binary finds its bundled data (the default ground texture).
#pragma once

#include <string>

namespace skystitch {

// The directory holding bundled data: $SKYSTITCH_DATA_DIR if set, else the installed share/skystitch
// next to the executable, else the source tree's data/. Empty if none exists.
std::string bundled_data_dir();
// The default ground texture, data/brighton_DJI_0018.jpg (BSD-2-Clause, data/LICENSE.brighton).
std::string default_texture_path();

}  // namespace skystitch
