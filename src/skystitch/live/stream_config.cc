#include "skystitch/live/stream_config.h"

#include <cctype>
#include <cstdio>
#include <fstream>
#include <sstream>

namespace skystitch {

Result<GroundStream> parse_ground_stream(const std::string& text, int position) {
  GroundStream g;
  const size_t eq = text.find('=');
  const size_t scheme = text.find("://");
  if (eq != std::string::npos && (scheme == std::string::npos || eq < scheme)) {
    g.id = text.substr(0, eq);
    g.url = text.substr(eq + 1);
  } else {
    char id[16];
    std::snprintf(id, sizeof(id), "uav%02d", position);
    g.id = id;
    g.url = text;
  }
  if (g.id.empty() || g.url.empty()) return Status::error("stream '" + text + "': expected ID=URL or URL");
  for (char c : g.id)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-' || c == '.'))
      return Status::error("stream '" + text + "': the id may hold letters, digits, '_', '-' and '.' only");
  return g;
}

Result<std::vector<GroundStream>> read_ground_config(const std::string& path) {
  std::ifstream in(path);
  if (!in) return Status::error(path + ": cannot read the stream list");
  std::vector<GroundStream> out;
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    const size_t hash = line.find('#');
    if (hash != std::string::npos) line.resize(hash);
    std::istringstream words(line);
    std::vector<std::string> w;
    for (std::string s; words >> s;) w.push_back(s);
    if (w.empty()) continue;
    if (w.size() > 2) return Status::error(path + ":" + std::to_string(number) + ": expected 'ID=URL' or 'ID URL'");
    auto g = parse_ground_stream(w.size() == 2 ? w[0] + "=" + w[1] : w[0], static_cast<int>(out.size()));
    if (!g.ok()) return Status::error(path + ":" + std::to_string(number) + ": " + g.status().message());
    out.push_back(*g);
  }
  if (out.empty()) return Status::error(path + ": no streams listed");
  return out;
}

}  // namespace skystitch
