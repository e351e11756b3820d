// The UAV node (`skystitch uav`): what it sends is H.264 + KLV in MPEG-TS that decodes back to the
// scene's telemetry, its features and its flow.
#include <gtest/gtest.h>

#include <cmath>
#include <map>

#include "skystitch/feature/feature_set.h"
#include "skystitch/io/data_stream.h"
#include "skystitch/klv/st0601.h"
#include "skystitch/klv/uav_set.h"
#include "skystitch/io/video.h"
#include "skystitch/pipeline/testing.h"
#include "skystitch/pipeline/uav_link.h"
#include "skystitch/pipeline/uav_stream.h"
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
  ASSERT_EQ(info->packets.size(), 10u);
  for (size_t k = 0; k < info->packets.size(); ++k) {
    const std::vector<uint8_t>& bytes = info->packets[k].bytes;
    std::string error;
    const auto units = klv::split_packets(bytes, &error);
    ASSERT_EQ(units.size(), 2u) << error;
    auto m = klv::decode_0601(std::span<const uint8_t>(bytes).subspan(units[0].offset, units[0].size()));
    ASSERT_TRUE(m.ok()) << m.status().message();
    const TelemetrySample& t = (*telemetry)[k];
    EXPECT_EQ(*m->precision_time_us, static_cast<uint64_t>(t.t_us));
    EXPECT_NEAR(*m->sensor_latitude_deg, t.lat_deg, 1e-7);
    EXPECT_NEAR(*m->sensor_longitude_deg, t.lon_deg, 1e-7);
    EXPECT_NEAR(*m->platform_roll_deg, t.attitude.roll_deg, 0.002);
    EXPECT_NEAR(*m->platform_pitch_deg, t.attitude.pitch_deg, 0.001);
    EXPECT_GT(*m->sensor_hfov_deg, *m->sensor_vfov_deg);  // 320 x 256
    auto u = klv::decode_uav_set(std::span<const uint8_t>(bytes).subspan(units[1].offset, units[1].size()));
    ASSERT_TRUE(u.ok()) << u.status().message();
    EXPECT_EQ(u->frame, static_cast<int64_t>(k));
    auto features = deserialize_features(u->features);
    ASSERT_TRUE(features.ok()) << features.status().message();
    EXPECT_GT(features->size(), 50u);
    if (k == 0) {
      EXPECT_FALSE(u->flow_valid);
    } else {
      EXPECT_TRUE(u->flow_valid);
      EXPECT_EQ(u->flow_from_frame, static_cast<int64_t>(k) - 1);
      EXPECT_GT(u->flow_inliers, 20u);
    }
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
  std::vector<uint8_t> klv;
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
    EXPECT_EQ(got->flow_valid, expected.flow_valid);
    if (expected.flow_valid) {
      EXPECT_EQ(got->flow_from_frame, expected.flow_from_frame);
      EXPECT_EQ(got->flow_now_from_prev, expected.flow_now_from_prev);
    }
    EXPECT_EQ(got->telemetry.lat_deg, t.lat_deg);
    EXPECT_EQ(got->telemetry.alt_agl_m, t.alt_agl_m);
    EXPECT_EQ(got->telemetry.attitude.yaw_deg, t.attitude.yaw_deg);
    EXPECT_EQ(got->image.size(), original.size());
    ++frames;
  }
  EXPECT_EQ(frames, 10);
  // A frame without its KLV, or with damaged KLV, is refused with a reason.
  EXPECT_FALSE(packet_from_link(received, {}, 0.0).ok());
  std::vector<uint8_t> bad = klv;
  bad[bad.size() / 2] ^= 0x40;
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
    std::vector<uint8_t> klv;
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
  std::vector<uint8_t> klv;
  int frames = 0, accepted = 0, refused = 0;
  while ((*r)->read(&img, nullptr, nullptr, &klv)) {
    ++frames;
    auto p = packet_from_link(img, klv, 0.0);
    if (!p.ok()) {
      ++refused;
      continue;
    }
    ++accepted;
    ASSERT_TRUE(truth.count(p->frame)) << p->frame;
    EXPECT_EQ(p->features, truth[p->frame].features);
    EXPECT_EQ(p->telemetry.lat_deg, truth[p->frame].telemetry.lat_deg);
  }
  std::printf("[ lossy link ] %d frames decoded, metadata accepted %d, refused %d\n", frames, accepted, refused);
  EXPECT_GT(frames, 0);
  EXPECT_GT(refused, 0);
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

}  // namespace
}  // namespace skystitch
