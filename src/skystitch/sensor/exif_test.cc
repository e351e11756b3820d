#include "skystitch/sensor/exif.h"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include <exiv2/exiv2.hpp>
#include <gtest/gtest.h>

#include "skystitch/util/csv.h"
#include "skystitch/util/testing.h"

namespace skystitch {
namespace {

namespace fs = std::filesystem;

std::string brighton() { return testing::shared_data_dir() + "/brighton_beach"; }

// exif_telemetry.csv of the shared survey: what exiftool read from each photo (an independent reader).
std::map<std::string, std::vector<std::string>> exiftool_rows() {
  std::map<std::string, std::vector<std::string>> rows;
  std::ifstream in(brighton() + "/exif_telemetry.csv");
  std::string line;
  std::getline(in, line);
  while (std::getline(in, line)) {
    const std::vector<std::string> f = split_csv_line(trim_field(line));
    if (f.size() >= 18) rows[f[1]] = f;
  }
  return rows;
}

double number(const std::string& text) {
  double v = NAN;
  EXPECT_TRUE(parse_double(text, &v)) << text;
  return v;
}

TEST(Exif, BrightonSurveyAgreesWithExiftool) {
  if (!fs::exists(brighton())) GTEST_SKIP() << brighton() << " is absent (../shared/data not beside the checkout)";
  const auto rows = exiftool_rows();
  ASSERT_EQ(rows.size(), 18u);
  for (const auto& [name, f] : rows) {
    SCOPED_TRACE(name);
    auto p = read_photo_metadata(brighton() + "/images/" + name);
    ASSERT_TRUE(p.ok()) << p.status().message();
    EXPECT_EQ(p->width, 4000);
    EXPECT_EQ(p->height, 2250);
    EXPECT_EQ(p->make, "DJI");
    EXPECT_EQ(p->model, "FC300S");
    EXPECT_NEAR(*p->focal_mm, number(f[5]), 1e-9);
    EXPECT_NEAR(*p->focal_35mm_mm, number(f[6]), 1e-9);
    EXPECT_NEAR(*p->lat_deg, number(f[7]), 1e-9);
    EXPECT_NEAR(*p->lon_deg, number(f[8]), 1e-9);
    EXPECT_NEAR(*p->absolute_altitude_m, number(f[9]), 1e-9);
    EXPECT_NEAR(*p->relative_altitude_m, number(f[10]), 1e-9);
    ASSERT_TRUE(p->gimbal && p->flight);
    EXPECT_EQ(p->gimbal->mode, GimbalMode::kAbsolute);
    EXPECT_NEAR(p->gimbal->roll_deg, number(f[11]), 1e-9);
    EXPECT_NEAR(p->gimbal->pitch_deg, number(f[12]), 1e-9);
    EXPECT_NEAR(p->gimbal->yaw_deg, number(f[13]), 1e-9);
    EXPECT_NEAR(p->flight->roll_deg, number(f[14]), 1e-9);
    EXPECT_NEAR(p->flight->pitch_deg, number(f[15]), 1e-9);
    EXPECT_NEAR(p->flight->yaw_deg, number(f[16]), 1e-9);
    // "2016:06:23 16:31:59" as microseconds since 1970.
    int y, mo, d, h, mi, s;
    ASSERT_EQ(std::sscanf(f[17].c_str(), "%d:%d:%d %d:%d:%d", &y, &mo, &d, &h, &mi, &s), 6);
    ASSERT_TRUE(p->capture_us.has_value());
    EXPECT_EQ(*p->capture_us % 86400000000LL, ((h * 60LL + mi) * 60 + s) * 1000000LL);
    EXPECT_EQ(*p->capture_us / 86400000000LL, 16975);  // 2016-06-23 is day 16975 of the epoch
  }
}

// The survey's camera, an FC300S: 3.61 mm over its 6.17 mm wide sensor across 4000 px. Its 35 mm
// equivalent (20 mm, over the 16:9 photo's diagonal: 94.5 degrees) would make f 10 % shorter; the
// survey's own images agree with the sensor's (pairs' shifts against their GPS baselines: median
// ratio 1.12 with the 35 mm focal length, 1.02 with the sensor's).
TEST(Exif, IntrinsicsFromTheFocalLengthAndTheModelsSensor) {
  const std::string path = brighton() + "/images/DJI_0018.JPG";
  if (!fs::exists(path)) GTEST_SKIP() << path << " is absent (../shared/data not beside the checkout)";
  auto p = read_photo_metadata(path);
  ASSERT_TRUE(p.ok());
  EXPECT_EQ(p->model, "FC300S");
  auto k = intrinsics_from_photo(*p);
  ASSERT_TRUE(k.has_value());
  const double f = k->camera_matrix(0, 0);
  EXPECT_NEAR(f, 3.61 * 4000.0 / 6.17, 1e-6);
  // A model this reader does not know: the 35 mm equivalent.
  PhotoMetadata unknown = *p;
  unknown.model = "XYZ-1";
  auto k35 = intrinsics_from_photo(unknown);
  ASSERT_TRUE(k35.has_value());
  const double f35 = k35->camera_matrix(0, 0);
  EXPECT_NEAR(f35, 20.0 * std::hypot(4000.0, 2250.0) / std::hypot(36.0, 24.0), 1e-9);
  const double diagonal_fov = 2.0 * std::atan(0.5 * std::hypot(4000.0, 2250.0) / f35) * 180.0 / M_PI;
  EXPECT_NEAR(diagonal_fov, 94.5, 0.5);
  const TelemetrySample t = telemetry_from_photo(*p, 3);
  EXPECT_EQ(t.frame, 3);
  EXPECT_NEAR(t.alt_agl_m, 39.8, 1e-9);
  EXPECT_TRUE(t.is_finite());
}

TEST(Exif, PhotoWithoutGpsOrNotAPhoto) {
  const std::string path = brighton() + "/images/DJI_0018.JPG";
  if (!fs::exists(path)) GTEST_SKIP() << path << " is absent (../shared/data not beside the checkout)";
  testing::TempDir dir("exif");
  const std::string copy = dir.file("no_gps.jpg");
  fs::copy_file(path, copy);
  {
    auto image = Exiv2::ImageFactory::open(copy);
    image->readMetadata();
    Exiv2::ExifData& exif = image->exifData();
    for (auto it = exif.begin(); it != exif.end();) it = it->groupName() == "GPSInfo" ? exif.erase(it) : std::next(it);
    image->writeMetadata();
  }
  auto p = read_photo_metadata(copy);
  ASSERT_TRUE(p.ok()) << p.status().message();
  EXPECT_FALSE(p->lat_deg.has_value());
  EXPECT_FALSE(telemetry_from_photo(*p, 0).is_finite());
  EXPECT_TRUE(p->gimbal.has_value());  // the XMP is still there
  auto missing = read_photo_metadata(dir.file("absent.jpg"));
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.status().message().find("absent.jpg"), std::string::npos);
  auto text = read_photo_metadata(dir.write("text.jpg", "not a photo"));
  ASSERT_FALSE(text.ok());
  EXPECT_NE(text.status().message().find("text.jpg"), std::string::npos);
}

}  // namespace
}  // namespace skystitch
