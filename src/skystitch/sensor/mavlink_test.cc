#include "skystitch/sensor/mavlink.h"
#include "skystitch/sensor/mavlink_live.h"

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <set>
#include <tuple>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "skystitch/util/testing.h"

namespace skystitch::mavlink {
namespace {

std::string shared_tlog() { return testing::shared_data_dir() + "/mavlink/ardusub_small.tlog"; }

std::vector<uint8_t> read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

template <typename T>
void put(std::vector<uint8_t>* p, size_t offset, T v) {
  if (p->size() < offset + sizeof(T)) p->resize(offset + sizeof(T), 0);
  std::memcpy(p->data() + offset, &v, sizeof(T));
}

// The check value of CRC-16/MCRF4XX (the catalogue's "123456789" test).
TEST(Mavlink, ChecksumIsMcrf4xx) {
  const uint8_t text[] = {'1', '2', '3', '4', '5', '6', '7', '8', '9'};
  EXPECT_EQ(crc_x25(text), 0x6F91);
}

TEST(Mavlink, SharedTlogHasTheDocumentedCountsAndNoChecksumFailures) {
  const std::string path = shared_tlog();
  if (!std::filesystem::exists(path))
    GTEST_SKIP() << path << " is absent (../shared/data not beside the checkout)";
  auto log = read_tlog(path);
  ASSERT_TRUE(log.ok()) << log.status().message();
  EXPECT_EQ(log->stats.frames, 35916);
  EXPECT_EQ(log->stats.crc_failures, 0);
  EXPECT_EQ(log->stats.skipped_bytes, 0);
  EXPECT_EQ(log->stats.bad_values, 0);
  EXPECT_EQ(log->stats.by_id.at(msg::kAttitude), 5245);
  EXPECT_EQ(log->stats.by_id.at(msg::kGlobalPositionInt), 792);
  EXPECT_EQ(log->stats.by_id.at(msg::kSystemTime), 794);
  EXPECT_EQ(log->stats.by_id.at(msg::kGpsRawInt), 528);
  EXPECT_EQ(log->attitudes.size(), 5245u);
  EXPECT_EQ(log->positions.size(), 792u);
  EXPECT_EQ(log->system_times.size(), 794u);
  EXPECT_EQ(log->gps_raw.size(), 528u);
  EXPECT_EQ(log->heartbeats.size(), static_cast<size_t>(log->stats.by_id.at(msg::kHeartbeat)));
}

// Units: degrees (not radians, not 1e7), metres (not millimetres), a boot clock that maps onto the
// log's own UNIX times.
TEST(Mavlink, SharedTlogDecodesWithTheRightUnits) {
  const std::string path = shared_tlog();
  if (!std::filesystem::exists(path))
    GTEST_SKIP() << path << " is absent (../shared/data not beside the checkout)";
  auto log = read_tlog(path);
  ASSERT_TRUE(log.ok());
  for (const AttitudeMsg& a : log->attitudes) {
    ASSERT_LE(std::abs(a.roll_deg), 180.0);
    ASSERT_LE(std::abs(a.pitch_deg), 90.0);
    ASSERT_GE(a.yaw_deg, 0.0);
    ASSERT_LT(a.yaw_deg, 360.0);
  }
  double max_yaw_step = 0.0;
  for (size_t i = 1; i < log->attitudes.size(); ++i) {
    double d = std::abs(log->attitudes[i].yaw_deg - log->attitudes[i - 1].yaw_deg);
    max_yaw_step = std::max(max_yaw_step, std::min(d, 360.0 - d));
  }
  EXPECT_LT(max_yaw_step, 30.0);  // at ~20 Hz: a vehicle, not noise
  const GlobalPosition& first = log->positions.front();
  for (const GlobalPosition& p : log->positions) {
    ASSERT_NEAR(p.lat_deg, first.lat_deg, 0.01);  // within a kilometre: one dive
    ASSERT_NEAR(p.lon_deg, first.lon_deg, 0.01);
    ASSERT_LT(std::abs(p.relative_alt_m), 200.0);  // metres, where millimetres would give thousands
  }
  EXPECT_NE(first.lat_deg, 0.0);
  // The boot clock mapped through SYSTEM_TIME lands within a second of when the log saw the frame.
  for (size_t i = 0; i < log->attitudes.size(); i += 97) {
    const AttitudeMsg& a = log->attitudes[i];
    EXPECT_NEAR(static_cast<double>(log->unix_us(a.sysid, a.boot_ms, a.time_us) - a.time_us), 0.0, 1e6)
        << "attitude " << i;
  }
}

// Flipped bytes give counted checksum failures and skipped bytes; every message decoded from the
// damaged log is one the intact log holds, value for value.
TEST(Mavlink, DamagedTlogCountsFailuresAndNeverMisreads) {
  const std::string path = shared_tlog();
  if (!std::filesystem::exists(path))
    GTEST_SKIP() << path << " is absent (../shared/data not beside the checkout)";
  std::vector<uint8_t> bytes = read_bytes(path);
  const Log clean = parse_tlog(bytes);
  std::mt19937 rng(7);
  std::uniform_int_distribution<size_t> at(0, bytes.size() - 1);
  for (int i = 0; i < 300; ++i) bytes[at(rng)] ^= static_cast<uint8_t>(1u << (i % 8));
  const Log damaged = parse_tlog(bytes);
  EXPECT_GT(damaged.stats.crc_failures, 20);
  EXPECT_GT(damaged.stats.skipped_bytes, 0);
  EXPECT_GT(damaged.attitudes.size(), clean.attitudes.size() * 9 / 10);  // the rest is read
  EXPECT_LE(damaged.attitudes.size(), clean.attitudes.size());
  std::set<std::tuple<uint32_t, double, double, double>> truth;
  for (const AttitudeMsg& a : clean.attitudes) truth.insert({a.boot_ms, a.roll_deg, a.pitch_deg, a.yaw_deg});
  for (const AttitudeMsg& a : damaged.attitudes)
    ASSERT_TRUE(truth.count({a.boot_ms, a.roll_deg, a.pitch_deg, a.yaw_deg}))
        << "misread attitude at " << a.boot_ms;
  std::set<std::tuple<uint32_t, double, double, double>> positions;
  for (const GlobalPosition& p : clean.positions)
    positions.insert({p.boot_ms, p.lat_deg, p.lon_deg, p.relative_alt_m});
  for (const GlobalPosition& p : damaged.positions)
    ASSERT_TRUE(positions.count({p.boot_ms, p.lat_deg, p.lon_deg, p.relative_alt_m})) << "misread position";
}

TEST(Mavlink, StreamParserJoinsSplitFramesAndSkipsGarbage) {
  std::vector<uint8_t> att;
  put<uint32_t>(&att, 0, 1234);
  put<float>(&att, 4, 0.1f);
  put<float>(&att, 8, -0.2f);
  put<float>(&att, 12, -0.5f);
  put<float>(&att, 24, 0.0f);
  std::vector<uint8_t> gpi;
  put<uint32_t>(&gpi, 0, 1300);
  put<int32_t>(&gpi, 4, 473977420);                        // 47.397742 degrees
  put<int32_t>(&gpi, 8, 85455940);                         // 8.545594
  put<int32_t>(&gpi, 12, 488000);                          // 488 m MSL
  put<int32_t>(&gpi, 16, 25500);                           // 25.5 m above home
  put<uint16_t>(&gpi, 26, 9000);                           // 90 degrees
  std::vector<uint8_t> stream = {0x00, 0xFD, 0x42, 0x13};  // garbage, with a false magic
  const auto f1 = encode_frame(2, 0, 1, 1, msg::kAttitude, att);
  const auto f2 = encode_frame(1, 1, 1, 1, msg::kGlobalPositionInt, gpi);
  stream.insert(stream.end(), f1.begin(), f1.end());
  stream.insert(stream.end(), f2.begin(), f2.end());
  Log log;
  StreamParser parser(&log);
  for (size_t i = 0; i < stream.size(); i += 7)  // datagrams cut anywhere
    parser.feed(std::span<const uint8_t>(stream).subspan(i, std::min<size_t>(7, stream.size() - i)), 100);
  ASSERT_EQ(log.attitudes.size(), 1u);
  ASSERT_EQ(log.positions.size(), 1u);
  EXPECT_NEAR(log.attitudes[0].roll_deg, 5.7296, 1e-3);
  EXPECT_NEAR(log.attitudes[0].pitch_deg, -11.4592, 1e-3);
  EXPECT_NEAR(log.attitudes[0].yaw_deg, 360.0 - 28.6479, 1e-3);
  EXPECT_NEAR(log.positions[0].lat_deg, 47.397742, 1e-9);
  EXPECT_NEAR(log.positions[0].lon_deg, 8.545594, 1e-9);
  EXPECT_NEAR(log.positions[0].relative_alt_m, 25.5, 1e-9);
  EXPECT_NEAR(*log.positions[0].heading_deg, 90.0, 1e-9);
  EXPECT_EQ(log.stats.crc_failures, 0);
  EXPECT_GE(log.stats.skipped_bytes, 3);
}

TEST(Mavlink, TruncatedV2PayloadIsPaddedAndSignatureSkipped) {
  std::vector<uint8_t> att;
  put<uint32_t>(&att, 0, 77);
  put<float>(&att, 4, 0.25f);  // roll only: MAVLink 2 drops the trailing zero bytes
  auto frame = encode_frame(2, 0, 1, 1, msg::kAttitude, att);
  ParsedFrame p = parse_frame(frame);
  ASSERT_EQ(p.status, ParseStatus::kOk);
  Log log;
  log.add(p.frame, 0);
  ASSERT_EQ(log.attitudes.size(), 1u);
  EXPECT_NEAR(log.attitudes[0].roll_deg, 14.3239, 1e-3);
  EXPECT_EQ(log.attitudes[0].pitch_deg, 0.0);
  // Signed: the incompatibility flag and 13 bytes of signature after the checksum (the flag is in the
  // checksum, so the frame is built with it set).
  std::vector<uint8_t> signed_frame = frame;
  signed_frame[2] = 0x01;
  const uint16_t crc = crc_accumulate(
      *crc_extra(msg::kAttitude), crc_x25(std::span<const uint8_t>(signed_frame).subspan(1, 9 + att.size())));
  signed_frame[10 + att.size()] = static_cast<uint8_t>(crc & 0xFF);
  signed_frame[11 + att.size()] = static_cast<uint8_t>(crc >> 8);
  signed_frame.insert(signed_frame.end(), 13, 0xAB);
  p = parse_frame(signed_frame);
  ASSERT_EQ(p.status, ParseStatus::kOk);
  EXPECT_TRUE(p.frame.is_signed);
  EXPECT_EQ(p.size, signed_frame.size());
  // A flipped payload bit fails the checksum.
  frame[12] ^= 0x04;
  EXPECT_EQ(parse_frame(frame).status, ParseStatus::kBadCrc);
  // Out-of-range values in a frame whose checksum holds are counted, not stored.
  std::vector<uint8_t> nan_att;
  put<uint32_t>(&nan_att, 0, 1);
  put<float>(&nan_att, 4, std::nanf(""));
  p = parse_frame(encode_frame(2, 0, 1, 1, msg::kAttitude, nan_att));
  ASSERT_EQ(p.status, ParseStatus::kOk);
  log.add(p.frame, 0);
  EXPECT_EQ(log.attitudes.size(), 1u);
  EXPECT_EQ(log.stats.bad_values, 1);
}

// The telemetry CSV's rows from the shared log: degrees, metres above home, yaw in [0, 360), NaN
// where the log has nothing near the time.
TEST(Mavlink, SharedTlogResamplesIntoTelemetryRows) {
  const std::string path = shared_tlog();
  if (!std::filesystem::exists(path))
    GTEST_SKIP() << path << " is absent (../shared/data not beside the checkout)";
  auto log = read_tlog(path);
  ASSERT_TRUE(log.ok());
  const AttitudeMsg& a0 = log->attitudes[100];
  const AttitudeMsg& a1 = log->attitudes[101];
  const int64_t t0 = log->unix_us(a0.sysid, a0.boot_ms, a0.time_us),
                t1 = log->unix_us(a1.sysid, a1.boot_ms, a1.time_us);
  const GlobalPosition& p = log->positions[50];
  const int64_t tp = log->unix_us(p.sysid, p.boot_ms, p.time_us);
  const std::vector<TelemetrySample> rows = telemetry_at(*log, {t0, (t0 + t1) / 2, tp, t0 + 3600000000LL});
  ASSERT_EQ(rows.size(), 4u);
  EXPECT_NEAR(rows[0].attitude.roll_deg, a0.roll_deg, 1e-9);
  EXPECT_NEAR(rows[0].attitude.pitch_deg, a0.pitch_deg, 1e-9);
  EXPECT_NEAR(rows[0].attitude.yaw_deg, a0.yaw_deg, 1e-9);
  EXPECT_NEAR(rows[1].attitude.pitch_deg, 0.5 * (a0.pitch_deg + a1.pitch_deg), 1e-6);
  EXPECT_NEAR(rows[2].lat_deg, p.lat_deg, 1e-12);
  EXPECT_NEAR(rows[2].lon_deg, p.lon_deg, 1e-12);
  EXPECT_NEAR(rows[2].alt_agl_m, p.relative_alt_m, 1e-9);
  EXPECT_TRUE(rows[2].is_finite());
  EXPECT_FALSE(rows[3].is_finite());  // an hour after the log
  EXPECT_EQ(rows[3].frame, 3);
}

TEST(Mavlink, GimbalAnglesBecomeAbsolute) {
  Log log;
  log.attitudes.push_back({1000000, 1, 0, 0.0, 0.0, 90.0});
  log.attitudes.push_back({1100000, 1, 0, 0.0, 0.0, 90.0});
  // Pitched 90 degrees down, yaw 10 degrees in the vehicle's frame: absolute yaw 100.
  const Eigen::Quaterniond q = Eigen::AngleAxisd(10.0 * M_PI / 180.0, Eigen::Vector3d::UnitZ()) *
                               Eigen::AngleAxisd(-0.5 * M_PI + 1e-6, Eigen::Vector3d::UnitY());
  log.gimbals.push_back({1000000, 1, 0, {q.w(), q.x(), q.y(), q.z()}, 0});
  log.gimbals.push_back({1100000, 1, 0, {q.w(), q.x(), q.y(), q.z()}, 0});
  const auto rows = telemetry_at(log, {1050000});
  ASSERT_EQ(rows[0].gimbal.mode, GimbalMode::kAbsolute);
  EXPECT_NEAR(rows[0].gimbal.pitch_deg, -90.0, 1e-3);
  EXPECT_NEAR(rows[0].gimbal.yaw_deg, 100.0, 1e-3);
}

// ATTITUDE and GLOBAL_POSITION_INT of a vehicle flying north at 2 m/s with a yaw that turns at
// 10 deg/s, at its boot time `boot_ms`.
std::vector<uint8_t> live_frames(uint32_t boot_ms, uint8_t sysid = 1) {
  const double t = boot_ms / 1000.0;
  std::vector<uint8_t> att;
  put<uint32_t>(&att, 0, boot_ms);
  put<float>(&att, 4, 0.02f);
  put<float>(&att, 8, -0.03f);
  put<float>(&att, 12, static_cast<float>((10.0 * t) * M_PI / 180.0));
  put<float>(&att, 24, 0.0f);
  std::vector<uint8_t> gpi;
  put<uint32_t>(&gpi, 0, boot_ms);
  put<int32_t>(&gpi, 4, static_cast<int32_t>(std::lround((50.0 + 2.0 * t / 111194.9) * 1e7)));
  put<int32_t>(&gpi, 8, 80000000);
  put<int32_t>(&gpi, 12, 530000);
  put<int32_t>(&gpi, 16, 40000);  // 40 m above home
  put<uint16_t>(&gpi, 26, 65535);
  std::vector<uint8_t> out = encode_frame(2, 0, sysid, 1, msg::kAttitude, att);
  const auto g = encode_frame(2, 1, sysid, 1, msg::kGlobalPositionInt, gpi);
  out.insert(out.end(), g.begin(), g.end());
  return out;
}

// The vehicle's boot clock is placed on the node's by the least-delayed message: with a link delay
// of 30..230 ms (jitter) the telemetry at a node time is the vehicle's at that time less the
// smallest delay (30 ms), not shaken by the jitter; a reboot re-anchors; old messages are dropped.
TEST(Mavlink, LiveTelemetryPlacesTheVehiclesClockOnTheNodesDespiteJitter) {
  LiveTelemetry live(5.0);
  EXPECT_FALSE(live.at(1).has_value());
  const int64_t node_at_boot = 1'800'000'000'000'000;  // the node's clock when the vehicle booted
  std::mt19937 rng(3);
  std::uniform_int_distribution<int> delay_ms(30, 230);
  for (uint32_t boot = 1000; boot <= 20000; boot += 20) {
    const int delay = boot == 1000 ? 200 : delay_ms(rng);  // the first message is a slow one
    live.feed(live_frames(boot), node_at_boot + (boot + delay) * 1000LL);
  }
  EXPECT_EQ(live.stats().crc_failures, 0);
  EXPECT_LT(live.kept_messages(), 2u * 5 * 50 + 20);  // 5 s of two messages at 50 Hz
  // At node time boot 18.03 s: the vehicle's 18.00 s (the smallest delay seen was 30 ms).
  const auto s = live.at(node_at_boot + 18'030'000);
  ASSERT_TRUE(s.has_value());
  ASSERT_TRUE(s->is_finite());
  EXPECT_NEAR(s->attitude.yaw_deg, 180.0, 0.05);
  EXPECT_NEAR(s->attitude.roll_deg, 0.02 * 180 / M_PI, 1e-3);
  EXPECT_NEAR((s->lat_deg - 50.0) * 111194.9, 36.0, 0.05);  // 18 s at 2 m/s
  EXPECT_NEAR(s->alt_agl_m, 40.0, 1e-6);
  EXPECT_EQ(s->t_us, node_at_boot + 18'030'000);
  // Before the history kept (the last 5 s): no telemetry.
  const auto old = live.at(node_at_boot + 10'000'000);
  ASSERT_TRUE(old.has_value());
  EXPECT_FALSE(old->is_finite());
  // The vehicle reboots 1 s later: its boot clock restarts at 0.5 s, and is re-anchored.
  const int64_t reboot = node_at_boot + 21'000'000;
  for (uint32_t boot = 500; boot <= 3000; boot += 20) live.feed(live_frames(boot), reboot + (boot + 30) * 1000LL);
  EXPECT_EQ(live.clock_resets(), 1);
  const auto after = live.at(reboot + 2'030'000);
  ASSERT_TRUE(after.has_value() && after->is_finite());
  EXPECT_NEAR(after->attitude.yaw_deg, 20.0, 0.05);
}

TEST(Mavlink, BadFilesAreClearErrors) {
  EXPECT_FALSE(read_tlog("/nonexistent.tlog").ok());
  testing::TempDir dir("mavlink");
  auto r = read_tlog(dir.write("text.tlog", "this is not a telemetry log\n"));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("no MAVLink frame"), std::string::npos);
}

}  // namespace
}  // namespace skystitch::mavlink
