// What of an oblique frame may be composited: the part of the image that sees the ground, and not
// too far away. A homography pano_from_cam maps an image point x to the panorama through
// w(x) = h2 . x, which is proportional to how steeply its ray points down: w = 0 is the horizon,
// w < 0 the sky (with the sign for which the point of largest |w| is ground: a homography's overall
// sign is arbitrary, and a UAV camera sees more steep ground than steep sky). A pixel's ground grows
// as w falls: its linear size on the panorama (the square root of the Jacobian's determinant,
// det(H) / w^3) is (w_max / w)^(3/2) times that of the frame's steepest pixel. Warping the sky and
// the far distance would smear them across the canvas; the frame is cut to the largest band of
// whole rows (or columns, whichever side faces away from the horizon) whose every pixel is
// stretched at most max_stretch times the steepest one's (w_max: the largest of its corners and centre).
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>

namespace skystitch {

struct GroundCrop {
  cv::Rect rect;       // image pixels kept (the whole image for a frame that sees only near ground)
  bool cut = false;    // some of the image was cut
  bool empty = false;  // none of the frame sees near ground: nothing to composite
};

// `max_stretch` > 1: how many times the ground length of the frame's steepest pixel one pixel may cover.
GroundCrop ground_crop(const Eigen::Matrix3d& pano_from_cam, int width, int height, double max_stretch);

}  // namespace skystitch
