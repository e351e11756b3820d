// Rendering of the simulated cameras: the ground texture (and moving objects) seen through a camera's
// true pose, with trilinear mipmap filtering so that a texture finer than the image does not alias.
//
// Pixels whose ground point lies outside the texture are filled with kFillBgr; the truth records the
// texture's extent and each frame's valid fraction (docs/FORMATS.md).
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "skystitch/sim/scenario.h"
#include "skystitch/util/status.h"

namespace skystitch {

// The colour (B, G, R) of pixels that see no texture.
constexpr std::array<int, 3> kFillBgr = {0, 0, 0};

// A texture with its mipmap: level l is level 0 low-pass filtered and subsampled by 2^l (cv::pyrDown,
// so level-l pixel i sits at padded level-0 coordinate i * 2^l). Every level is CV_8UC4 with
// premultiplied alpha: 255 inside the image, 0 in a transparent border of `border` pixels around it,
// so that coverage falls off smoothly at the texture's edge on every level.
// A mirrored texture (`mirror`) repeats without end: lookups fold their coordinates into the image
// (period two widths and two heights), and its border holds the mirrored image, opaque, so that
// filtering across a fold reads what lies beyond it.
struct MipTexture {
  std::vector<cv::Mat> levels;
  int border = 0;  // transparent (mirrored, when `mirror`) pixels around the image on level 0
  bool mirror = false;

  static MipTexture from_bgr(const cv::Mat& bgr, int transparent_border, bool mirror = false);
};

// Heights on a regular grid (bilinear between samples, clamped at its edges): the relief under one
// frame, so that tracing a ray costs a few lookups rather than the terrain's sines.
struct HeightRaster {
  Eigen::Vector2d origin = Eigen::Vector2d::Zero();  // (E, N) of sample (0, 0)
  double spacing_m = 0.05;
  int cols = 0, rows = 0;
  std::vector<float> heights;  // row-major, row r at N = origin.y + r * spacing
  double min_height = 0, max_height = 0, max_slope = 0;
  double at(double e, double n) const;
};
// The raster of `terrain` over the (E, N) box `box` (e_min, n_min, e_max, n_max), at `spacing_m`
// (coarser where the box would need more than 4 million samples).
HeightRaster sample_heights(const Terrain& terrain, const Eigen::Vector4d& box, double spacing_m);

// The ground box (e_min, n_min, e_max, n_max) a camera's image region `full` can see over `terrain`:
// its border rays met with the lowest and the highest surface (rays near the horizon cut at 20 x the
// altitude), plus half a metre.
Eigen::Vector4d seen_ground_box(const Eigen::Vector3d& centre, const Eigen::Matrix3d& ray_from_img,
                                const cv::Rect& full, const Terrain& terrain);

// A camera over relief: each pixel's ray (enu_from_cam * K^-1 * pixel, from `centre`) traced against
// `heights`; ground (E, N) to texture pixels by tex_from_ground.
struct ReliefView {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  Eigen::Matrix3d ray_from_img = Eigen::Matrix3d::Identity();
  Eigen::Matrix3d tex_from_ground = Eigen::Matrix3d::Identity();
  const HeightRaster* heights = nullptr;
};

// Samples a mipmapped texture into `out` (CV_8UC4, premultiplied, size of `roi`) for the image pixels
// of `roi`; tex_from_img maps image pixels to texture pixels (of the unpadded image). Each pixel
// averages supersample x supersample samples spread over its square, as a sensor integrates over its
// pixel area. Each sample is a trilinear mipmap lookup: the level is log2 of the texel-per-sample
// scale (the larger axis scale of the local Jacobian, OpenGL's isotropic rule) and the two nearest
// levels are blended. Bilinear lookups use OpenCV's remap (1/32 px steps).
// With `relief`, the texture coordinates come from each sample's ray traced against the heights
// instead (tex_from_img is then the flat ground's, for the mip level, which scales with the range).
void sample_texture(const MipTexture& texture, const Eigen::Matrix3d& tex_from_img, const cv::Rect& roi,
                    cv::Mat* out, int supersample = 1, const ReliefView* relief = nullptr);

// The ground: a north-up texture centred on the ENU origin.
class GroundTexture {
 public:
  // Loads options.texture_path; options.surface may make it its mean colour or one patch repeated.
  // `coverage` (e_min, n_min, e_max, n_max of the ground the cameras see) decides GroundTiling::kAuto:
  // mirrored when it leaves the texture; without it kAuto is kNone.
  static Result<GroundTexture> load(const GroundOptions& options, const Eigen::Vector4d* coverage = nullptr);

  const MipTexture& mip() const { return mip_; }
  const cv::Mat& bgr() const { return bgr_; }
  double gsd_m() const { return gsd_m_; }
  // Level-0 texture pixels from ground (E, N) metres.
  Eigen::Matrix3d tex_from_ground() const;
  // (e_min, n_min, e_max, n_max): the ground the texture covers (outer pixel edges); a mirrored
  // texture covers everything (+-1e9 m).
  Eigen::Vector4d extent_enu() const;
  bool mirrored() const { return mip_.mirror; }

 private:
  cv::Mat bgr_;
  MipTexture mip_;
  double gsd_m_ = 0.0;
};

// A flat textured patch moving on the ground in a straight line, reflected at the edges of a box.
struct MovingObject {
  Eigen::Vector2d start = Eigen::Vector2d::Zero();     // ENU position at t = 0
  Eigen::Vector2d velocity = Eigen::Vector2d::Zero();  // m/s
  Eigen::Vector4d bounds = Eigen::Vector4d::Zero();    // e_min, n_min, e_max, n_max of its centre
  double length_m = 2.0;  // along its heading
  double width_m = 1.0;
  MipTexture texture;     // length along columns, width along rows, at the ground's gsd
  double gsd_m = 0.017;

  struct State {
    Eigen::Vector2d centre;
    double heading_deg;  // direction of motion, clockwise from north
  };
  State state_at(double t_s) const;
  // Level-0 object texture pixels from ground (E, N) metres, at time t.
  Eigen::Matrix3d tex_from_ground(double t_s) const;
};

// Objects for a scenario: positions, speeds and headings drawn from the seed, textures cut from the
// ground texture and colour-inverted so they stand out from it.
std::vector<MovingObject> make_moving_objects(const Scenario& scenario, const GroundTexture& ground);

struct RenderedFrame {
  cv::Mat bgr;               // CV_8UC3, what the camera records
  double valid_fraction = 0; // share of pixels whose whole footprint lies on the texture
};

// Renders one frame of UAV `uav`: ground, then objects, then the camera's gains and noise. The second
// form reuses rendered->bgr's buffer.
RenderedFrame render_frame(const Scenario& scenario, const GroundTexture& ground,
                           const std::vector<MovingObject>& objects, int uav, const UavFrame& frame);
void render_frame(const Scenario& scenario, const GroundTexture& ground, const std::vector<MovingObject>& objects,
                  int uav, const UavFrame& frame, RenderedFrame* rendered);

}  // namespace skystitch
