// Camera calibration: intrinsics plus the camera's mounting on the airframe, stored as OpenCV
// FileStorage YAML (docs/FORMATS.md: image_width, image_height, camera_matrix,
// distortion_coefficients, body_from_camera).
#pragma once

#include <string>

#include <Eigen/Core>

#include "skystitch/geo/wgs84.h"
#include "skystitch/geometry/camera.h"
#include "skystitch/sensor/telemetry.h"
#include "skystitch/util/status.h"

namespace skystitch {

struct CameraCalibration {
  CameraIntrinsics intrinsics;
  // The paper's B: rotation from camera to body axes (default_body_from_camera() by default).
  Eigen::Matrix3d body_from_camera;

  CameraCalibration();
};

// Reads and validates a calibration file; errors name the file and the field. A file without
// body_from_camera gets the default mounting.
Result<CameraCalibration> read_calibration(const std::string& path);
Status write_calibration(const std::string& path, const CameraCalibration& calibration);

// The camera pose a telemetry sample reports: WGS84 position to ENU at the ground's height plus the
// altitude above ground, attitude through the mounting. False when the sample is unusable (NaN, or
// not above the ground).
bool telemetry_pose(const LocalEnu& enu, const CameraCalibration& calibration,
                    const TelemetrySample& telemetry, CameraPose* pose);

}  // namespace skystitch
