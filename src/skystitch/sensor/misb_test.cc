#include "skystitch/sensor/misb.h"

#include <algorithm>
#include <cmath>
#include <filesystem>

#include <gtest/gtest.h>

#include "skystitch/io/data_stream.h"
#include "skystitch/util/statistics.h"
#include "skystitch/util/testing.h"

namespace skystitch {
namespace {

struct FootprintErrors {
  int frames = 0;
  std::vector<double> corner_m;     // every corner's distance to the stream's own corner
  std::vector<double> relative;     // the same, over the footprint's diagonal
};

// Each EG 0104 packet's footprint, projected from the sensor position, the line of sight and the
// fields of view, against the corners the stream itself carries.
FootprintErrors footprint_errors(const std::string& path, NorthReference north) {
  FootprintErrors out;
  auto info = read_data_stream(path);
  EXPECT_TRUE(info.ok()) << info.status().message();
  if (!info.ok()) return out;
  for (const DataPacket& d : info->packets) {
    for (const klv::Packet& p : klv::split_packets(d.bytes)) {
      if (!klv::same_key(p.key, klv::kEg0104SetKey)) continue;
      auto m = klv::decode_eg0104(std::span<const uint8_t>(d.bytes).subspan(p.offset, p.size()));
      EXPECT_TRUE(m.ok()) << m.status().message();
      if (!m.ok()) continue;
      const MisbView view = view_from_0104(*m, north);
      if (!view.sensor || !view.corners_deg) continue;
      const LocalEnu enu({view.sensor->lat_deg, view.sensor->lon_deg, 0.0});
      const auto camera = camera_of(view, 720, 480, enu);
      const auto ground = ground_elevation(view);
      EXPECT_TRUE(camera && ground) << "frame " << out.frames << " lacks pointing, fields of view or range";
      if (!camera || !ground) continue;
      const auto footprint = project_footprint(*camera, *ground, enu);
      EXPECT_TRUE(footprint.has_value());
      if (!footprint) continue;
      std::array<Eigen::Vector2d, 4> truth;
      for (size_t k = 0; k < 4; ++k)
        truth[k] = enu.enu_from_geodetic({(*view.corners_deg)[2 * k], (*view.corners_deg)[2 * k + 1], *ground}).head<2>();
      const double diagonal = std::max((truth[0] - truth[2]).norm(), (truth[1] - truth[3]).norm());
      for (size_t k = 0; k < 4; ++k) {
        out.corner_m.push_back(((*footprint)[k] - truth[k]).norm());
        out.relative.push_back(out.corner_m.back() / diagonal);
      }
      ++out.frames;
    }
  }
  return out;
}

void expect_footprints_agree(const std::string& file, int min_frames) {
  const std::string path = testing::shared_data_dir() + "/klv/" + file;
  if (!std::filesystem::exists(path)) GTEST_SKIP() << path << " is absent (../shared/data not beside the checkout)";
  const FootprintErrors e = footprint_errors(path, NorthReference::kUtmGrid);
  ASSERT_GE(e.frames, min_frames);
  const double worst = *std::max_element(e.relative.begin(), e.relative.end());
  std::printf("%s: %d frames, corner distance median %.2f m, max %.2f m; max %.1f %% of the diagonal\n", file.c_str(),
              e.frames, median(e.corner_m), *std::max_element(e.corner_m.begin(), e.corner_m.end()), 100.0 * worst);
  EXPECT_LT(worst, 0.10);
  // Read from true north, the same stream misses its own corners by most of a footprint.
  const FootprintErrors t = footprint_errors(path, NorthReference::kTrue);
  EXPECT_GT(median(t.relative), 0.5);
}

TEST(Misb, AphillShortFootprintsMatchTheStreamsCorners) { expect_footprints_agree("aphill_short.ts", 40); }
TEST(Misb, AphillTenSecondFootprintsMatchTheStreamsCorners) { expect_footprints_agree("aphill_klv_10s.ts", 200); }

}  // namespace
}  // namespace skystitch
