// What MISB metadata says about one frame's camera, from ST 0601 or EG 0104 alike, and what can be
// computed from it: the camera's pose, the ground it sees, and a telemetry row.
// ST 0601 points the sensor relative to the platform (platform heading, pitch, roll, then the
// sensor's relative azimuth, elevation, roll); EG 0104 gives the line of sight absolutely (angle to
// north, obliquity as its elevation, sensor roll). Both become one pointing attitude: the ZYX angles
// of the pointing frame in NED (geometry/rotation.h, pointing_from_camera()).
#pragma once

#include <array>
#include <optional>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "skystitch/geo/wgs84.h"
#include "skystitch/geometry/camera.h"
#include "skystitch/geometry/rotation.h"
#include "skystitch/klv/eg0104.h"
#include "skystitch/klv/klv.h"
#include "skystitch/klv/st0601.h"
#include "skystitch/sensor/telemetry.h"

namespace skystitch {

struct MisbView {
  std::optional<int64_t> time_us;      // precision or UNIX time stamp
  std::optional<Geodetic> sensor;      // latitude, longitude, altitude (m, MSL)
  std::optional<Attitude> platform;    // heading as yaw
  std::optional<Attitude> pointing;    // the line of sight, absolute
  std::optional<double> hfov_deg, vfov_deg, slant_range_m;
  std::optional<Geodetic> frame_center;  // its altitude: the frame centre elevation where given, else NaN
  // The image's corners (latitude, longitude pairs, clockwise from the top left): the full ones, or
  // the frame centre plus the offsets.
  std::optional<std::array<double, 8>> corners_deg;
};

// Which north an EG 0104 "angle to north" is measured from. The shared Predator streams measure it
// from UTM grid north: their own frame centres and corners lie 1.47 degrees (the meridian
// convergence there) off a true-north reading, 36 m at 1.4 km, and on a grid-north one.
enum class NorthReference { kTrue, kUtmGrid };

MisbView view_from_0601(const klv::Uas0601& m);

// The view of one KLV packet: an ST 0601 local set or an EG 0104 universal set (the shared Predator
// streams' grid north); nullopt for any other key. *refused: the packet has a MISB key but does not
// decode (its checksum fails, it is truncated): refused whole, never half read.
std::optional<MisbView> view_from_packet(const klv::Packet& packet, std::span<const uint8_t> bytes, bool* refused);
MisbView view_from_0104(const klv::Eg0104& m, NorthReference north = NorthReference::kUtmGrid);

// The ground's height (m, MSL) under the frame: the frame centre elevation where given, else where
// the line of sight ends at the slant range; nullopt when neither is known.
std::optional<double> ground_elevation(const MisbView& view);

// The camera's pose in `enu` and its intrinsics for a `width` x `height` image; nullopt without a
// sensor position, pointing or fields of view.
struct MisbCamera {
  CameraPose pose;
  CameraIntrinsics intrinsics;
};
std::optional<MisbCamera> camera_of(const MisbView& view, int width, int height, const LocalEnu& enu);

// The image's four corners (the outer edges of the corner pixels, clockwise from the top left) on
// the ground plane at `ground_elevation_m`, as ENU (east, north) metres of `enu`; nullopt when a
// corner's ray does not reach the ground (at or above the horizon).
std::optional<std::array<Eigen::Vector2d, 4>> project_footprint(const MisbCamera& camera, double ground_elevation_m,
                                                                const LocalEnu& enu);

// A telemetry row: position, height above the ground (sensor altitude less the ground elevation),
// the platform's attitude (NaN where the set has none) and the line of sight as an absolute gimbal.
TelemetrySample telemetry_from_view(const MisbView& view, int64_t frame, int64_t t_us);

// A video's MISB metadata followed frame by frame: each frame's KLV units (whole data packets, each
// one or more KLV packets) update the last view that decodes; a sender may send metadata less often
// than pictures, so a frame without a fresh unit keeps the last one. Damaged units are counted.
class MisbTrack {
 public:
  // True when a unit of this frame decoded (the view is fresh).
  bool read(std::span<const std::vector<uint8_t>> units);
  const std::optional<MisbView>& view() const { return view_; }
  std::optional<double> ground_m() const { return ground_; }  // the last ground elevation given
  int64_t bad_units() const { return bad_units_; }            // refused (checksum, structure)
  const std::vector<double>& hfov_deg() const { return hfov_; }  // every fresh view's fields of view
  const std::vector<double>& vfov_deg() const { return vfov_; }

 private:
  std::optional<MisbView> view_;
  std::optional<double> ground_;
  int64_t bad_units_ = 0;
  std::vector<double> hfov_, vfov_;
};

}  // namespace skystitch
