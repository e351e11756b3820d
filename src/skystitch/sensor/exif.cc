#include "skystitch/sensor/exif.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <mutex>
#include <utility>

#include <exiv2/exiv2.hpp>

namespace skystitch {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

void register_dji_namespace() {
  static std::once_flag once;
  std::call_once(once, [] {
    Exiv2::XmpParser::initialize();
    try {
      Exiv2::XmpProperties::registerNs("http://www.dji.com/drone-dji/1.0/", "drone-dji");
    } catch (const Exiv2::AnyError&) {
      // already registered
    }
  });
}

std::optional<double> rational(const Exiv2::Exifdatum& d, long i = 0) {
  const Exiv2::Rational r = d.toRational(i);
  if (r.second == 0) return std::nullopt;
  return static_cast<double>(r.first) / static_cast<double>(r.second);
}

// Degrees, minutes, seconds and a hemisphere reference.
std::optional<double> gps_angle(const Exiv2::ExifData& exif, const char* key, const char* ref_key, char negative) {
  const auto it = exif.findKey(Exiv2::ExifKey(key));
  if (it == exif.end() || it->count() != 3) return std::nullopt;
  double v = 0.0, scale = 1.0;
  for (long i = 0; i < 3; ++i, scale *= 60.0) {
    const auto part = rational(*it, i);
    if (!part) return std::nullopt;
    v += *part / scale;
  }
  const auto ref = exif.findKey(Exiv2::ExifKey(ref_key));
  if (ref != exif.end() && !ref->toString().empty() && ref->toString()[0] == negative) v = -v;
  return v;
}

std::optional<double> exif_number(const Exiv2::ExifData& exif, const char* key) {
  const auto it = exif.findKey(Exiv2::ExifKey(key));
  if (it == exif.end() || it->count() == 0) return std::nullopt;
  if (it->typeId() == Exiv2::unsignedRational || it->typeId() == Exiv2::signedRational) return rational(*it);
  const double v = it->toFloat();
  return std::isfinite(v) ? std::optional<double>(v) : std::nullopt;
}

std::optional<std::string> exif_text(const Exiv2::ExifData& exif, const char* key) {
  const auto it = exif.findKey(Exiv2::ExifKey(key));
  if (it == exif.end()) return std::nullopt;
  return it->toString();
}

std::optional<double> xmp_number(const Exiv2::XmpData& xmp, const char* key) {
  const auto it = xmp.findKey(Exiv2::XmpKey(key));
  if (it == xmp.end()) return std::nullopt;
  double v = 0.0;
  char tail = 0;
  if (std::sscanf(it->toString().c_str(), "%lf%c", &v, &tail) != 1 || !std::isfinite(v)) return std::nullopt;
  return v;
}

// "2016:06:23 16:31:59" and the optional sub-second digits.
std::optional<int64_t> capture_time(const Exiv2::ExifData& exif) {
  const auto text = exif_text(exif, "Exif.Photo.DateTimeOriginal");
  if (!text) return std::nullopt;
  int y, mo, d, h, mi, s;
  if (std::sscanf(text->c_str(), "%d:%d:%d %d:%d:%d", &y, &mo, &d, &h, &mi, &s) != 6) return std::nullopt;
  const std::optional<int64_t> clock = unix_us_from_civil(y, mo, d, h, mi, s);
  if (!clock) return std::nullopt;
  int64_t us = *clock;
  if (const auto sub = exif_text(exif, "Exif.Photo.SubSecTimeOriginal")) {
    double fraction = 0.0;
    if (std::sscanf(("0." + *sub).c_str(), "%lf", &fraction) == 1) us += std::llround(fraction * 1e6);
  }
  return us;
}

void read_dji_xmp(const Exiv2::XmpData& xmp, PhotoMetadata* p) {
  p->relative_altitude_m = xmp_number(xmp, "Xmp.drone-dji.RelativeAltitude");
  p->absolute_altitude_m = xmp_number(xmp, "Xmp.drone-dji.AbsoluteAltitude");
  const auto gr = xmp_number(xmp, "Xmp.drone-dji.GimbalRollDegree");
  const auto gp = xmp_number(xmp, "Xmp.drone-dji.GimbalPitchDegree");
  const auto gy = xmp_number(xmp, "Xmp.drone-dji.GimbalYawDegree");
  if (gr && gp && gy) p->gimbal = GimbalAngles{GimbalMode::kAbsolute, *gr, *gp, *gy};
  const auto fr = xmp_number(xmp, "Xmp.drone-dji.FlightRollDegree");
  const auto fp = xmp_number(xmp, "Xmp.drone-dji.FlightPitchDegree");
  const auto fy = xmp_number(xmp, "Xmp.drone-dji.FlightYawDegree");
  if (fr && fp && fy) p->flight = Attitude{*fr, *fp, *fy};
}

void read_exif(const Exiv2::ExifData& exif, PhotoMetadata* p, std::string* warnings) {
  p->make = exif_text(exif, "Exif.Image.Make").value_or("");
  p->model = exif_text(exif, "Exif.Image.Model").value_or("");
  p->capture_us = capture_time(exif);
  p->lat_deg = gps_angle(exif, "Exif.GPSInfo.GPSLatitude", "Exif.GPSInfo.GPSLatitudeRef", 'S');
  p->lon_deg = gps_angle(exif, "Exif.GPSInfo.GPSLongitude", "Exif.GPSInfo.GPSLongitudeRef", 'W');
  if ((p->lat_deg && std::abs(*p->lat_deg) > 90.0) || (p->lon_deg && std::abs(*p->lon_deg) > 180.0)) {
    if (warnings) *warnings += p->path + ": GPS position out of range (dropped); ";
    p->lat_deg.reset();
    p->lon_deg.reset();
  }
  if (!p->lat_deg || !p->lon_deg) p->lat_deg.reset(), p->lon_deg.reset();
  p->gps_altitude_m = exif_number(exif, "Exif.GPSInfo.GPSAltitude");
  if (const auto ref = exif_number(exif, "Exif.GPSInfo.GPSAltitudeRef"); ref && *ref == 1.0 && p->gps_altitude_m)
    p->gps_altitude_m = -*p->gps_altitude_m;
  p->focal_mm = exif_number(exif, "Exif.Photo.FocalLength");
  p->focal_35mm_mm = exif_number(exif, "Exif.Photo.FocalLengthIn35mmFilm");
  if (p->focal_35mm_mm && *p->focal_35mm_mm <= 0.0) p->focal_35mm_mm.reset();
  if (p->focal_mm && *p->focal_mm <= 0.0) p->focal_mm.reset();
  const auto resolution = exif_number(exif, "Exif.Photo.FocalPlaneXResolution");
  const auto unit = exif_number(exif, "Exif.Photo.FocalPlaneResolutionUnit");  // 2: inch, 3: cm, 4: mm
  if (resolution && *resolution > 0.0 && unit) {
    const double per_mm = *unit == 2.0 ? 25.4 : *unit == 3.0 ? 10.0 : *unit == 4.0 ? 1.0 : kNaN;
    if (std::isfinite(per_mm)) p->focal_plane_px_per_mm = *resolution / per_mm;
  }
}

}  // namespace

