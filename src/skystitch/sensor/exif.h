// Photo metadata through exiv2: EXIF GPS, capture time, focal length (and its 35 mm equivalent),
// image size, and the XMP a DJI aircraft writes (drone-dji: relative and absolute altitude, gimbal
// and flight roll, pitch, yaw). DJI's gimbal angles are absolute (pitch from the horizon, yaw from
// north); its flight angles are the airframe's.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "skystitch/geometry/camera.h"
#include "skystitch/geometry/rotation.h"
#include "skystitch/sensor/telemetry.h"
#include "skystitch/util/status.h"

namespace skystitch {

struct PhotoMetadata {
  std::string path;
  std::string make, model;
  int width = 0, height = 0;                 // pixels, from the image itself
  std::optional<int64_t> capture_us;         // DateTimeOriginal (+ SubSecTimeOriginal), read as UTC
  std::optional<double> lat_deg, lon_deg;    // EXIF GPS
  std::optional<double> gps_altitude_m;      // EXIF GPS altitude (above sea level)
  std::optional<double> relative_altitude_m;  // drone-dji:RelativeAltitude: above the take-off point
  std::optional<double> absolute_altitude_m;  // drone-dji:AbsoluteAltitude
  std::optional<GimbalAngles> gimbal;        // drone-dji:Gimbal*Degree, absolute
  std::optional<Attitude> flight;            // drone-dji:Flight*Degree
  std::optional<double> focal_mm;            // EXIF FocalLength
  std::optional<double> focal_35mm_mm;       // EXIF FocalLengthIn35mmFilm
  std::optional<double> focal_plane_px_per_mm;  // EXIF FocalPlaneXResolution over its unit
};

// Reads one photo's metadata. Fails, naming the file, when it is missing or not an image exiv2
// reads; absent tags are absent fields, malformed ones (a latitude over 90) are absent and counted
// in `warnings` when given.
Result<PhotoMetadata> read_photo_metadata(const std::string& path, std::string* warnings = nullptr);

// The width of a camera model's sensor (mm) where it is known here (DJI's 1/2.3" and 1" cameras by
// their EXIF model names); nullopt for any other.
std::optional<double> sensor_width_mm(const std::string& model);

// The camera's intrinsics from the photo: focal length over the focal plane resolution where the
// file gives it, else focal length over the model's sensor width (sensor_width_mm()), else from the
// 35 mm equivalent (over the 43.27 mm diagonal of a 36 x 24 frame, which is wrong for a photo
// cropped from its sensor: a DJI FC300S writes 20 mm for its 16:9 photos, 10 % short of the focal
// length its 3.61 mm and 6.17 mm sensor give); nullopt when the file gives none of them.
std::optional<CameraIntrinsics> intrinsics_from_photo(const PhotoMetadata& photo);

// A telemetry row of the photo: position, height above ground (the relative altitude, else none),
// flight attitude, gimbal.
TelemetrySample telemetry_from_photo(const PhotoMetadata& photo, int64_t frame);

}  // namespace skystitch
