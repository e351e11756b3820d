// Lens distortion (OpenCV's model: radial k1 k2 [k3 ...], tangential p1 p2) as one remap per camera,
// computed once. The UAV node undistorts every frame before anything else, so features, flow, the
// picture it sends and the compositing all see a pinhole camera with the calibration's own camera
// matrix; the simulator uses the inverse to render what a distorting lens would show.
#pragma once

#include <opencv2/core.hpp>

#include "skystitch/geometry/camera.h"

namespace skystitch {

class LensCorrection {
 public:
  LensCorrection() = default;
  // Identity (active() false) for a camera without distortion.
  explicit LensCorrection(const CameraIntrinsics& intrinsics);
  bool active() const { return !map_x_.empty(); }
  // The pinhole image (camera matrix unchanged, same size) of a frame taken through the lens; pixels
  // that no part of the frame covers are black. The frame itself when inactive.
  cv::Mat undistort(const cv::Mat& frame) const;

 private:
  cv::Mat map_x_, map_y_;  // CV_16SC2 + CV_16UC1 fixed-point maps (cv::convertMaps)
};

// The simulator's side: where each pixel of the distorted image looks in the pinhole image plane.
class LensDistortion {
 public:
  explicit LensDistortion(const CameraIntrinsics& intrinsics);
  bool active() const { return !map_x_.empty(); }
  // The pinhole-plane pixels a render must cover (may reach beyond the image: a barrel lens sees more).
  const cv::Rect& pinhole_roi() const { return roi_; }
  // The distorted frame from a render over pinhole_roi().
  cv::Mat distort(const cv::Mat& pinhole_render) const;

 private:
  cv::Rect roi_;
  cv::Mat map_x_, map_y_;  // CV_32FC1, relative to roi_
};

}  // namespace skystitch