Result<PhotoMetadata> read_photo_metadata(const std::string& path, std::string* warnings) {
  register_dji_namespace();
  PhotoMetadata p;
  p.path = path;
  try {
    auto image = Exiv2::ImageFactory::open(path);
    if (image.get() == nullptr) return Status::error(path + ": not an image exiv2 can read");
    image->readMetadata();
    p.width = image->pixelWidth();
    p.height = image->pixelHeight();
    read_exif(image->exifData(), &p, warnings);
    read_dji_xmp(image->xmpData(), &p);
  } catch (const Exiv2::AnyError& e) {
    return Status::error(path + ": cannot read its metadata (" + e.what() + ")");
  }
  if (p.width <= 0 || p.height <= 0) return Status::error(path + ": the image has no pixel size");
  return p;
}

std::optional<double> sensor_width_mm(const std::string& model) {
  // Published sensor sizes: 1/2.3" (6.17 x 4.55 mm) and 1" (13.2 x 8.8 mm).
  static const std::pair<const char*, double> kModels[] = {
      {"FC300S", 6.17}, {"FC300X", 6.17}, {"FC300C", 6.17}, {"FC330", 6.17},    {"FC220", 6.17},
      {"FC6310", 13.2}, {"FC6310S", 13.2}, {"FC6310R", 13.2}, {"FC6510", 13.2}, {"FC6520", 13.2},
      {"L1D-20c", 13.2}, {"FC3411", 13.2}};
  for (const auto& [name, width] : kModels)
    if (model == name) return width;
  return std::nullopt;
}

std::optional<CameraIntrinsics> intrinsics_from_photo(const PhotoMetadata& photo) {
  double f_px = kNaN;
  const std::optional<double> sensor_mm = sensor_width_mm(photo.model);
  if (photo.focal_mm && photo.focal_plane_px_per_mm) {
    f_px = *photo.focal_mm * *photo.focal_plane_px_per_mm;
  } else if (photo.focal_mm && sensor_mm) {
    // The image spans the sensor's width (these cameras' 16:9 and 3:2 modes crop its height).
    f_px = *photo.focal_mm * photo.width / *sensor_mm;
  } else if (photo.focal_35mm_mm) {
    // The 35 mm equivalent keeps the diagonal field of view of a 36 x 24 mm frame.
    f_px = *photo.focal_35mm_mm * std::hypot(photo.width, photo.height) / std::hypot(36.0, 24.0);
  }
  if (!std::isfinite(f_px) || f_px <= 0.0) return std::nullopt;
  CameraIntrinsics c;
  c.width = photo.width;
  c.height = photo.height;
  c.camera_matrix << f_px, 0, 0.5 * (photo.width - 1),  //
      0, f_px, 0.5 * (photo.height - 1),                 //
      0, 0, 1;
  c.distortion.assign(5, 0.0);
  return c;
}

TelemetrySample telemetry_from_photo(const PhotoMetadata& photo, int64_t frame) {
  TelemetrySample s;
  s.frame = frame;
  s.t_us = photo.capture_us.value_or(0);
  s.lat_deg = photo.lat_deg.value_or(kNaN);
  s.lon_deg = photo.lon_deg.value_or(kNaN);
  s.alt_agl_m = photo.relative_altitude_m.value_or(kNaN);
  s.attitude = photo.flight.value_or(Attitude{kNaN, kNaN, kNaN});
  if (photo.gimbal) s.gimbal = *photo.gimbal;
  return s;
}

}  // namespace skystitch
