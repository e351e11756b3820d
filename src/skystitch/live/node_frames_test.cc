// A UAV node on real inputs without a scene: a video with its own KLV, a video plus a DJI SRT file,
// a video plus live MAVLink over UDP. What it sends decodes back to the telemetry of the source.
#include "skystitch/live/node_frames.h"

#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <thread>

#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <opencv2/imgproc.hpp>

#include "skystitch/io/video.h"
#include "skystitch/live/uav_stream.h"
#include "skystitch/net/uav_link.h"
#include "skystitch/sensor/dji_srt.h"
#include "skystitch/sensor/mavlink.h"
#include "skystitch/sensor/misb.h"
#include "skystitch/util/testing.h"
#include "skystitch/util/timer.h"

namespace skystitch {
namespace {

namespace fs = std::filesystem;

UavStreamOptions fast() {
  UavStreamOptions o;
  o.realtime = false;
  o.progress = false;
  return o;
}

// What a node sent, frame by frame, as the ground station reads it.
struct Received {
  std::vector<FramePacket> packets;
  std::vector<LinkReport> reports;
};
Received read_link(const std::string& path) {
  Received out;
  auto reader = VideoReader::open(path);
  EXPECT_TRUE(reader.ok()) << reader.status().message();
  if (!reader.ok()) return out;
  cv::Mat image;
  std::vector<std::vector<uint8_t>> units;
  while ((*reader)->read(&image, nullptr, nullptr, &units)) {
    LinkReport r;
    auto p = packet_from_link(image, units, 0.0, &r);
    EXPECT_TRUE(p.ok()) << p.status().message();
    if (!p.ok()) continue;
    out.packets.push_back(*p);
    out.reports.push_back(r);
  }
  return out;
}

// A textured clip of `frames` frames at 10 Hz, 320x240.
std::string write_clip(const testing::TempDir& dir, int frames) {
  VideoWriterOptions w;
  w.fps = 10;
  w.gop = 10;
  const std::string path = dir.file("clip.mp4");
  auto writer = VideoWriter::open(path, 320, 240, w);
  EXPECT_TRUE(writer.ok()) << writer.status().message();
  cv::RNG rng(5);
  cv::Mat texture(480, 640, CV_8UC3);
  rng.fill(texture, cv::RNG::UNIFORM, 0, 255);
  cv::GaussianBlur(texture, texture, {0, 0}, 2.0);
  for (int k = 0; k < frames; ++k)
    EXPECT_TRUE((*writer)->write(texture(cv::Rect(2 * k, k, 320, 240)).clone()).ok());
  EXPECT_TRUE((*writer)->close().ok());
  return path;
}

// aphill_short.ts (real EG 0104) played by a node with no telemetry file and no calibration: every
// frame goes out with its own metadata's position and line of sight (the gimbal, absolute), and the
// camera from the fields of view.
TEST(NodeFrames, AKlvVideoIsSentWithItsOwnMetadata) {
  const std::string path = testing::shared_data_dir() + "/klv/aphill_short.ts";
  if (!fs::exists(path)) GTEST_SKIP() << path << " is absent (../shared/data not beside the checkout)";
  testing::TempDir dir("node_klv");
  UavSource src;
  src.id = "aphill";
  src.video = path;
  auto summary = stream_uav(src, dir.file("out.ts"), fast());
  ASSERT_TRUE(summary.ok()) << summary.status().message();
  EXPECT_EQ(summary->sent, 48);
  EXPECT_EQ(summary->without_telemetry, 0);
  // The source's own metadata, frame by frame.
  std::vector<TelemetrySample> expected;
  {
    auto reader = VideoReader::open(path);
    ASSERT_TRUE(reader.ok());
    MisbTrack track;
    cv::Mat image;
    std::vector<std::vector<uint8_t>> units;
    while ((*reader)->read(&image, nullptr, nullptr, &units)) {
      track.read(units);
      ASSERT_TRUE(track.view().has_value());
      expected.push_back(telemetry_from_view(*track.view(), 0, 0));
    }
  }
  const Received got = read_link(dir.file("out.ts"));
  ASSERT_EQ(got.packets.size(), expected.size());
  for (size_t k = 0; k < got.packets.size(); ++k) {
    const TelemetrySample& t = got.packets[k].telemetry;
    EXPECT_EQ(t.lat_deg, expected[k].lat_deg) << k;
    EXPECT_EQ(t.lon_deg, expected[k].lon_deg) << k;
    EXPECT_EQ(t.alt_agl_m, expected[k].alt_agl_m) << k;
    ASSERT_EQ(t.gimbal.mode, GimbalMode::kAbsolute) << k;
    EXPECT_EQ(t.gimbal.pitch_deg, expected[k].gimbal.pitch_deg) << k;
    EXPECT_EQ(t.gimbal.yaw_deg, expected[k].gimbal.yaw_deg) << k;
    EXPECT_NEAR(got.reports[k].hfov_deg, 0.8, 0.01) << k;  // ST 0601 carries the camera it took
    if (k > 0) {
      EXPECT_NEAR(static_cast<double>(got.packets[k].t_us - got.packets[k - 1].t_us), 1e6 / 29.97, 1500.0);
    }
    auto f = deserialize_features(got.packets[k].features);
    ASSERT_TRUE(f.ok());
    EXPECT_GT(f->size(), 200u);
  }
  EXPECT_GT(got.packets.front().t_us, 1221515219000000LL);  // the stream's own time stamps (2008)
  EXPECT_LT(got.packets.front().t_us, 1221515220000000LL);
}

// A video plus the real P4 RTK SRT file (airframe and gimbal attitude): each frame carries the record
// at its video time plus the offset; without --calibration or --hfov the node says what to give.
TEST(NodeFrames, AVideoWithAnSrtFileTakesEachFramesRecord) {
  const std::string srt = testing::shared_data_dir() + "/dji_srt/p4_rtk.SRT";
  if (!fs::exists(srt)) GTEST_SKIP() << srt << " is absent (../shared/data not beside the checkout)";
  testing::TempDir dir("node_srt");
  UavSource src;
  src.id = "p4";
  src.video = write_clip(dir, 20);
  src.srt = srt;
  auto refused = stream_uav(src, dir.file("x.ts"), fast());
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.status().message().find("--hfov"), std::string::npos) << refused.status().message();
  src.hfov_deg = 73.7;
  src.time_offset_s = 0.25;
  auto summary = stream_uav(src, dir.file("out.ts"), fast());
  ASSERT_TRUE(summary.ok()) << summary.status().message();
  auto track = read_dji_srt(srt);
  ASSERT_TRUE(track.ok());
  const Received got = read_link(dir.file("out.ts"));
  ASSERT_EQ(static_cast<int64_t>(got.packets.size()), summary->sent);
  ASSERT_GE(summary->sent, 18);
  for (const FramePacket& p : got.packets) {
    const auto r = track->at(p.frame * 100000 + 250000);
    ASSERT_TRUE(r && r->lat_deg && r->airframe && r->gimbal) << p.frame;
    EXPECT_NEAR(p.telemetry.lat_deg, *r->lat_deg, 1e-12);
    EXPECT_NEAR(p.telemetry.lon_deg, *r->lon_deg, 1e-12);
    EXPECT_NEAR(p.telemetry.attitude.yaw_deg, r->airframe->yaw_deg, 1e-9);
    EXPECT_EQ(p.telemetry.gimbal.mode, GimbalMode::kAbsolute);
    EXPECT_NEAR(p.telemetry.gimbal.pitch_deg, r->gimbal->pitch_deg, 1e-9);
  }
  EXPECT_NEAR(got.reports.front().hfov_deg, 73.7, 0.01);
}

// MAVLink frames of a vehicle whose yaw turns at 20 deg/s from its boot: ATTITUDE and
// GLOBAL_POSITION_INT at its boot time `boot_ms`.
std::vector<uint8_t> vehicle_frames(uint32_t boot_ms, uint8_t seq) {
  auto put = [](std::vector<uint8_t>* p, size_t at, auto v) {
    if (p->size() < at + sizeof v) p->resize(at + sizeof v, 0);
    std::memcpy(p->data() + at, &v, sizeof v);
  };
  std::vector<uint8_t> att, gpi;
  put(&att, 0, boot_ms);
  put(&att, 4, 0.05f);
  put(&att, 8, -0.04f);
  put(&att, 12, static_cast<float>(std::remainder(20.0 * boot_ms / 1000.0, 360.0) * M_PI / 180.0));
  put(&att, 24, 0.0f);
  put(&gpi, 0, boot_ms);
  put(&gpi, 4, int32_t{473977420});
  put(&gpi, 8, int32_t{85455940});
  put(&gpi, 12, int32_t{530000});
  put(&gpi, 16, int32_t{35500});  // 35.5 m above home
  put(&gpi, 26, uint16_t{65535});
  std::vector<uint8_t> out = mavlink::encode_frame(2, seq, 1, 1, mavlink::msg::kAttitude, att);
  const auto g = mavlink::encode_frame(2, seq, 1, 1, mavlink::msg::kGlobalPositionInt, gpi);
  out.insert(out.end(), g.begin(), g.end());
  return out;
}

// A free UDP port on loopback (bound, read, released).
int free_udp_port() {
  const int fd = socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a);
  socklen_t len = sizeof a;
  getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  close(fd);
  return ntohs(a.sin_port);
}

