#include "skystitch/offline/importer.h"

#include <cmath>
#include <filesystem>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "skystitch/io/data_stream.h"
#include "skystitch/io/recorded_scene.h"
#include "skystitch/io/video.h"
#include "skystitch/klv/st0601.h"
#include "skystitch/sensor/dji_srt.h"
#include "skystitch/sensor/exif.h"
#include "skystitch/sensor/mavlink.h"
#include "skystitch/sensor/misb.h"
#include "skystitch/util/testing.h"

namespace skystitch {
namespace {

namespace fs = std::filesystem;

std::string shared(const std::string& rel) { return testing::shared_data_dir() + "/" + rel; }

ImportOptions quiet() {
  ImportOptions o;
  o.progress = false;
  return o;
}

// The imported scene as the stitcher will open it.
std::vector<TelemetrySample> rows_of(const std::string& scene, size_t uav = 0) {
  auto r = RecordedScene::open(scene);
  EXPECT_TRUE(r.ok()) << r.status().message();
  if (!r.ok() || r->uavs().size() <= uav) return {};
  return r->uavs()[uav].telemetry;
}

// A small video of `frames` frames at 10 Hz, optionally with KLV units per frame.
std::string write_video(const testing::TempDir& dir, int frames, const std::vector<std::vector<uint8_t>>& klv = {}) {
  VideoWriterOptions w;
  w.fps = 10;
  w.gop = 10;
  w.klv_stream = !klv.empty();
  const std::string path = dir.file(klv.empty() ? "clip.mp4" : "clip.ts");
  auto writer = VideoWriter::open(path, 64, 48, w);
  EXPECT_TRUE(writer.ok()) << writer.status().message();
  for (int k = 0; k < frames; ++k) {
    cv::Mat bgr(48, 64, CV_8UC3, cv::Scalar(20 + 5 * k, 80, 160));
    cv::circle(bgr, {10 + k, 24}, 6, cv::Scalar(255, 255, 255), -1);
    if (klv.empty()) EXPECT_TRUE((*writer)->write(bgr).ok());
    else EXPECT_TRUE((*writer)->write(bgr, klv[static_cast<size_t>(k)]).ok());
  }
  EXPECT_TRUE((*writer)->close().ok());
  return path;
}

TEST(Import, AphillEg0104VideoBecomesAScene) {
  const std::string path = shared("klv/aphill_short.ts");
  if (!fs::exists(path)) GTEST_SKIP() << path << " is absent (../shared/data not beside the checkout)";
  testing::TempDir dir("import_aphill");
  auto r = import_scene(path, dir.file("scene"), quiet());
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->kind, "klv");
  const auto rows = rows_of(dir.file("scene"));
  ASSERT_EQ(static_cast<int64_t>(rows.size()), r->frames);
  EXPECT_EQ(r->frames, 48);                 // 1.6 s at 29.97 Hz (ffprobe -count_frames)
  EXPECT_EQ(r->frames_without_telemetry, 0);
  const TelemetrySample& t = rows.back();
  ASSERT_TRUE(t.is_finite());
  EXPECT_NEAR(t.lat_deg, 38.25, 0.01);
  EXPECT_NEAR(t.lon_deg, -77.37, 0.01);
  EXPECT_NEAR(t.alt_agl_m, 1054.4, 5.0);   // the sensor's altitude over ground at about 0 m
  EXPECT_EQ(t.gimbal.mode, GimbalMode::kAbsolute);
  EXPECT_NEAR(t.gimbal.pitch_deg, -37.0, 1.0);
  for (size_t k = 1; k < rows.size(); ++k) ASSERT_GT(rows[k].t_us, rows[k - 1].t_us);
  auto scene = RecordedScene::open(dir.file("scene"));
  ASSERT_TRUE(scene.ok());
  const CameraIntrinsics& c = scene->uavs()[0].calibration.intrinsics;
  EXPECT_EQ(c.width, 720);
  // 0.8 degrees across 720 px: f = 360 / tan(0.4 deg).
  EXPECT_NEAR(c.camera_matrix(0, 0), 360.0 / std::tan(0.4 * M_PI / 180.0), 1.0);
}

// h264_klv.ts carries its ST 0601 units without time stamps (asynchronous metadata): each unit
// belongs to the frame that follows it in the multiplex, so frame k gets the k-th unit's values.
TEST(Import, AsynchronousKlvUnitsTakeTheFrameThatFollowsThem) {
  const std::string path = shared("klv/h264_klv.ts");
  if (!fs::exists(path)) GTEST_SKIP() << path << " is absent (../shared/data not beside the checkout)";
  auto stream = read_data_stream(path);
  ASSERT_TRUE(stream.ok()) << stream.status().message();
  std::vector<double> unit_lat;  // the sensor latitude of each data packet, in multiplex order
  for (const DataPacket& d : stream->packets) {
    ASSERT_EQ(d.pts_us, -1) << "the file was expected to carry asynchronous metadata";
    for (const klv::Packet& p : klv::split_packets(d.bytes)) {
      bool refused = false;
      const auto v = view_from_packet(p, std::span<const uint8_t>(d.bytes).subspan(p.offset, p.size()), &refused);
      if (v && v->sensor) unit_lat.push_back(v->sensor->lat_deg);
    }
  }
  testing::TempDir dir("import_async_klv");
  auto r = import_scene(path, dir.file("scene"), quiet());
  ASSERT_TRUE(r.ok()) << r.status().message();
  const auto rows = rows_of(dir.file("scene"));
  ASSERT_EQ(rows.size(), 30u);
  ASSERT_EQ(unit_lat.size(), rows.size());
  EXPECT_EQ(r->frames_without_telemetry, 0);
  EXPECT_EQ(r->frames_held, 0);
  int distinct = 0;
  for (size_t k = 0; k < rows.size(); ++k) {
    EXPECT_NEAR(rows[k].lat_deg, unit_lat[k], 1e-9) << "frame " << k;
    distinct += k > 0 && rows[k].lat_deg != rows[k - 1].lat_deg;
  }
  EXPECT_GT(distinct, 20);  // the units differ, so a frame holding another's unit would show
  // No calibration given: the camera comes from the units' fields of view.
  auto scene = RecordedScene::open(dir.file("scene"));
  ASSERT_TRUE(scene.ok());
  EXPECT_EQ(scene->uavs()[0].calibration.intrinsics.width, 160);
  EXPECT_GT(scene->uavs()[0].calibration.intrinsics.camera_matrix(0, 0), 0.0);
}

TEST(Import, St0601UnitsWithBadChecksumsAreRefusedNeverRead) {
  testing::TempDir dir("import_klv");
  std::vector<std::vector<uint8_t>> units;
  for (int k = 0; k < 20; ++k) {
    klv::Uas0601 m;
    m.precision_time_us = 1700000000000000ULL + 100000ULL * k;
    m.platform_heading_deg = 90.0;
    m.platform_pitch_deg = 0.0;
    m.platform_roll_deg = 0.0;
    m.sensor_latitude_deg = 50.0 + 0.0001 * k;
    m.sensor_longitude_deg = 8.0;
    m.sensor_altitude_m = 500.0;
    m.sensor_hfov_deg = 40.0;
    m.sensor_vfov_deg = 30.0;
    m.sensor_relative_azimuth_deg = 0.0;
    m.sensor_relative_elevation_deg = -90.0;
    m.slant_range_m = 400.0;
    std::vector<uint8_t> packet = klv::encode_0601(m);
    if (k % 5 == 3) packet[packet.size() / 2] ^= 0x40;  // damaged: its checksum fails
    units.push_back(packet);
  }
  const std::string video = write_video(dir, 20, units);
  auto r = import_scene(video, dir.file("scene"), quiet());
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->frames, 20);
  EXPECT_EQ(r->frames_held, 4);  // frames 3, 8, 13, 18 keep the unit before theirs
  const auto rows = rows_of(dir.file("scene"));
  ASSERT_EQ(rows.size(), 20u);
  for (int k = 0; k < 20; ++k) {
    const int source = k % 5 == 3 ? k - 1 : k;
    EXPECT_NEAR(rows[k].lat_deg, 50.0 + 0.0001 * source, 1e-7) << k;
    EXPECT_NEAR(rows[k].alt_agl_m, 400.0, 0.5) << k;  // 500 m up, the line of sight ends 400 m down
    EXPECT_NEAR(rows[k].gimbal.pitch_deg, -90.0, 1e-3);
  }
  EXPECT_EQ(rows[0].t_us, 1700000000000000LL);
  bool warned = false;
  for (const auto& w : r->warnings) warned |= w.find("4 KLV units refused") != std::string::npos;
  EXPECT_TRUE(warned);
}

