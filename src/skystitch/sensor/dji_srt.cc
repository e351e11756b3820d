#include "skystitch/sensor/dji_srt.h"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <fstream>
#include <regex>
#include <sstream>

#include <spdlog/spdlog.h>

#include "skystitch/geometry/rotation.h"
#include "skystitch/util/csv.h"

namespace skystitch {
namespace {

constexpr char kNumber[] = R"(([-+]?[0-9]*\.?[0-9]+))";

// The unnamed GPS tuple of the comma-separated and legacy forms, before its order is known.
struct GpsTuple {
  double a = 0.0, b = 0.0;
  std::optional<double> altitude_m;
  bool metre_suffix = false;  // "16.0M": the Matrice firmware's latitude-first form
  bool spaced = false;        // "GPS (": the comma-separated generation
};

struct Block {
  SrtRecord record;
  std::optional<int64_t> range_start_us;
  std::optional<GpsTuple> gps;
  bool named_position = false;  // latitude/longitude came with their names
};

std::optional<double> number(const std::string& text) {
  double v = 0.0;
  if (!parse_double(text, &v) || !std::isfinite(v)) return std::nullopt;
  return v;
}

std::optional<int64_t> parse_range_start(const std::string& line) {
  static const std::regex re(R"((\d+):(\d{1,2}):(\d{1,2})[,.](\d{1,3})\s*-->)");
  std::smatch m;
  if (!std::regex_search(line, m, re)) return std::nullopt;
  const int64_t ms = std::stoll(m[4].str()) * (m[4].length() == 1 ? 100 : m[4].length() == 2 ? 10 : 1);
  return ((std::stoll(m[1].str()) * 60 + std::stoll(m[2].str())) * 60 + std::stoll(m[3].str())) * 1000000 +
         ms * 1000;
}

// "2022-08-07 13:40:40,774,808" (ms, us), "2017.08.05 14:11:51", "2017.8.5 14:11:51".
std::optional<int64_t> parse_clock(const std::string& body) {
  static const std::regex re(
      R"((\d{4})[-./](\d{1,2})[-./](\d{1,2})\s+(\d{1,2}):(\d{2}):(\d{2})(?:[,.](\d{1,3})(?:,(\d{1,3}))?)?)");
  std::smatch m;
  if (!std::regex_search(body, m, re)) return std::nullopt;
  const std::optional<int64_t> clock =
      unix_us_from_civil(std::stoi(m[1].str()), std::stoi(m[2].str()), std::stoi(m[3].str()), std::stoi(m[4].str()),
                         std::stoi(m[5].str()), std::stoi(m[6].str()));
  if (!clock) return std::nullopt;
  int64_t us = *clock;
  if (m[7].matched) us += std::stoll(m[7].str()) * 1000;
  if (m[8].matched) us += std::stoll(m[8].str());
  return us;
}

// Every "[key: value key2: value2]" item.
void parse_brackets(const std::string& body, Block* block) {
  static const std::regex bracket(R"(\[([^\]]*)\])");
  static const std::regex pair(std::string(R"(([A-Za-z_]+)\s*:\s*)") + kNumber);
  SrtRecord& r = block->record;
  SrtAngles gimbal;
  bool has_gimbal = false;
  for (auto b = std::sregex_iterator(body.begin(), body.end(), bracket); b != std::sregex_iterator(); ++b) {
    const std::string inside = (*b)[1].str();
    for (auto p = std::sregex_iterator(inside.begin(), inside.end(), pair); p != std::sregex_iterator();
         ++p) {
      const std::string key = (*p)[1].str();
      const std::optional<double> v = number((*p)[2].str());
      if (!v) continue;
      if (key == "latitude")
        r.lat_deg = v, block->named_position = true;
      else if (key == "longitude" || key == "longtitude")
        r.lon_deg = v, block->named_position = true;
      else if (key == "altitude" || key == "abs_alt")
        r.altitude_m = v;
      else if (key == "rel_alt")
        r.height_m = v;
      else if (key == "focal_len")
        r.focal_35mm_mm = *v / 10.0;
      else if (key == "gb_pitch")
        gimbal.pitch_deg = *v, has_gimbal = true;
      else if (key == "gb_roll")
        gimbal.roll_deg = *v, has_gimbal = true;
      else if (key == "gb_yaw")
        gimbal.yaw_deg = *v, has_gimbal = true;
    }
  }
  if (has_gimbal) r.gimbal = gimbal;
}

void parse_unnamed(const std::string& body, Block* block) {
  static const std::regex gps(std::string(R"(GPS\s*\(\s*)") + kNumber + R"(\s*,\s*)" + kNumber +
                              R"(\s*(?:,\s*)" + kNumber + R"(\s*(M?)\s*)?\))");
  static const std::regex height(std::string(R"((?:BAROMETER|Hb)\s*:\s*)") + kNumber + "|(?:^|[\\s,])H\\s+" +
                                 kNumber + "m");
  static const std::regex pry(std::string(R"(([FG])\.PRY\s*\(\s*)") + kNumber + R"([^,]*,\s*)" + kNumber +
                              R"([^,]*,\s*)" + kNumber + R"([^)]*\))");
  SrtRecord& r = block->record;
  std::smatch m;
  if (std::regex_search(body, m, gps)) {
    GpsTuple t;
    t.a = number(m[1].str()).value_or(NAN);
    t.b = number(m[2].str()).value_or(NAN);
    if (m[3].matched) t.altitude_m = number(m[3].str());
    t.metre_suffix = m[4].matched && m[4].length() > 0;
    t.spaced = m[0].length() > 3 && std::isspace(static_cast<unsigned char>(m[0].str()[3]));
    if (std::isfinite(t.a) && std::isfinite(t.b)) block->gps = t;
  }
  if (!r.height_m && std::regex_search(body, m, height))
    r.height_m = number(m[1].matched ? m[1].str() : m[2].str());
  for (auto it = std::sregex_iterator(body.begin(), body.end(), pry); it != std::sregex_iterator(); ++it) {
    const auto p = number((*it)[2].str()), q = number((*it)[3].str()), y = number((*it)[4].str());
    if (!p || !q || !y) continue;
    ((*it)[1].str() == "F" ? r.airframe : r.gimbal) = SrtAngles{*p, *q, *y};
  }
}

// One subtitle: its number, time range and text; nullopt when it has no line to read.
std::optional<Block> parse_block(const std::vector<std::string>& lines, int64_t fallback_index) {
  Block block;
  size_t first = 0;
  int64_t index = 0;
  if (!lines.empty() && parse_int64(lines[0], &index)) {
    block.record.index = index;
    first = 1;
  } else {
    block.record.index = fallback_index;
  }
  std::string body;
  for (size_t i = first; i < lines.size(); ++i) {
    if (!block.range_start_us && lines[i].find("-->") != std::string::npos) {
      block.range_start_us = parse_range_start(lines[i]);
      continue;
    }
    body += lines[i] + " ";
  }
  static const std::regex markup("<[^>]*>");
  body = std::regex_replace(body, markup, " ");
  block.record.clock_us = parse_clock(body);
  parse_brackets(body, &block);
  parse_unnamed(body, &block);
  const SrtRecord& r = block.record;
  const bool has_data =
      (r.lat_deg && r.lon_deg) || block.gps || r.altitude_m || r.height_m || r.airframe || r.gimbal;
  if ((!block.range_start_us && !r.clock_us) || !has_data) return std::nullopt;
  return block;
}

std::vector<std::vector<std::string>> split_blocks(std::string_view text) {
  std::vector<std::vector<std::string>> blocks(1);
  std::istringstream in{std::string(text)};
  std::string line;
  while (std::getline(in, line)) {
    line = trim_field(line);
    if (line.rfind("\xEF\xBB\xBF", 0) == 0) line = line.substr(3);  // a UTF-8 byte-order mark
    if (line.empty()) {
      if (!blocks.back().empty()) blocks.emplace_back();
    } else {
      blocks.back().push_back(line);
    }
  }
  if (blocks.back().empty()) blocks.pop_back();
  return blocks;
}

// Settles the order of the unnamed GPS tuples for the whole file and fills the records' positions.
void resolve_positions(std::vector<Block>* blocks, SrtTrack* track) {
  bool any = false, a_beyond = false, b_beyond = false, metre = false;
  for (const Block& b : *blocks) {
    if (!b.gps) continue;
    any = true;
    a_beyond |= std::abs(b.gps->a) > 90.0;
    b_beyond |= std::abs(b.gps->b) > 90.0;
    metre |= b.gps->metre_suffix;
  }
  if (!any) return;
  bool lon_first = true;
  if (a_beyond != b_beyond) {
    lon_first = a_beyond;
    track->coordinate_order =
        lon_first ? "lon,lat (first value beyond 90 degrees)" : "lat,lon (second value beyond 90 degrees)";
  } else {
    lon_first = !metre;
    track->coordinate_order =
        metre ? "lat,lon (Matrice form: altitude written with M)" : "lon,lat (legacy DJI form)";
  }
  for (Block& b : *blocks) {
    if (!b.gps || b.named_position) continue;
    b.record.lat_deg = lon_first ? b.gps->b : b.gps->a;
    b.record.lon_deg = lon_first ? b.gps->a : b.gps->b;
    if (!b.record.altitude_m) b.record.altitude_m = b.gps->altitude_m;
  }
}

// Positions out of range are dropped with a warning; 0,0 is the firmware's "no fix".
void check_positions(std::vector<Block>* blocks, SrtTrack* track) {
  int out_of_range = 0;
  for (Block& b : *blocks) {
    SrtRecord& r = b.record;
    if (!r.lat_deg || !r.lon_deg) {
      r.lat_deg.reset();
      r.lon_deg.reset();
      continue;
    }
    const bool no_fix = *r.lat_deg == 0.0 && *r.lon_deg == 0.0;
    const bool bad = std::abs(*r.lat_deg) > 90.0 || std::abs(*r.lon_deg) > 180.0;
    if (no_fix || bad) {
      out_of_range += bad ? 1 : 0;
      r.lat_deg.reset();
      r.lon_deg.reset();
    }
  }
  if (out_of_range > 0)
    track->warnings.push_back(std::to_string(out_of_range) +
                              " records with a position out of range (dropped)");
}

std::string detect_format(const std::vector<Block>& blocks) {
  for (const Block& b : blocks) {
    if (b.named_position) return "bracketed";
    if (b.gps) return b.gps->spaced ? "comma-separated" : "legacy";
  }
  return "legacy";
}

// The median step of the clock between subtitles: the subtitle rate of a file without time ranges.
std::optional<int64_t> median_clock_step(const std::vector<Block>& blocks) {
  std::vector<int64_t> steps;
  for (size_t i = 1; i < blocks.size(); ++i) {
    const auto& a = blocks[i - 1].record;
    const auto& b = blocks[i].record;
    if (a.clock_us && b.clock_us && b.index > a.index && *b.clock_us > *a.clock_us)
      steps.push_back((*b.clock_us - *a.clock_us) / (b.index - a.index));
  }
  if (steps.empty()) return std::nullopt;
  std::nth_element(steps.begin(), steps.begin() + static_cast<std::ptrdiff_t>(steps.size() / 2), steps.end());
  return steps[steps.size() / 2];
}

// Video times from the subtitle ranges when every record has one. Without them, from the subtitle
// numbers at the clock's median step: the clock has whole seconds only and repeats or skips one now
// and then, while the subtitles keep their rate.
Status assign_video_times(std::vector<Block>* blocks, SrtTrack* track, const std::string& name) {
  track->has_video_times = std::all_of(blocks->begin(), blocks->end(),
                                       [](const Block& b) { return b.range_start_us.has_value(); });
  if (!track->has_video_times && !blocks->empty()) {
    const std::optional<int64_t> step = median_clock_step(*blocks);
    if (!step) return Status::error(name + ": no subtitle time ranges and no clock to take the rate from");
    track->warnings.push_back("no subtitle time ranges: video times from the subtitle numbers, one per " +
                              std::to_string(*step / 1000) + " ms of the clock");
    for (Block& b : *blocks) b.record.video_us = (b.record.index - blocks->front().record.index) * *step;
  } else {
    for (Block& b : *blocks) b.record.video_us = *b.range_start_us;
  }
  int out_of_order = 0;
  for (const Block& b : *blocks) {
    if (!track->records.empty() && b.record.video_us <= track->records.back().video_us) {
      ++out_of_order;
      continue;
    }
    track->records.push_back(b.record);
  }
  if (out_of_order > 0) {
    track->dropped_blocks += out_of_order;
    track->warnings.push_back(std::to_string(out_of_order) + " records out of time order (dropped)");
  }
  if (track->records.empty()) return Status::error(name + ": no DJI SRT record with a time");
  return Status::ok_status();
}

std::optional<double> lerp(const std::optional<double>& a, const std::optional<double>& b, double f) {
  if (!a || !b) return std::nullopt;
  return *a + f * (*b - *a);
}

std::optional<SrtAngles> lerp(const std::optional<SrtAngles>& a, const std::optional<SrtAngles>& b,
                              double f) {
  if (!a || !b) return std::nullopt;
  return SrtAngles{a->pitch_deg + f * (b->pitch_deg - a->pitch_deg),
                   a->roll_deg + f * (b->roll_deg - a->roll_deg), wrap_degrees_360(interpolate_degrees(a->yaw_deg, b->yaw_deg, f))};
}

}  // namespace

std::optional<SrtRecord> SrtTrack::at(int64_t video_us) const {
  if (records.empty() || video_us < records.front().video_us) return std::nullopt;
  const auto after = std::upper_bound(records.begin(), records.end(), video_us,
                                      [](int64_t t, const SrtRecord& r) { return t < r.video_us; });
  if (after == records.end()) {
    const int64_t interval =
        records.size() > 1 ? records.back().video_us - records[records.size() - 2].video_us : 1000000;
    if (video_us - records.back().video_us > interval) return std::nullopt;
    return records.back();
  }
  const SrtRecord& a = *(after - 1);
  const SrtRecord& b = *after;
  const double f = static_cast<double>(video_us - a.video_us) / static_cast<double>(b.video_us - a.video_us);
  SrtRecord r;
  r.index = f < 0.5 ? a.index : b.index;
  r.video_us = video_us;
  if (a.clock_us && b.clock_us)
    r.clock_us = *a.clock_us + std::llround(f * static_cast<double>(*b.clock_us - *a.clock_us));
  r.lat_deg = lerp(a.lat_deg, b.lat_deg, f);
  r.lon_deg = lerp(a.lon_deg, b.lon_deg, f);
  r.altitude_m = lerp(a.altitude_m, b.altitude_m, f);
  r.height_m = lerp(a.height_m, b.height_m, f);
  r.airframe = lerp(a.airframe, b.airframe, f);
  r.gimbal = lerp(a.gimbal, b.gimbal, f);
  r.focal_35mm_mm = f < 0.5 ? a.focal_35mm_mm : b.focal_35mm_mm;
  return r;
}

Result<SrtTrack> parse_dji_srt(std::string_view text, const std::string& name) {
  SrtTrack track;
  std::vector<Block> blocks;
  int64_t next_index = 1;
  std::vector<std::vector<std::string>> texts = split_blocks(text);
  if (!texts.empty() && !text.empty() && text.back() != '\n') {
    // The file ends inside a subtitle: its last number may be cut short, so it is not read at all.
    texts.pop_back();
    track.warnings.push_back("the file ends inside a subtitle (truncated): its last subtitle is dropped");
    ++track.dropped_blocks;
  }
  int unread = 0;
  for (const std::vector<std::string>& lines : texts) {
    std::optional<Block> block = parse_block(lines, next_index);
    if (!block) {
      ++unread;
      continue;
    }
    next_index = block->record.index + 1;
    blocks.push_back(std::move(*block));
  }
  track.dropped_blocks += unread;
  if (unread > 0)
    track.warnings.push_back(std::to_string(unread) + " subtitles without a time or telemetry (dropped)");
  track.format = detect_format(blocks);
  resolve_positions(&blocks, &track);
  check_positions(&blocks, &track);
  if (Status s = assign_video_times(&blocks, &track, name); !s.ok()) return s;
  for (const std::string& w : track.warnings) spdlog::warn("{}: {}", name, w);
  return track;
}

Result<SrtTrack> read_dji_srt(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::error(path + ": cannot open DJI SRT file");
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) return Status::error(path + ": read error");
  return parse_dji_srt(text.str(), path);
}

std::optional<int64_t> SrtTrack::clock_at_video_start() const {
  for (const SrtRecord& r : records)
    if (r.clock_us) return *r.clock_us - r.video_us;
  return std::nullopt;
}

TelemetrySample telemetry_from_srt(const SrtRecord& r) {
  constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
  TelemetrySample row;
  row.lat_deg = r.lat_deg.value_or(kNaN);
  row.lon_deg = r.lon_deg.value_or(kNaN);
  row.alt_agl_m = r.height_m.value_or(kNaN);
  row.attitude = r.airframe ? Attitude{r.airframe->roll_deg, r.airframe->pitch_deg, r.airframe->yaw_deg}
                            : Attitude{kNaN, kNaN, kNaN};
  if (r.gimbal) row.gimbal = {GimbalMode::kAbsolute, r.gimbal->roll_deg, r.gimbal->pitch_deg, r.gimbal->yaw_deg};
  return row;
}

}  // namespace skystitch