// A video plus a vehicle sending MAVLink over UDP at 50 Hz while the node plays in real time: each
// frame goes out with the vehicle's telemetry at the frame's wall-clock time. The yaw turns at
// 20 deg/s, so a frame paired with telemetry half a second off would be 10 degrees off.
TEST(NodeFrames, AVideoWithLiveMavlinkOverUdpTakesTheTelemetryAtEachFramesTime) {
  testing::TempDir dir("node_mavlink");
  const int port = free_udp_port();
  UavSource src;
  src.id = "rov";
  src.video = write_clip(dir, 20);  // 2 s at 10 Hz
  src.mavlink = "udp://127.0.0.1:" + std::to_string(port);
  src.hfov_deg = 60.0;
  std::atomic<bool> stop{false};
  const int64_t boot_wall_us = wall_clock_us() - 5'000'000;  // the vehicle booted 5 s ago
  std::thread vehicle([&] {
    const int fd = socket(AF_INET, SOCK_DGRAM, 0);
    sockaddr_in to{};
    to.sin_family = AF_INET;
    to.sin_port = htons(static_cast<uint16_t>(port));
    to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    uint8_t seq = 0;
    while (!stop.load()) {
      const auto bytes =
          vehicle_frames(static_cast<uint32_t>((wall_clock_us() - boot_wall_us) / 1000), seq++);
      sendto(fd, bytes.data(), bytes.size(), 0, reinterpret_cast<sockaddr*>(&to), sizeof to);
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    close(fd);
  });
  UavStreamOptions o = fast();
  o.realtime = true;
  auto summary = stream_uav(src, dir.file("out.ts"), o);
  stop = true;
  vehicle.join();
  ASSERT_TRUE(summary.ok()) << summary.status().message();
  EXPECT_GE(summary->sent, 15);  // the first frames may come before the listener's first datagram
  EXPECT_EQ(summary->sent + summary->without_telemetry, 20);
  const Received got = read_link(dir.file("out.ts"));
  ASSERT_EQ(static_cast<int64_t>(got.packets.size()), summary->sent);
  double worst_yaw = 0;
  for (const FramePacket& p : got.packets) {
    const TelemetrySample& t = p.telemetry;
    EXPECT_NEAR(t.lat_deg, 47.397742, 1e-9);
    EXPECT_NEAR(t.lon_deg, 8.545594, 1e-9);
    EXPECT_NEAR(t.alt_agl_m, 35.5, 1e-9);
    EXPECT_NEAR(t.attitude.roll_deg, 0.05 * 180 / M_PI, 1e-4);
    EXPECT_NEAR(t.attitude.pitch_deg, -0.04 * 180 / M_PI, 1e-4);
    // The frame's capture time on the wall clock is the vehicle's boot time plus 5 s plus the time
    // since; the vehicle's yaw at that time, within 0.5 s (10 deg) of pairing error.
    const double yaw = std::fmod(20.0 * (p.t_us - boot_wall_us) / 1e6, 360.0);
    const double off = std::abs(std::remainder(t.attitude.yaw_deg - yaw, 360.0));
    EXPECT_LT(off, 10.0) << p.frame;
    worst_yaw = std::max(worst_yaw, off);
  }
  std::printf(
      "[ mavlink ] %lld frames sent, %lld without telemetry; yaw at most %.2f deg (%.0f ms) off the "
      "vehicle's\n",
      static_cast<long long>(summary->sent), static_cast<long long>(summary->without_telemetry), worst_yaw,
      worst_yaw / 20.0 * 1000.0);
}

}  // namespace
}  // namespace skystitch
