#include "skystitch/sensor/dji_srt.h"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>

#include <gtest/gtest.h>

#include "skystitch/geo/wgs84.h"
#include "skystitch/util/testing.h"

namespace skystitch {
namespace {

// What each shared file holds (read off the files by eye and with grep, not by this reader).
struct SharedSrt {
  const char* file;
  size_t records;
  const char* format;
  bool video_times;
  int64_t first_us, last_us;  // video times of the first and last records
  double lat_deg, lon_deg;    // the first record's position, to 1e-4 degrees
  bool height, airframe, gimbal;
};

const SharedSrt kShared[] = {
    {"air2s.srt", 17, "bracketed", true, 0, 533000, 41.424724, 2.234156, false, false, false},
    {"mavic_air2.srt", 25, "bracketed", true, 0, 400000, 41.420684, 2.162162, false, false, false},
    {"mavic_2_style.SRT", 468, "bracketed", false, 0, 467000000, -20.2533, 149.0251, false, false, false},
    {"mavic_mini.SRT", 117, "comma-separated", true, 0, 116000000, 48.0771, -121.7458, true, false, false},
    {"mavic_pro.SRT", 468, "legacy", true, 1000000, 468000000, -20.2533, 149.0251, true, false, false},
    {"old_format.SRT", 468, "legacy", true, 1000000, 468000000, -20.2533, 149.0251, true, false, false},
    {"matrice_300.srt", 381, "legacy", true, 0, 380000000, 36.6146, -6.1120, true, false, false},
    {"p4_rtk.SRT", 55, "comma-separated", true, 0, 54000000, -34.237922, -58.851745, true, true, true},
};

std::string shared_srt(const char* file) { return testing::shared_data_dir() + "/dji_srt/" + file; }

// One shared file read; a failure to read it is reported here.
std::optional<SrtTrack> read_shared(const SharedSrt& e) {
  auto track = read_dji_srt(shared_srt(e.file));
  if (!track.ok()) {
    ADD_FAILURE() << track.status().message();
    return std::nullopt;
  }
  return std::move(*track);
}

TEST(DjiSrt, ReadsAllEightSharedFormats) {
  for (const SharedSrt& e : kShared) {
    SCOPED_TRACE(e.file);
    if (!std::filesystem::exists(shared_srt(e.file)))
      GTEST_SKIP() << shared_srt(e.file) << " is absent (../shared/data not beside the checkout)";
    const std::optional<SrtTrack> track = read_shared(e);
    ASSERT_TRUE(track.has_value());
    EXPECT_EQ(track->records.size(), e.records);
    EXPECT_EQ(track->format, e.format);
    EXPECT_EQ(track->has_video_times, e.video_times);
    EXPECT_EQ(track->dropped_blocks, 0);
    EXPECT_EQ(track->records.front().video_us, e.first_us);
    EXPECT_EQ(track->records.back().video_us, e.last_us);
    const SrtRecord& first = track->records.front();
    ASSERT_TRUE(first.lat_deg && first.lon_deg);
    EXPECT_NEAR(*first.lat_deg, e.lat_deg, 1e-4);
    EXPECT_NEAR(*first.lon_deg, e.lon_deg, 1e-4);
    EXPECT_TRUE(first.clock_us.has_value() || std::string(e.file) == "mavic_mini.SRT" ||
                std::string(e.file) == "p4_rtk.SRT");
    EXPECT_EQ(first.height_m.has_value(), e.height);
    EXPECT_EQ(first.airframe.has_value(), e.airframe);
    EXPECT_EQ(first.gimbal.has_value(), e.gimbal);
  }
}

// Every record of every file lies near its first one and moves no faster than a small drone flies:
// a swapped latitude and longitude, or a misread digit, lands thousands of kilometres away.
TEST(DjiSrt, PositionsArePlausibleFlights) {
  for (const SharedSrt& e : kShared) {
    SCOPED_TRACE(e.file);
    if (!std::filesystem::exists(shared_srt(e.file)))
      GTEST_SKIP() << shared_srt(e.file) << " is absent (../shared/data not beside the checkout)";
    const std::optional<SrtTrack> track = read_shared(e);
    ASSERT_TRUE(track.has_value());
    const LocalEnu origin({*track->records.front().lat_deg, *track->records.front().lon_deg, 0.0});
    double max_distance = 0.0, max_speed = 0.0;
    Eigen::Vector3d previous = Eigen::Vector3d::Zero();
    for (size_t i = 0; i < track->records.size(); ++i) {
      const SrtRecord& r = track->records[i];
      ASSERT_TRUE(r.lat_deg && r.lon_deg) << "record " << r.index;
      const Eigen::Vector3d p = origin.enu_from_geodetic({*r.lat_deg, *r.lon_deg, 0.0});
      max_distance = std::max(max_distance, p.norm());
      if (i > 0) {
        const double dt = 1e-6 * static_cast<double>(r.video_us - track->records[i - 1].video_us);
        // The files round positions to 1e-4 degrees (11 m) at 1 Hz, so allow for one rounding step.
        max_speed = std::max(max_speed, std::max(0.0, (p - previous).norm() - 12.0) / dt);
      }
      previous = p;
    }
    EXPECT_LT(max_distance, 2000.0);
    EXPECT_LT(max_speed, 25.0);
  }
}

TEST(DjiSrt, LegacyCoordinateOrderFollowsTheValuesOrTheFirmwaresHint) {
  const std::string pro = shared_srt("mavic_pro.SRT"), m300 = shared_srt("matrice_300.srt");
  if (!std::filesystem::exists(pro))
    GTEST_SKIP() << pro << " is absent (../shared/data not beside the checkout)";
  auto a = read_dji_srt(pro);
  auto b = read_dji_srt(m300);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->coordinate_order.rfind("lon,lat (first value beyond", 0), 0u) << a->coordinate_order;
  EXPECT_EQ(b->coordinate_order.rfind("lat,lon (Matrice", 0), 0u) << b->coordinate_order;
  auto c = parse_dji_srt("1\n00:00:00,000 --> 00:00:01,000\nGPS(2.5,41.3,16) BAROMETER:1.0\n\n", "mem");
  ASSERT_TRUE(c.ok());
  EXPECT_DOUBLE_EQ(*c->records[0].lat_deg, 41.3);
  EXPECT_DOUBLE_EQ(*c->records[0].lon_deg, 2.5);
  EXPECT_DOUBLE_EQ(*c->records[0].height_m, 1.0);
}

TEST(DjiSrt, P4RtkCarriesAirframeAndGimbalAttitude) {
  const std::string path = shared_srt("p4_rtk.SRT");
  if (!std::filesystem::exists(path))
    GTEST_SKIP() << path << " is absent (../shared/data not beside the checkout)";
  auto track = read_dji_srt(path);
  ASSERT_TRUE(track.ok());
  const SrtRecord& r = track->records[1];  // F.PRY (3.0°, -19.9°, 110.3°), G.PRY (-24.4°, 0.0°, 110.5°)
  ASSERT_TRUE(r.airframe && r.gimbal && r.height_m);
  EXPECT_DOUBLE_EQ(r.airframe->pitch_deg, 3.0);
  EXPECT_DOUBLE_EQ(r.airframe->roll_deg, -19.9);
  EXPECT_DOUBLE_EQ(r.airframe->yaw_deg, 110.3);
  EXPECT_DOUBLE_EQ(r.gimbal->pitch_deg, -24.4);
  EXPECT_DOUBLE_EQ(r.gimbal->yaw_deg, 110.5);
  EXPECT_DOUBLE_EQ(*r.height_m, 85.83);
}

TEST(DjiSrt, InterpolatesToVideoFrameTimes) {
  const std::string text =
      "1\n00:00:00,000 --> 00:00:01,000\nF/5.6, GPS (10.0, 50.0, 15), H 100.00m, F.PRY (0.0°, 0.0°, "
      "350.0°)\n\n"
      "2\n00:00:01,000 --> 00:00:02,000\nF/5.6, GPS (10.2, 50.4, 15), H 110.00m, F.PRY (2.0°, 4.0°, "
      "10.0°)\n\n";
  auto track = parse_dji_srt(text, "mem");
  ASSERT_TRUE(track.ok()) << track.status().message();
  auto mid = track->at(250000);
  ASSERT_TRUE(mid.has_value());
  EXPECT_NEAR(*mid->lat_deg, 50.1, 1e-12);
  EXPECT_NEAR(*mid->lon_deg, 10.05, 1e-12);
  EXPECT_NEAR(*mid->height_m, 102.5, 1e-12);
  EXPECT_NEAR(mid->airframe->yaw_deg, 355.0, 1e-9);  // the short way through north
  EXPECT_NEAR(mid->airframe->roll_deg, 1.0, 1e-12);
  EXPECT_FALSE(track->at(-1).has_value());
  EXPECT_TRUE(track->at(1900000).has_value());   // within one interval of the last record
  EXPECT_FALSE(track->at(2100000).has_value());  // beyond it
}

TEST(DjiSrt, TruncatedFileDropsItsCutSubtitleAndKeepsTheRest) {
  const std::string path = shared_srt("mavic_pro.SRT");
  if (!std::filesystem::exists(path))
    GTEST_SKIP() << path << " is absent (../shared/data not beside the checkout)";
  std::ifstream in(path, std::ios::binary);
  std::stringstream all;
  all << in.rdbuf();
  const std::string text = all.str();
  // Cut inside record 101's GPS value: "GPS(149.02" would misread as a longitude of 149.02.
  const size_t at = text.find("\n101\n");
  ASSERT_NE(at, std::string::npos);
  const size_t gps = text.find("GPS(", at);
  auto track = parse_dji_srt(text.substr(0, gps + 10), "cut");
  ASSERT_TRUE(track.ok()) << track.status().message();
  EXPECT_EQ(track->records.size(), 100u);
  EXPECT_EQ(track->dropped_blocks, 1);
  EXPECT_EQ(track->records.back().index, 100);
  ASSERT_FALSE(track->warnings.empty());
  EXPECT_NE(track->warnings[0].find("truncated"), std::string::npos);
}

TEST(DjiSrt, BadInputIsAClearErrorOrACountedDrop) {
  EXPECT_FALSE(read_dji_srt("/nonexistent/x.srt").ok());
  auto empty = parse_dji_srt("", "empty.srt");
  ASSERT_FALSE(empty.ok());
  EXPECT_NE(empty.status().message().find("empty.srt"), std::string::npos);
  EXPECT_FALSE(parse_dji_srt(std::string("\x00\xff\x10garbage\n\n", 12), "bin").ok());
  // Out-of-range and no-fix positions are dropped, not passed on; time going backwards is dropped.
  auto odd = parse_dji_srt(
      "1\n00:00:01,000 --> 00:00:02,000\n[latitude: 95.0] [longitude: 2.0]\n\n"
      "2\n00:00:02,000 --> 00:00:03,000\n[latitude: 0.0] [longitude: 0.0] [rel_alt: 3.0 abs_alt: 90.0]\n\n"
      "3\n00:00:00,500 --> 00:00:01,000\n[latitude: 41.0] [longitude: 2.0]\n\n"
      "4\n00:00:03,000 --> 00:00:04,000\n[latitude: nan] [longitude: 2.0]\n\n",
      "odd");
  ASSERT_TRUE(odd.ok()) << odd.status().message();
  ASSERT_EQ(odd->records.size(), 2u);
  EXPECT_FALSE(odd->records[0].lat_deg.has_value());
  EXPECT_FALSE(odd->records[1].lat_deg.has_value());
  EXPECT_DOUBLE_EQ(*odd->records[1].height_m, 3.0);
  EXPECT_DOUBLE_EQ(*odd->records[1].altitude_m, 90.0);
  EXPECT_GE(odd->dropped_blocks, 2);  // record 3 (backwards) and record 4 (nothing readable)
}

}  // namespace
}  // namespace skystitch
