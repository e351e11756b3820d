#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>

#include "skystitch/io/data_stream.h"
#include "skystitch/io/video.h"
#include "skystitch/klv/klv.h"
#include "skystitch/klv/eg0104.h"
#include "skystitch/klv/st0601.h"
#include "skystitch/klv/uav_set.h"
#include "skystitch/util/testing.h"

namespace skystitch::klv {
namespace {

TEST(Klv, BerLengthsAndTagsRoundTrip) {
  for (size_t n : {size_t{0}, size_t{1}, size_t{127}, size_t{128}, size_t{255}, size_t{256}, size_t{70000}}) {
    std::vector<uint8_t> b;
    append_ber_length(n, &b);
    EXPECT_EQ(b.size(), n < 128 ? 1u : n < 256 ? 2u : n < 65536 ? 3u : 4u) << n;
    size_t pos = 0, back = 0;
    ASSERT_TRUE(read_ber_length(b, &pos, &back));
    EXPECT_EQ(back, n);
    EXPECT_EQ(pos, b.size());
  }
  for (uint64_t t : {uint64_t{1}, uint64_t{127}, uint64_t{128}, uint64_t{16383}, uint64_t{16384}}) {
    std::vector<uint8_t> b;
    append_ber_oid(t, &b);
    size_t pos = 0;
    uint64_t back = 0;
    ASSERT_TRUE(read_ber_oid(b, &pos, &back));
    EXPECT_EQ(back, t);
  }
  // 128 as BER-OID is 0x81 0x00 (ST 0107).
  std::vector<uint8_t> b;
  append_ber_oid(128, &b);
  EXPECT_EQ(b, (std::vector<uint8_t>{0x81, 0x00}));
  // Truncated inputs are refused, never read past.
  const std::vector<uint8_t> cut = {0x82, 0x01};
  size_t pos = 0, n = 0;
  EXPECT_FALSE(read_ber_length(cut, &pos, &n));
  EXPECT_EQ(read_int(std::vector<uint8_t>{0xFD, 0x3D}), -707);
}

TEST(Klv, St0601RoundTripsWithinItsQuantisation) {
  Uas0601 v;
  v.precision_time_us = 1767225600123456ULL;
  v.mission_id = "skystitch";
  v.platform_heading_deg = 159.9744;
  v.platform_pitch_deg = -0.4315;
  v.platform_roll_deg = 3.4058;
  v.sensor_latitude_deg = 1.2966;
  v.sensor_longitude_deg = 103.7764;
  v.sensor_altitude_m = 120.5;
  v.sensor_hfov_deg = 55.2;
  v.sensor_vfov_deg = 45.1;
  v.version = 17;
  v.corners_deg = std::array<double, 8>{1.30, 103.77, 1.30, 103.78, 1.29, 103.78, 1.29, 103.77};
  const std::vector<uint8_t> packet = encode_0601(v);
  auto back = decode_0601(packet);
  ASSERT_TRUE(back.ok()) << back.status().message();
  EXPECT_EQ(*back->precision_time_us, *v.precision_time_us);
  EXPECT_EQ(*back->mission_id, "skystitch");
  EXPECT_NEAR(*back->platform_heading_deg, 159.9744, 360.0 / 65535);
  EXPECT_NEAR(*back->platform_pitch_deg, -0.4315, 40.0 / 65534);
  EXPECT_NEAR(*back->platform_roll_deg, 3.4058, 100.0 / 65534);
  EXPECT_NEAR(*back->sensor_latitude_deg, 1.2966, 1e-7);
  EXPECT_NEAR(*back->sensor_longitude_deg, 103.7764, 1e-7);
  EXPECT_NEAR(*back->sensor_altitude_m, 120.5, 19900.0 / 65535);
  EXPECT_NEAR(*back->sensor_hfov_deg, 55.2, 180.0 / 65535);
  EXPECT_EQ(*back->version, 17);
  ASSERT_TRUE(back->corners_deg.has_value());
  for (int k = 0; k < 8; ++k) EXPECT_NEAR((*back->corners_deg)[k], (*v.corners_deg)[k], 1e-7) << k;
  // The checksum is the last item and covers everything before its value.
  EXPECT_EQ(packet[packet.size() - 4], 0x01);
  EXPECT_EQ(packet[packet.size() - 3], 0x02);
  // One flipped bit anywhere is caught; truncation is an error, not a crash.
  for (size_t k = 0; k < packet.size(); k += 7) {
    std::vector<uint8_t> bad = packet;
    bad[k] ^= 0x10;
    EXPECT_FALSE(decode_0601(bad).ok()) << "byte " << k;
  }
  for (size_t n = 0; n < packet.size(); n += 5)
    EXPECT_FALSE(decode_0601(std::span<const uint8_t>(packet.data(), n)).ok()) << n;
}

// The shared MISB sample: H.264 plus a KLV stream of ST 0601 packets with the standard's example
// values (ST 0601's example table).
TEST(Klv, DecodesTheSharedSt0601SampleWithTheStandardsExampleValues) {
  const std::string path = testing::shared_data_dir() + "/klv/h264_klv.ts";
  if (!std::filesystem::exists(path)) GTEST_SKIP() << path << " is absent (../shared/data not beside the checkout)";
  auto info = read_data_stream(path);
  ASSERT_TRUE(info.ok()) << info.status().message();
  EXPECT_EQ(info->video_streams, 1);
  EXPECT_EQ(info->data_codec, "klv");
  ASSERT_FALSE(info->packets.empty());
  int decoded = 0;
  for (const DataPacket& d : info->packets) {
    std::string error;
    for (const Packet& p : split_packets(d.bytes, &error)) {
      if (p.key != kUasLocalSetKey) continue;
      auto v = decode_0601(std::span<const uint8_t>(d.bytes).subspan(p.offset, p.size()));
      ASSERT_TRUE(v.ok()) << v.status().message();
      ++decoded;
      if (decoded > 1) continue;
      // The example values of ST 0601's table (within each item's quantisation).
      EXPECT_EQ(v->precision_time_us.value_or(0), 1224807209913000ULL);
      EXPECT_EQ(v->mission_id.value_or(""), "MISSION01");
      EXPECT_NEAR(v->platform_heading_deg.value_or(NAN), 159.9744, 1e-3);
      EXPECT_NEAR(v->platform_pitch_deg.value_or(NAN), -0.4315, 1e-3);
      EXPECT_NEAR(v->platform_roll_deg.value_or(NAN), 3.4058, 1e-3);
      EXPECT_NEAR(v->sensor_latitude_deg.value_or(NAN), 60.17682296, 1e-6);
      EXPECT_NEAR(v->sensor_longitude_deg.value_or(NAN), 128.42675904, 1e-6);
      EXPECT_NEAR(v->sensor_altitude_m.value_or(NAN), 14190.72, 0.2);
      EXPECT_NEAR(v->sensor_hfov_deg.value_or(NAN), 144.5713, 1e-3);
      EXPECT_NEAR(v->sensor_vfov_deg.value_or(NAN), 152.6436, 1e-3);
      EXPECT_NEAR(v->sensor_relative_azimuth_deg.value_or(NAN), 160.7192, 1e-3);
      EXPECT_NEAR(v->sensor_relative_elevation_deg.value_or(NAN), -168.7923, 1e-3);
      EXPECT_NEAR(v->sensor_relative_roll_deg.value_or(NAN), 176.8654, 1e-3);
      EXPECT_NEAR(v->slant_range_m.value_or(NAN), 68590.98, 0.01);
      EXPECT_NEAR(v->frame_center_latitude_deg.value_or(NAN), -10.5423886, 1e-6);
      EXPECT_NEAR(v->frame_center_longitude_deg.value_or(NAN), 29.1578901, 1e-6);
      EXPECT_NEAR(v->frame_center_elevation_m.value_or(NAN), 3216.04, 0.2);
      ASSERT_TRUE(v->corner_offsets_deg.has_value());
      EXPECT_NEAR((*v->corner_offsets_deg)[0], 0.0136602, 1e-5);  // 0x1750 of +-0.075 over int16
      EXPECT_NEAR(v->platform_pitch_full_deg.value_or(NAN), -0.4315, 1e-3);  // the same as tag 6
      EXPECT_NEAR(v->platform_roll_full_deg.value_or(NAN), 3.4058, 1e-3);    // the same as tag 7
      EXPECT_FALSE(v->other_tags.empty());  // the sample carries many more items, kept by tag
    }
    EXPECT_TRUE(error.empty()) << error;
  }
  EXPECT_EQ(decoded, static_cast<int>(info->packets.size()));
}

TEST(Klv, St0601PointingAndFrameItemsRoundTrip) {
  Uas0601 in;
  in.sensor_relative_azimuth_deg = 271.25;
  in.sensor_relative_elevation_deg = -63.5;
  in.sensor_relative_roll_deg = 1.5;
  in.slant_range_m = 1234.5;
  in.frame_center_latitude_deg = 50.81;
  in.frame_center_longitude_deg = -0.137;
  in.frame_center_elevation_m = 12.0;
  in.corner_offsets_deg = std::array<double, 8>{0.001, -0.002, 0.003, -0.004, -0.001, 0.002, -0.003, 0.07};
  in.platform_pitch_full_deg = -35.0;
  in.platform_roll_full_deg = 60.0;  // beyond tag 7's +-50
  auto out = decode_0601(encode_0601(in));
  ASSERT_TRUE(out.ok()) << out.status().message();
  EXPECT_NEAR(*out->sensor_relative_azimuth_deg, 271.25, 1e-6);
  EXPECT_NEAR(*out->sensor_relative_elevation_deg, -63.5, 1e-6);
  EXPECT_NEAR(*out->sensor_relative_roll_deg, 1.5, 1e-6);
  EXPECT_NEAR(*out->slant_range_m, 1234.5, 2e-3);
  EXPECT_NEAR(*out->frame_center_latitude_deg, 50.81, 1e-7);
  EXPECT_NEAR(*out->frame_center_longitude_deg, -0.137, 1e-7);
  EXPECT_NEAR(*out->frame_center_elevation_m, 12.0, 0.2);
  for (size_t k = 0; k < 8; ++k) EXPECT_NEAR((*out->corner_offsets_deg)[k], (*in.corner_offsets_deg)[k], 3e-6) << k;
  EXPECT_NEAR(*out->platform_pitch_full_deg, -35.0, 1e-6);
  EXPECT_NEAR(*out->platform_roll_full_deg, 60.0, 1e-6);
  EXPECT_TRUE(out->other_tags.empty());
}

TEST(Klv, Eg0104RoundTripsAndCountsBadItems) {
  Eg0104 in;
  in.time_us = 1221515219356000ULL;
  in.sensor_latitude_deg = 38.252336;
  in.sensor_longitude_deg = -77.366859;
  in.sensor_altitude_m = 1054.4;
  in.angle_to_north_deg = 124.57;
  in.obliquity_deg = -37.55;
  in.hfov_deg = 0.8;
  in.corners_deg = std::array<double, 8>{1, 2, 3, 4, 5, 6, 7, 8};
  std::vector<uint8_t> bytes = encode_eg0104(in);
  auto out = decode_eg0104(bytes);
  ASSERT_TRUE(out.ok()) << out.status().message();
  EXPECT_EQ(*out->time_us, *in.time_us);
  EXPECT_DOUBLE_EQ(*out->sensor_latitude_deg, 38.252336);
  EXPECT_DOUBLE_EQ(*out->angle_to_north_deg, 124.57);
  EXPECT_DOUBLE_EQ(*out->obliquity_deg, -37.55);
  EXPECT_EQ(*out->corners_deg, *in.corners_deg);
  EXPECT_FALSE(out->vfov_deg.has_value());
  EXPECT_EQ(out->bad_items, 0);
  // A registry version byte other than the one written still names the item.
  std::vector<uint8_t> other = bytes;
  size_t first_item = 16, set_length = 0;
  ASSERT_TRUE(read_ber_length(bytes, &first_item, &set_length));
  other[first_item + 7] ^= 0x0F;  // the first item's key, byte 8
  EXPECT_TRUE(decode_eg0104(other).ok());
  // Truncation is an error; a value of the wrong size is counted, not read.
  for (size_t n : {size_t{10}, size_t{17}, bytes.size() - 3}) {
    EXPECT_FALSE(decode_eg0104(std::span<const uint8_t>(bytes.data(), n)).ok()) << n;
  }
  Eg0104 one;
  one.hfov_deg = 1.0;
  std::vector<uint8_t> short_value = encode_eg0104(one);
  ASSERT_EQ(short_value[16], 16 + 1 + 8);  // the set's length: one item of 8 bytes
  short_value[16] = 16 + 1 + 2;
  short_value[16 + 1 + 16] = 2;  // the item's length: 2 bytes
  short_value.resize(short_value.size() - 6);
  auto counted = decode_eg0104(short_value);
  ASSERT_TRUE(counted.ok()) << counted.status().message();
  EXPECT_EQ(counted->bad_items, 1);
  EXPECT_FALSE(counted->hfov_deg.has_value());
}

TEST(Klv, UavSetRoundTripsAndRefusesDamage) {
  // CRC-32 check value of the IEEE polynomial.
  const std::string nine = "123456789";
  EXPECT_EQ(crc32(std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(nine.data()), nine.size())), 0xCBF43926u);
  UavSet s;
  s.frame = 1234;
  s.t_us = 1767225600050000ULL;
  for (int k = 0; k < 5000; ++k) s.features.push_back(static_cast<uint8_t>(k * 31));
  s.flow_valid = true;
  s.flow_from_frame = 1233;
  s.flow_now_from_prev = {1.001, -0.002, 3.5, 0.002, 0.999, -1.25, 1e-6, -2e-6, 1.0};
  s.flow_inliers = 287;
  s.telemetry_valid = true;
  s.telemetry = {1.2966123456789, 103.7764987654321, 20.123, 2.5, -1.25, 359.5};
  const std::vector<uint8_t> packet = encode_uav_set(s);
  auto back = decode_uav_set(packet);
  ASSERT_TRUE(back.ok()) << back.status().message();
  EXPECT_EQ(back->frame, 1234);
  EXPECT_EQ(back->t_us, s.t_us);
  EXPECT_EQ(back->features, s.features);
  EXPECT_TRUE(back->flow_valid);
  EXPECT_EQ(back->flow_from_frame, 1233);
  EXPECT_EQ(back->flow_now_from_prev, s.flow_now_from_prev);  // doubles bit-exact
  EXPECT_EQ(back->flow_inliers, 287u);
  EXPECT_TRUE(back->telemetry_valid);
  EXPECT_EQ(back->telemetry, s.telemetry);
  // Without flow the item is absent, not zero.
  s.flow_valid = false;
  auto no_flow = decode_uav_set(encode_uav_set(s));
  ASSERT_TRUE(no_flow.ok());
  EXPECT_FALSE(no_flow->flow_valid);
  // Damage anywhere and truncation are refused.
  for (size_t k = 0; k < packet.size(); k += 97) {
    std::vector<uint8_t> bad = packet;
    bad[k] ^= 0x01;
    EXPECT_FALSE(decode_uav_set(bad).ok()) << "byte " << k;
  }
  EXPECT_FALSE(decode_uav_set(std::span<const uint8_t>(packet.data(), packet.size() - 1)).ok());
  // An ST 0601 packet is not a UAV set, and the other way round.
  EXPECT_FALSE(decode_uav_set(encode_0601(Uas0601{})).ok());
  EXPECT_FALSE(decode_0601(packet).ok());
}

std::string run_command(const std::string& command) {
  std::string out;
  FILE* pipe = popen((command + " 2>&1").c_str(), "r");
  if (pipe == nullptr) return out;
  char buffer[4096];
  size_t n;
  while ((n = fread(buffer, 1, sizeof(buffer), pipe)) > 0) out.append(buffer, n);
  pclose(pipe);
  return out;
}

// H.264 with a KLV data stream in MPEG-TS, as a UAV node will send it: ffprobe (a reader we did not
// write) sees one H.264 and one KLV stream, and every KLV packet comes back with a valid checksum and
// its frame's time.
TEST(Klv, MpegTsWithKlvIsReadByFfprobeAndByUs) {
  testing::TempDir dir("klv_ts");
  const std::string path = (dir.path() / "uav.ts").string();
  VideoWriterOptions o;
  o.klv_stream = true;
  auto writer = VideoWriter::open(path, 160, 128, o);
  ASSERT_TRUE(writer.ok()) << writer.status().message();
  const int frames = 12;
  for (int k = 0; k < frames; ++k) {
    cv::Mat img(128, 160, CV_8UC3, cv::Scalar(20 * k % 255, 80, 160));
    Uas0601 v;
    v.precision_time_us = 1767225600000000ULL + 50000ULL * k;
    v.platform_heading_deg = 10.0 + k;
    v.sensor_latitude_deg = 1.2966;
    v.sensor_longitude_deg = 103.7764;
    // Both packets of a frame in one data unit, the private one as large as 1000 features' wire form.
    std::vector<uint8_t> klv = encode_0601(v);
    UavSet u;
    u.frame = k;
    u.features.assign(49000, static_cast<uint8_t>(k));
    const std::vector<uint8_t> private_set = encode_uav_set(u);
    klv.insert(klv.end(), private_set.begin(), private_set.end());
    ASSERT_TRUE((*writer)->write(img, klv).ok());
  }
  ASSERT_TRUE((*writer)->close().ok());
  const std::string probe = run_command("ffprobe -v error -show_entries stream=codec_type,codec_name -of csv=p=0 " + path);
  if (probe.find("not found") != std::string::npos) GTEST_SKIP() << "ffprobe is not installed (apt-get install ffmpeg)";
  EXPECT_NE(probe.find("h264,video"), std::string::npos) << probe;
  EXPECT_NE(probe.find("klv,data"), std::string::npos) << probe;
  auto info = read_data_stream(path);
  ASSERT_TRUE(info.ok()) << info.status().message();
  EXPECT_EQ(info->video_streams, 1);
  ASSERT_EQ(info->packets.size(), static_cast<size_t>(frames));
  for (int k = 0; k < frames; ++k) {
    const std::vector<uint8_t>& bytes = info->packets[k].bytes;
    std::string error;
    const std::vector<Packet> units = split_packets(bytes, &error);
    ASSERT_EQ(units.size(), 2u) << error;
    auto v = decode_0601(std::span<const uint8_t>(bytes).subspan(units[0].offset, units[0].size()));
    ASSERT_TRUE(v.ok()) << v.status().message();
    EXPECT_EQ(*v->precision_time_us, 1767225600000000ULL + 50000ULL * k);
    EXPECT_NEAR(*v->platform_heading_deg, 10.0 + k, 0.01);
    auto u = decode_uav_set(std::span<const uint8_t>(bytes).subspan(units[1].offset, units[1].size()));
    ASSERT_TRUE(u.ok()) << u.status().message();
    EXPECT_EQ(u->frame, k);
    EXPECT_EQ(u->features.size(), 49000u);
  }
  // Presentation times: one frame period (50 ms) apart.
  EXPECT_NEAR(static_cast<double>(info->packets[5].pts_us - info->packets[4].pts_us), 50000.0, 1.0);
}

TEST(Klv, DataStreamErrorsNameTheFile) {
  auto missing = read_data_stream("/nonexistent/stream.ts");
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.status().message().find("/nonexistent/stream.ts"), std::string::npos);
  // A file FFmpeg opens but that carries no data stream.
  auto photo = read_data_stream(testing::source_data_dir() + "/brighton_DJI_0018.jpg");
  ASSERT_FALSE(photo.ok());
  EXPECT_NE(photo.status().message().find("brighton_DJI_0018.jpg"), std::string::npos);
}

}  // namespace
}  // namespace skystitch::klv
