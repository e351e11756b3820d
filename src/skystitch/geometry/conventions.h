// The geometric conventions every skystitch module follows (see DESIGN.md). Written once, here.
//
// Frames
//   world   local ENU, metres: x east, y north, z up, origin at the scene reference (geo/wgs84.h).
//           The ground is the plane z = 0.
//   ned     north-east-down, the flight controller's navigation frame (same origin as world).
//   body    aeronautical: x forward (nose), y right (starboard wing), z down.
//   cam     OpenCV camera: x right, y down, z along the optical axis.
//   pixel   image coordinates (u, v) with pixel centres on integers: pixel (col, row) covers
//           [col - 0.5, col + 0.5] x [row - 0.5, row + 0.5]. The principal point of an ideal centred
//           camera is ((width - 1) / 2, (height - 1) / 2).
//   ground  the (E, N) coordinates, metres, of a point on the ground plane z = 0.
//   pano    north-up panorama pixels: u = (E - E0) / gsd, v = (N0 - N) / gsd.
//
// Attitude: ZYX Euler angles (yaw, then pitch, then roll) of body relative to ned, as MAVLink's
//   ATTITUDE message reports them: ned_from_body = Rz(yaw) * Ry(pitch) * Rx(roll). Yaw 0 points the
//   nose north and grows clockwise seen from above; positive pitch lifts the nose; positive roll lowers
//   the right wing.
//
// Naming: a transform `a_from_b` maps coordinates in frame b to frame a. For homographies
//   x_dst ~ H * x_src, so `cam_j_from_cam_i` maps pixels of image i to pixels of image j and
//   `ground_from_cam` maps pixels to ground (E, N). Rotations follow the same rule:
//   `enu_from_cam * v_cam = v_enu`.
#pragma once