TEST(Import, VideoPlusSrtTakesEachFramesRecord) {
  const std::string srt = shared("dji_srt/p4_rtk.SRT");
  if (!fs::exists(srt)) GTEST_SKIP() << srt << " is absent (../shared/data not beside the checkout)";
  testing::TempDir dir("import_srt");
  ImportOptions o = quiet();
  o.srt_path = srt;
  o.hfov_deg = 70.0;
  auto r = import_scene(write_video(dir, 30), dir.file("scene"), o);
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->kind, "srt");
  auto track = read_dji_srt(srt);
  ASSERT_TRUE(track.ok());
  const auto rows = rows_of(dir.file("scene"));
  ASSERT_EQ(rows.size(), 30u);
  for (size_t k = 0; k < rows.size(); ++k) {
    const auto rec = track->at(static_cast<int64_t>(k) * 100000);
    ASSERT_TRUE(rec && rec->lat_deg);
    EXPECT_NEAR(rows[k].lat_deg, *rec->lat_deg, 1e-9);
    EXPECT_NEAR(rows[k].lon_deg, *rec->lon_deg, 1e-9);
    EXPECT_NEAR(rows[k].alt_agl_m, *rec->height_m, 1e-4);
    EXPECT_NEAR(rows[k].attitude.yaw_deg, rec->airframe->yaw_deg, 1e-4);
    EXPECT_EQ(rows[k].gimbal.mode, GimbalMode::kAbsolute);
    EXPECT_NEAR(rows[k].gimbal.pitch_deg, rec->gimbal->pitch_deg, 1e-4);
  }
  // Without a camera: a clear error before anything is half written.
  ImportOptions no_camera = quiet();
  no_camera.srt_path = srt;
  auto e = import_scene(write_video(dir, 5), dir.file("scene2"), no_camera);
  ASSERT_FALSE(e.ok());
  EXPECT_NE(e.status().message().find("--hfov"), std::string::npos) << e.status().message();
}

