// The UAV node (`skystitch uav`): what it sends is H.264 + KLV in MPEG-TS that decodes back to the
// scene's telemetry, its features and its flow.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <map>

#include "skystitch/feature/feature_set.h"
#include "skystitch/io/data_stream.h"
#include "skystitch/klv/st0601.h"
#include "skystitch/klv/uav_set.h"
#include "skystitch/io/video.h"
#include "skystitch/live/receiver.h"
#include "skystitch/live/uav_stream.h"
#include "skystitch/net/uav_link.h"
#include "skystitch/sim/testing.h"
#include "skystitch/station/uav_node.h"
#include "skystitch/util/clock.h"
#include "skystitch/util/testing.h"
#include "skystitch/sensor/telemetry.h"

namespace skystitch {
namespace {

class UavStream : public ::testing::Test {
 protected:
  void SetUp() override {
    SimulatorOptions o = testing::one_uav_options(320, 256, false);
    o.formation.cols = 2;
    o.formation.overlap = 0.6;
    o.seconds = 0.5;
    scene_ = (dir_.path() / "scene").string();
    testing::simulate(o, scene_);
  }
  UavStreamOptions fast() const {
    UavStreamOptions o;
    o.realtime = false;
    o.progress = false;
    return o;
  }
  testing::TempDir dir_{"uav_stream"};
  std::string scene_;
};

TEST_F(UavStream, SendsEveryFrameWithItsTelemetryFeaturesAndFlow) {
  const std::string out = (dir_.path() / "uav01.ts").string();
  auto summary = stream_uav(scene_, "uav01", out, fast());
  ASSERT_TRUE(summary.ok()) << summary.status().message();
  EXPECT_EQ(summary->sent, 10);
  auto telemetry = read_telemetry_csv(scene_ + "/uav01.csv");
  ASSERT_TRUE(telemetry.ok());
  auto info = read_data_stream(out);
  ASSERT_TRUE(info.ok()) << info.status().message();
  EXPECT_EQ(info->video_streams, 1);
  EXPECT_EQ(info->data_codec, "klv");
  // Per frame (by presentation time): one ST 0601 packet, skystitch's header and the feature chunks,
  // each a data packet of its own.
  std::map<int64_t, std::vector<const DataPacket*>> by_pts;
  for (const DataPacket& d : info->packets) by_pts[d.pts_us].push_back(&d);
  ASSERT_EQ(by_pts.size(), 10u);
  size_t k = 0;
  for (const auto& [pts, packets] : by_pts) {
    ASSERT_GE(packets.size(), 3u);
    auto m = klv::decode_0601(packets[0]->bytes);
    ASSERT_TRUE(m.ok()) << m.status().message();
    const TelemetrySample& t = (*telemetry)[k];
    EXPECT_EQ(*m->precision_time_us, static_cast<uint64_t>(t.t_us));
    EXPECT_NEAR(*m->sensor_latitude_deg, t.lat_deg, 1e-7);
    EXPECT_NEAR(*m->sensor_longitude_deg, t.lon_deg, 1e-7);
    EXPECT_NEAR(*m->platform_roll_deg, t.attitude.roll_deg, 0.002);
    EXPECT_NEAR(*m->platform_pitch_deg, t.attitude.pitch_deg, 0.001);
    EXPECT_GT(*m->sensor_hfov_deg, *m->sensor_vfov_deg);  // 320 x 256
    EXPECT_EQ(*m->mission_id, "uav01");
    auto u = klv::decode_uav_set(packets[1]->bytes);
    ASSERT_TRUE(u.ok()) << u.status().message();
    EXPECT_EQ(u->frame, static_cast<int64_t>(k));
    EXPECT_EQ(u->chunk_index, klv::UavSet::kHeaderChunk);
    EXPECT_EQ(u->chunk_count, static_cast<int>(packets.size()) - 2);
    EXPECT_GT(u->wall_us, 1'600'000'000'000'000u);  // a wall-clock time (after 2020)
    size_t features = 0;
    for (size_t c = 2; c < packets.size(); ++c) {
      EXPECT_LE(packets[c]->bytes.size(), 4u * 184u - 14u) << "a chunk fits four transport packets";
      auto chunk = klv::decode_uav_set(packets[c]->bytes);
      ASSERT_TRUE(chunk.ok()) << chunk.status().message();
      EXPECT_EQ(chunk->chunk_index, static_cast<int>(c) - 2);
      auto f = deserialize_features(chunk->features);
      ASSERT_TRUE(f.ok()) << f.status().message();
      features += f->size();
    }
    EXPECT_GT(features, 50u);
    if (k == 0) {
      EXPECT_FALSE(u->flow_valid);
    } else {
      EXPECT_TRUE(u->flow_valid);
      EXPECT_EQ(u->flow_from_frame, static_cast<int64_t>(k) - 1);
      EXPECT_GT(u->flow_inliers, 20u);
    }
    ++k;
  }
}

// What the ground station gets back from the stream is exactly what the UAV computed: the same
// feature bytes and flow as a node run here on the recording, and the telemetry rows unrounded.
TEST_F(UavStream, TheReceivingSideRecoversTheNodesPacketsExactly) {
  const std::string out = (dir_.path() / "uav00.ts").string();
  ASSERT_TRUE(stream_uav(scene_, "uav00", out, fast()).ok());
  auto telemetry = read_telemetry_csv(scene_ + "/uav00.csv");
  ASSERT_TRUE(telemetry.ok());
  auto recording = VideoReader::open(scene_ + "/uav00.mp4");
  auto link = VideoReader::open(out);
  ASSERT_TRUE(recording.ok() && link.ok());
  EXPECT_TRUE((*link)->has_klv_stream());
  UavNodeOptions no;
  no.compute_flow = true;
  UavNode local(no);
  cv::Mat original, received;
  std::vector<std::vector<uint8_t>> klv;
  int frames = 0;
  int64_t index = -1;
  while ((*recording)->read(&original, &index)) {
    ASSERT_TRUE((*link)->read(&received, nullptr, nullptr, &klv)) << "frame " << index;
    const TelemetrySample& t = (*telemetry)[static_cast<size_t>(index)];
    const FramePacket expected = local.process(index, original, t);
    auto got = packet_from_link(received, klv, 0.0);
    ASSERT_TRUE(got.ok()) << got.status().message();
    EXPECT_EQ(got->frame, index);
    EXPECT_EQ(got->t_us, t.t_us);
    EXPECT_EQ(got->features, expected.features);
    EXPECT_EQ(got->flow.valid, expected.flow.valid);
    if (expected.flow.valid) {
      EXPECT_EQ(got->flow.from_frame, expected.flow.from_frame);
      EXPECT_EQ(got->flow.now_from_prev, expected.flow.now_from_prev);
    }
    EXPECT_EQ(got->telemetry.lat_deg, t.lat_deg);
    EXPECT_EQ(got->telemetry.alt_agl_m, t.alt_agl_m);
    EXPECT_EQ(got->telemetry.attitude.yaw_deg, t.attitude.yaw_deg);
    EXPECT_EQ(got->image.size(), original.size());
    ++frames;
  }
  EXPECT_EQ(frames, 10);
  // A frame without its KLV is refused with a reason. A damaged chunk is dropped alone, the rest of
  // the frame kept; with every skystitch packet and the ST 0601 packet damaged the frame is refused.
  EXPECT_FALSE(packet_from_link(received, {}, 0.0).ok());
  ASSERT_GE(klv.size(), 4u);
  std::vector<std::vector<uint8_t>> bad = klv;
  bad[3][bad[3].size() / 2] ^= 0x40;
  LinkReport report;
  auto partial = packet_from_link(received, bad, 0.0, &report);
  ASSERT_TRUE(partial.ok()) << partial.status().message();
  EXPECT_EQ(report.damaged_units, 1);
  EXPECT_EQ(report.chunks_received, report.chunks_expected - 1);
  auto all = deserialize_features(packet_from_link(received, klv, 0.0)->features);
  auto some = deserialize_features(partial->features);
  ASSERT_TRUE(all.ok() && some.ok());
  EXPECT_EQ(some->size() + kDefaultFeaturesPerChunk, all->size());
  for (auto& unit : bad) unit[unit.size() / 2] ^= 0x40;
  EXPECT_FALSE(packet_from_link(received, bad, 0.0).ok());
}

// A lossy link (fault injection on the node): reading it never crashes, and damaged metadata is
// refused by its checksums, never accepted with wrong values.
TEST(UavLink, InjectedLossIsDetectedNeverMisread) {
  // 3 s, so that the stream has three key frames to recover at.
  testing::TempDir dir("uav_lossy");
  SimulatorOptions so = testing::one_uav_options(320, 256, false);
  so.seconds = 3.0;
  const std::string scene = (dir.path() / "scene").string();
  testing::simulate(so, scene);
  UavStreamOptions base;
  base.realtime = false;
  base.progress = false;
  const std::string clean_path = (dir.path() / "clean.ts").string(), lossy_path = (dir.path() / "lossy.ts").string();
  ASSERT_TRUE(stream_uav(scene, "uav00", clean_path, base).ok());
  UavStreamOptions o = base;
  o.drop_share = 0.03;
  o.corrupt_share = 0.02;
  auto lossy = stream_uav(scene, "uav00", lossy_path, o);
  ASSERT_TRUE(lossy.ok()) << lossy.status().message();
  ASSERT_GT(lossy->transport_packets, 100);
  EXPECT_NEAR(static_cast<double>(lossy->transport_dropped) / lossy->transport_packets, 0.03, 0.02);
  EXPECT_NEAR(static_cast<double>(lossy->transport_corrupted) / lossy->transport_packets, 0.02, 0.015);
  // The clean stream's packets, by frame.
  std::map<int64_t, FramePacket> truth;
  {
    auto r = VideoReader::open(clean_path);
    ASSERT_TRUE(r.ok());
    cv::Mat img;
    std::vector<std::vector<uint8_t>> klv;
    while ((*r)->read(&img, nullptr, nullptr, &klv)) {
      auto p = packet_from_link(img, klv, 0.0);
      ASSERT_TRUE(p.ok()) << p.status().message();
      truth[p->frame] = *p;
    }
  }
  ASSERT_EQ(truth.size(), 60u);
  auto r = VideoReader::open(lossy_path);
  ASSERT_TRUE(r.ok()) << r.status().message();
  cv::Mat img;
  std::vector<std::vector<uint8_t>> klv;
  int frames = 0, accepted = 0, refused = 0, with_features = 0;
  size_t features_received = 0, features_sent = 0;
  while ((*r)->read(&img, nullptr, nullptr, &klv)) {
    ++frames;
    auto p = packet_from_link(img, klv, 0.0);
    if (!p.ok()) {
      if (refused < 3) std::printf("refused: %s (%zu units)\n", p.status().message().c_str(), klv.size());
      ++refused;
      continue;
    }
    ++accepted;
    ASSERT_TRUE(truth.count(p->frame)) << p->frame;
    const FramePacket& want = truth[p->frame];
    // Telemetry: exactly the node's (its header arrived) or ST 0601's rounding of it.
    EXPECT_NEAR(p->telemetry.lat_deg, want.telemetry.lat_deg, 1e-6);
    EXPECT_NEAR(p->telemetry.alt_agl_m, want.telemetry.alt_agl_m, 0.5);
    auto sent = deserialize_features(want.features);
    ASSERT_TRUE(sent.ok());
    features_sent += sent->size();
    if (p->features.empty()) continue;
    ++with_features;
    // The features that arrived are the node's, in its order, with whole chunks missing: never altered.
    auto got = deserialize_features(p->features);
    ASSERT_TRUE(got.ok()) << got.status().message();
    features_received += got->size();
    size_t j = 0;
    for (size_t i = 0; i < got->size(); ++i) {
      while (j < sent->size() && (sent->keypoints[j].x != got->keypoints[i].x || sent->keypoints[j].y != got->keypoints[i].y ||
                                  cv::norm(sent->descriptors.row(static_cast<int>(j)), got->descriptors.row(static_cast<int>(i)),
                                           cv::NORM_HAMMING) != 0))
        ++j;
      ASSERT_LT(j, sent->size()) << "frame " << p->frame << ": feature " << i << " is not one the node sent";
      ++j;
    }
  }
  const double share = static_cast<double>(features_received) / std::max<size_t>(1, features_sent);
  std::printf("[ lossy link ] %d frames decoded, metadata accepted %d (%d with features), refused %d; %.1f%% of the "
              "features of accepted frames arrived\n",
              frames, accepted, with_features, refused, 100.0 * share);
  EXPECT_GT(frames, 30);  // a key frame lost costs its whole GOP of pictures
  // Chunks of four transport packets at 5 % loss: about 80 % arrive (whole-frame packets: none).
  EXPECT_GT(accepted, frames * 8 / 10);
  EXPECT_GT(share, 0.6);
}

TEST_F(UavStream, MaxRateDropsFramesByCaptureTimeAndErrorsNameWhatIsWrong) {
  UavStreamOptions o = fast();
  o.max_rate_fps = 5.0;  // every 4th frame of 20 fps
  auto summary = stream_uav(scene_, "uav00", (dir_.path() / "slow.ts").string(), o);
  ASSERT_TRUE(summary.ok()) << summary.status().message();
  EXPECT_EQ(summary->sent, 3);
  EXPECT_EQ(summary->dropped_rate, 7);
  auto bad = stream_uav(scene_, "uav07", (dir_.path() / "x.ts").string(), fast());
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("uav00, uav01"), std::string::npos) << bad.status().message();
  auto no_scene = stream_uav((dir_.path() / "nothing").string(), "uav00", (dir_.path() / "x.ts").string(), fast());
  ASSERT_FALSE(no_scene.ok());
  EXPECT_NE(no_scene.status().message().find("scene.json"), std::string::npos) << no_scene.status().message();
}

// Third-party senders: plain MPEG-TS with MISB metadata and no skystitch packets. The link decodes
// their telemetry only where the receiver allows it (a stream that never carried skystitch
// packets); the receiver numbers the frames, times them by the video clock from the first time
// stamp, and computes features and flow as a node would.
TEST(UavLink, ThirdPartyMisbPicturesBecomeTelemetryOnlyPackets) {
  const std::string dir = testing::shared_data_dir() + "/klv/";
  if (!std::filesystem::exists(dir + "aphill_short.ts")) GTEST_SKIP() << dir << " is absent (../shared/data not beside the checkout)";
  struct Case {
    const char* file;
    double lat, lon;  // where its sensor is
  };
  // EG 0104 from a real Predator flight over Fort A.P. Hill, Virginia (H.264 and MPEG-2), and the
  // shared ST 0601 file, whose metadata comes without time stamps (asynchronous): each unit takes
  // the picture that follows it.
  for (const Case& c : {Case{"aphill_short.ts", 38.1, -77.3}, Case{"aphill_klv_10s.ts", 38.1, -77.3},
                        Case{"h264_klv.ts", 60.18, 128.43}}) {
    auto reader = VideoReader::open(dir + c.file);
    ASSERT_TRUE(reader.ok()) << reader.status().message();
    cv::Mat image;
    std::vector<std::vector<uint8_t>> units;
    int third_party = 0, with_units = 0;
    while ((*reader)->read(&image, nullptr, nullptr, &units)) {
      if (units.empty()) continue;
      ++with_units;
      EXPECT_FALSE(packet_from_link(image, units, 0.0).ok()) << c.file;  // not allowed: refused as before
      LinkReport report;
      auto p = packet_from_link(image, units, 0.0, &report, true);
      if (!p.ok()) continue;
      EXPECT_TRUE(report.third_party);
      EXPECT_EQ(p->frame, -1);
      EXPECT_TRUE(p->features.empty());
      EXPECT_NEAR(p->telemetry.lat_deg, c.lat, 0.2) << c.file;
      EXPECT_NEAR(p->telemetry.lon_deg, c.lon, 0.2) << c.file;
      EXPECT_GT(p->t_us, 946684800000000LL) << c.file;  // after 2000
      ++third_party;
    }
    EXPECT_GT(with_units, 0) << c.file;
    EXPECT_GE(third_party, with_units * 9 / 10) << c.file;
  }
  // The receiver on the real EG 0104 video: every picture a packet with features computed here.
  SteadyClock clock;
  Receiver r({"uav00", dir + "aphill_short.ts"}, ReceiverOptions{}, clock, [] {});
  r.start();
  std::vector<Arrival> got;
  while (got.size() < 40) {
    auto a = r.queue().pop_for(std::chrono::seconds(20));
    if (!a) break;
    got.push_back(std::move(*a));
  }
  r.stop();
  ASSERT_GE(got.size(), 40u);
  for (size_t k = 0; k < got.size(); ++k) {
    const FramePacket& p = got[k].packet;
    EXPECT_TRUE(p.features_at_ground);
    EXPECT_EQ(p.frame, static_cast<int64_t>(k));
    auto f = deserialize_features(p.features);
    ASSERT_TRUE(f.ok());
    EXPECT_GT(f->size(), 200u);
    if (k > 0) {
      EXPECT_NEAR(static_cast<double>(p.t_us - got[k - 1].packet.t_us), 1e6 / 29.97, 1500.0);  // its video clock
      EXPECT_TRUE(p.flow.valid);
    }
  }
  EXPECT_GE(r.status().counts.third_party, static_cast<int64_t>(got.size()));
}

}  // namespace
}  // namespace skystitch
