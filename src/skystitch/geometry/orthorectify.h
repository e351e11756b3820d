// Telemetry priors and the ill-formed-homography test of SkyStitch, in this project's frames.
//
// A "virtual nadir camera" shares a real camera's intrinsics K and position but looks straight down
// with image x east and image y south (north up): cam_virtual_from_enu = diag(1, -1, -1).
#pragma once

#include <Eigen/Core>

#include "skystitch/geometry/camera.h"
#include "skystitch/geometry/rotation.h"

namespace skystitch {

// Rotation from the real camera to its virtual nadir camera, given the camera's world orientation.
Eigen::Matrix3d virtual_from_cam(const Eigen::Matrix3d& enu_from_cam);

// SkyStitch's orthorectification (paper eq. 2-4, M = K B R^-1 B^-1 K^-1 with their B the inverse
// of our body_from_camera): the homography from the real image to the image the virtual nadir
// camera would see, pixels to pixels. It removes roll, pitch and yaw; what is left between two
// orthorectified frames is a scale and a shift (for a flat ground).
Eigen::Matrix3d orthorectification(const Eigen::Matrix3d& camera_matrix, const Eigen::Matrix3d& enu_from_cam);

// The plane tilt, degrees, that a measured cam_j_from_cam_i implies once both frames are
// orthorectified with their reported attitudes (paper eq. 8-9). In normalised virtual coordinates
// the homography of the ground is lambda * (R + t n^T / d) with n the vertical: its first two
// columns are those of the residual rotation R, whose third-row entries are the sine of the tilt.
// A correct match of flat ground gives a fraction of a degree (the attitude errors); a wrong match
// gives tens of degrees. Returns 90 for a homography that is not a view of a plane from above.
double orthorectified_tilt_deg(const Eigen::Matrix3d& cam_j_from_cam_i, const Eigen::Matrix3d& camera_matrix_i,
                               const Eigen::Matrix3d& enu_from_cam_i, const Eigen::Matrix3d& camera_matrix_j,
                               const Eigen::Matrix3d& enu_from_cam_j);

}  // namespace skystitch