TEST(Import, VideoPlusTlogWithATimeOffset) {
  const std::string tlog = shared("mavlink/ardusub_small.tlog");
  if (!fs::exists(tlog)) GTEST_SKIP() << tlog << " is absent (../shared/data not beside the checkout)";
  testing::TempDir dir("import_tlog");
  ImportOptions o = quiet();
  o.tlog_path = tlog;
  o.hfov_deg = 60.0;
  o.time_offset_s = 30.0;
  auto r = import_scene(write_video(dir, 20), dir.file("scene"), o);
  ASSERT_TRUE(r.ok()) << r.status().message();
  auto log = mavlink::read_tlog(tlog);
  ASSERT_TRUE(log.ok());
  const auto& a = log->attitudes.front();
  const int64_t start = log->unix_us(a.sysid, a.boot_ms, a.time_us) + 30000000;
  const auto rows = rows_of(dir.file("scene"));
  ASSERT_EQ(rows.size(), 20u);
  const auto expected = mavlink::telemetry_at(*log, {start, start + 1900000});
  EXPECT_EQ(rows[0].t_us, start);
  EXPECT_NEAR(rows[0].attitude.yaw_deg, expected[0].attitude.yaw_deg, 1e-4);
  EXPECT_NEAR(rows[19].attitude.pitch_deg, expected[1].attitude.pitch_deg, 1e-4);
  EXPECT_NEAR(rows[19].lat_deg, expected[1].lat_deg, 1e-9);
}

// Three survey photos: as sources (one frame each, one instant) and as a sequence; a photo of
// another size in a sequence is refused by name.
TEST(Import, PhotoFoldersAsSourcesOrAsASequence) {
  const std::string images = shared("brighton_beach/images");
  if (!fs::exists(images)) GTEST_SKIP() << images << " is absent (../shared/data not beside the checkout)";
  testing::TempDir dir("import_photos");
  fs::create_directories(dir.file("photos"));
  for (const char* name : {"DJI_0018.JPG", "DJI_0019.JPG", "DJI_0020.JPG"})
    fs::copy_file(images + "/" + name, dir.file("photos") + "/" + name);
  ImportOptions o = quiet();
  o.as_sources = true;
  auto r = import_scene(dir.file("photos"), dir.file("sources"), o);
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->sources, 3);
  auto scene = RecordedScene::open(dir.file("sources"));
  ASSERT_TRUE(scene.ok()) << scene.status().message();
  ASSERT_EQ(scene->uavs().size(), 3u);
  for (size_t k = 0; k < 3; ++k) {
    const auto meta = read_photo_metadata(dir.file("photos") + "/DJI_00" + std::to_string(18 + k) + ".JPG");
    ASSERT_TRUE(meta.ok());
    const TelemetrySample& t = scene->uavs()[k].telemetry[0];
    EXPECT_NEAR(t.lat_deg, *meta->lat_deg, 1e-9);
    EXPECT_NEAR(t.alt_agl_m, *meta->relative_altitude_m, 1e-4);
    EXPECT_EQ(t.t_us, scene->uavs()[0].telemetry[0].t_us);  // one instant
    EXPECT_EQ(scene->uavs()[k].calibration.intrinsics.width, 4000);
  }
  o.as_sources = false;
  auto seq = import_scene(dir.file("photos"), dir.file("sequence"), o);
  ASSERT_TRUE(seq.ok()) << seq.status().message();
  const auto rows = rows_of(dir.file("sequence"));
  ASSERT_EQ(rows.size(), 3u);
  EXPECT_GT(rows[1].t_us, rows[0].t_us);  // capture order, 7 s apart
  // A smaller photo in the folder.
  cv::Mat small;
  cv::resize(cv::imread(images + "/DJI_0021.JPG"), small, cv::Size(2000, 1124));
  cv::imwrite(dir.file("photos") + "/small.jpg", small);
  auto mixed = import_scene(dir.file("photos"), dir.file("mixed"), o);
  ASSERT_FALSE(mixed.ok());
  EXPECT_NE(mixed.status().message().find("small.jpg"), std::string::npos) << mixed.status().message();
  EXPECT_FALSE(import_scene(dir.file("nothing"), dir.file("x"), o).ok());
}

}  // namespace
}  // namespace skystitch
