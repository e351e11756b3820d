// Camera calibration: intrinsics plus the camera's mounting on the airframe, stored as OpenCV
// FileStorage YAML (docs/FORMATS.md: image_width, image_height, camera_matrix,
// distortion_coefficients, body_from_camera).
#pragma once

#include <string>

#include <Eigen/Core>

#include "skystitch/geometry/camera.h"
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

}  // namespace skystitch
