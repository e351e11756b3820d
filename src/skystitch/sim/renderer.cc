#include "skystitch/sim/renderer.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <numbers>
#include <random>

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "skystitch/geometry/homography.h"
#include "skystitch/sim/noise_process.h"
#include "skystitch/util/units.h"

namespace skystitch {

namespace {

// Mip level (log2 of the texel-per-pixel scale) of tex_from_img at an image point.
double lod_at(const Eigen::Matrix3d& h, double x, double y) {
  const Eigen::Matrix2d j = homography_jacobian(h, {x, y});
  const double scale = std::max(j.col(0).norm(), j.col(1).norm());
  return std::log2(std::max(scale, 1e-12));
}

}  // namespace

MipTexture MipTexture::from_bgr(const cv::Mat& bgr, int transparent_border, bool mirror) {
  CV_Assert(bgr.type() == CV_8UC3);
  MipTexture t;
  cv::Mat bgra;
  cv::cvtColor(bgr, bgra, cv::COLOR_BGR2BGRA);  // alpha 255
  t.border = std::max(0, std::min({transparent_border, bgr.cols, bgr.rows}));
  t.mirror = mirror;
  if (t.border > 0) {
    // BORDER_REFLECT repeats the edge pixel: the mirror about the image's outer pixel edge.
    cv::copyMakeBorder(bgra, bgra, t.border, t.border, t.border, t.border,
                       mirror ? cv::BORDER_REFLECT : cv::BORDER_CONSTANT, cv::Scalar::all(0));
  }
  t.levels.push_back(bgra);
  while (std::min(t.levels.back().cols, t.levels.back().rows) > 8) {
    cv::Mat next;
    cv::pyrDown(t.levels.back(), next);
    t.levels.push_back(next);
  }
  return t;
}

namespace {

// Per-thread scratch images: frames are megapixels, and allocating them anew for every lookup costs
// more in page faults than the lookups themselves.
struct Workspace {
  cv::Mat map_x, map_y, lod, level_map_x, level_map_y, sampled, acc, sub, sums, premult, patch;
};
Workspace& workspace() {
  thread_local Workspace w;
  return w;
}

// A padded level-0 coordinate of a mirrored texture folded into its image: the image of `size`
// pixels (edges at border - 0.5 and border + size - 0.5) mirrored about its edges repeats every
// 2 * size pixels.
double fold(double padded, int border, int size) {
  const double period = 2.0 * size;
  double t = std::fmod(padded - border + 0.5, period);
  if (t < 0) t += period;
  if (t > size) t = period - t;
  return t - 0.5 + border;
}

// The image point (x, y) offset by `offset` through a relief view: padded level-0 texels, and the
// log2 of the range's ratio to the flat ground's along the ray; false where the ray misses.
bool relief_lookup(const ReliefView& view, double x, double y, const Eigen::Vector2d& offset, int border,
                   double* u, double* v, double* lod_shift) {
  const Eigen::Vector3d dir = view.ray_from_img * Eigen::Vector3d(x + offset.x(), y + offset.y(), 1.0);
  const HeightRaster& r = *view.heights;
  const auto hit = trace_height_field(view.centre, dir, r.min_height, r.max_height, r.max_slope,
                                      [&r](double e, double n) { return r.at(e, n); });
  if (!hit) return false;
  const Eigen::Matrix3d& t = view.tex_from_ground;
  *u = t(0, 0) * hit->x() + t(0, 1) * hit->y() + t(0, 2) + border;
  *v = t(1, 0) * hit->x() + t(1, 1) * hit->y() + t(1, 2) + border;
  *lod_shift = std::log2(std::max(view.centre.z() - hit->z(), 1e-6) / std::max(view.centre.z(), 1e-6));
  return true;
}

// The range of mip levels over `roi`. The level varies smoothly (and monotonically along the tilt),
// so a coarse grid that includes the corners bounds it; over relief the range along a ray is
// shorter by up to the highest ground's height, longer by up to the lowest's.
void lod_range(const Eigen::Matrix3d& h, const cv::Rect& roi, double lod_bias, const ReliefView* relief,
               double* min_lod, double* max_lod) {
  *min_lod = 1e9, *max_lod = -1e9;
  for (int gy = 0; gy <= 8; ++gy) {
    for (int gx = 0; gx <= 8; ++gx) {
      const double lod =
          lod_bias + lod_at(h, roi.x + gx * (roi.width - 1) / 8.0, roi.y + gy * (roi.height - 1) / 8.0);
      *min_lod = std::min(*min_lod, lod);
      *max_lod = std::max(*max_lod, lod);
    }
  }
  if (relief) {
    const double z = std::max(relief->centre.z(), 1e-6);
    *min_lod += std::log2(std::max(z - relief->heights->max_height, 1e-6) / z);
    *max_lod += std::log2(std::max(z - relief->heights->min_height, 1e-6) / z);
  }
}

// One trilinear lookup per pixel of `roi` through h (image pixels -> padded level-0 texels); the mip
// level is log2 of the texel-per-pixel scale plus lod_bias. With `relief`, the coordinates come from
// the pixel (offset by `offset`) traced against the heights.
void sample_once(const MipTexture& texture, const Eigen::Matrix3d& h, const cv::Rect& roi, double lod_bias,
                 cv::Mat* out, const ReliefView* relief = nullptr, const Eigen::Vector2d& offset = {0, 0}) {
  Workspace& ws = workspace();
  const int last_level = static_cast<int>(texture.levels.size()) - 1;
  double min_lod = 0.0, max_lod = 0.0;
  lod_range(h, roi, lod_bias, relief, &min_lod, &max_lod);
  const bool single_level = max_lod <= 0.0;
  const cv::Size image_size(texture.levels[0].cols - 2 * texture.border,
                            texture.levels[0].rows - 2 * texture.border);
  cv::Mat& map_x = ws.map_x;
  cv::Mat& map_y = ws.map_y;
  cv::Mat& lod = ws.lod;
  map_x.create(roi.size(), CV_32F);
  map_y.create(roi.size(), CV_32F);
  if (!single_level) lod.create(roi.size(), CV_32F);
  // Rays on the other side of the horizon from the ROI's centre never reach the ground: the
  // homography's w changes sign there, and such pixels must see nothing, not a mirrored ground.
  const double centre_w = h(2, 0) * (roi.x + 0.5 * roi.width) + h(2, 1) * (roi.y + 0.5 * roi.height) + h(2, 2);
  const double w_sign = centre_w < 0 ? -1.0 : 1.0;
  auto fill_row = [&](int r) {
    float* mx = map_x.ptr<float>(r);
    float* my = map_y.ptr<float>(r);
    float* ml = single_level ? nullptr : lod.ptr<float>(r);
    const double y = roi.y + r;
    for (int c = 0; c < roi.width; ++c) {
      const double x = roi.x + c;
      const double w = h(2, 0) * x + h(2, 1) * y + h(2, 2);
      if (w * w_sign <= 1e-12) {
        mx[c] = my[c] = -1e6f;  // far outside every level: transparent
        if (ml) ml[c] = 0.0f;
        continue;
      }
      const double inv_w = 1.0 / w;
      double u = (h(0, 0) * x + h(0, 1) * y + h(0, 2)) * inv_w;
      double v = (h(1, 0) * x + h(1, 1) * y + h(1, 2)) * inv_w;
      // The flat ground's texel-per-pixel scale; over relief it grows with the range along the ray.
      double scale_sq = 0.0;
      if (ml) {
        const double dux = (h(0, 0) - u * h(2, 0)) * inv_w, dvx = (h(1, 0) - v * h(2, 0)) * inv_w;
        const double duy = (h(0, 1) - u * h(2, 1)) * inv_w, dvy = (h(1, 1) - v * h(2, 1)) * inv_w;
        scale_sq = std::max(dux * dux + dvx * dvx, duy * duy + dvy * dvy);
      }
      double lod_shift = 0.0;
      if (relief && !relief_lookup(*relief, x, y, offset, texture.border, &u, &v, &lod_shift)) {
        mx[c] = my[c] = -1e6f;
        if (ml) ml[c] = 0.0f;
        continue;
      }
      mx[c] = static_cast<float>(texture.mirror ? fold(u, texture.border, image_size.width) : u);
      my[c] = static_cast<float>(texture.mirror ? fold(v, texture.border, image_size.height) : v);
      if (ml) {
        ml[c] = static_cast<float>(std::clamp(lod_bias + lod_shift + 0.5 * std::log2(std::max(scale_sq, 1e-24)),
                                              0.0, static_cast<double>(last_level)));
      }
    }
  };
  if (relief) {
    // Tracing costs tens of lookups per pixel: rows in parallel (each writes its own rows).
    cv::parallel_for_(cv::Range(0, roi.height), [&](const cv::Range& rows) {
      for (int r = rows.start; r < rows.end; ++r) fill_row(r);
    });
  } else {
    for (int r = 0; r < roi.height; ++r) fill_row(r);
  }
  if (single_level) {
    cv::remap(texture.levels[0], *out, map_x, map_y, cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar::all(0));
    return;
  }
  const int first = std::clamp(static_cast<int>(std::floor(std::max(min_lod, 0.0))), 0, last_level);
  const int last = std::clamp(static_cast<int>(std::ceil(max_lod)), first, last_level);
  cv::Mat& acc = ws.acc;
  cv::Mat& level_map_x = ws.level_map_x;
  cv::Mat& level_map_y = ws.level_map_y;
  cv::Mat& sampled = ws.sampled;
  acc.create(roi.size(), CV_32FC4);
  acc.setTo(cv::Scalar::all(0));
  for (int level = first; level <= last; ++level) {
    const double s = 1.0 / static_cast<double>(1 << level);
    map_x.convertTo(level_map_x, CV_32F, s);
    map_y.convertTo(level_map_y, CV_32F, s);
    cv::remap(texture.levels[static_cast<size_t>(level)], sampled, level_map_x, level_map_y, cv::INTER_LINEAR,
              cv::BORDER_CONSTANT, cv::Scalar::all(0));
    for (int r = 0; r < roi.height; ++r) {
      const float* ml = lod.ptr<float>(r);
      const cv::Vec4b* in = sampled.ptr<cv::Vec4b>(r);
      cv::Vec4f* a = acc.ptr<cv::Vec4f>(r);
      for (int c = 0; c < roi.width; ++c) {
        const float weight = std::max(0.0f, 1.0f - std::abs(ml[c] - static_cast<float>(level)));
        if (weight > 0.0f) a[c] += weight * cv::Vec4f(in[c][0], in[c][1], in[c][2], in[c][3]);
      }
    }
  }
  acc.convertTo(*out, CV_8UC4);  // rounds and saturates
}

}  // namespace

void sample_texture(const MipTexture& texture, const Eigen::Matrix3d& tex_from_img, const cv::Rect& roi,
                    cv::Mat* out, int supersample, const ReliefView* relief) {
  out->create(roi.size(), CV_8UC4);
  if (roi.empty()) return;
  // Coordinates in the padded level 0.
  Eigen::Matrix3d shift = Eigen::Matrix3d::Identity();
  shift(0, 2) = shift(1, 2) = texture.border;
  const Eigen::Matrix3d h = shift * tex_from_img;
  const int n = std::max(1, supersample);
  if (n == 1) {
    sample_once(texture, h, roi, 0.0, out, relief);
    return;
  }
  // n x n samples spread evenly over each pixel's square, each filtered for a spacing of 1/n pixel,
  // averaged: the camera integrates over the pixel's area.
  const double lod_bias = -std::log2(static_cast<double>(n));
  // 16-bit sums: up to 8 x 8 samples of 255 fit.
  cv::Mat& sums = workspace().sums;
  sums.create(roi.size(), CV_16UC4);
  sums.setTo(cv::Scalar::all(0));
  cv::Mat& sub = workspace().sub;
  for (int sy = 0; sy < n; ++sy) {
    for (int sx = 0; sx < n; ++sx) {
      Eigen::Matrix3d offset = Eigen::Matrix3d::Identity();
      offset(0, 2) = (sx + 0.5) / n - 0.5;
      offset(1, 2) = (sy + 0.5) / n - 0.5;
      sample_once(texture, h * offset, roi, lod_bias, &sub, relief, {offset(0, 2), offset(1, 2)});
      cv::add(sums, sub, sums, cv::noArray(), CV_16U);
    }
  }
  sums.convertTo(*out, CV_8UC4, 1.0 / (n * n));
}

Result<GroundTexture> GroundTexture::load(const GroundOptions& options, const Eigen::Vector4d* coverage) {
  GroundTexture g;
  cv::Mat image;
  std::error_code ec;
  if (!std::filesystem::is_regular_file(options.texture_path, ec)) {
    return Status::error(options.texture_path + ": ground texture not found");
  }
  try {
    image = cv::imread(options.texture_path, cv::IMREAD_COLOR);
  } catch (const cv::Exception&) {
  }
  if (image.empty()) return Status::error(options.texture_path + ": cannot read the ground texture image");
  if (image.cols < 16 || image.rows < 16) return Status::error(options.texture_path + ": texture is smaller than 16x16");
  if (options.surface == Surface::kUniform) image.setTo(cv::mean(image));
  if (options.surface == Surface::kRepeat) {
    const int side = std::clamp(static_cast<int>(std::lround(options.repeat_m / options.texture_gsd_m)), 8,
                                std::min(image.cols, image.rows));
    const cv::Mat patch =
        image(cv::Rect((image.cols - side) / 2, (image.rows - side) / 2, side, side)).clone();
    cv::Mat tiled;
    cv::repeat(patch, image.rows / side + 1, image.cols / side + 1, tiled);
    image = tiled(cv::Rect(0, 0, image.cols, image.rows)).clone();
  }
  g.bgr_ = image;
  g.gsd_m_ = options.texture_gsd_m;
  bool mirror = options.tiling == GroundTiling::kMirror;
  if (options.tiling == GroundTiling::kAuto && coverage) {
    const Eigen::Vector4d e = g.extent_enu();
    const Eigen::Vector4d& c = *coverage;
    mirror = c[0] < e[0] || c[1] < e[1] || c[2] > e[2] || c[3] > e[3];
  }
  g.mip_ = MipTexture::from_bgr(image, 32, mirror);
  return g;
}

Eigen::Matrix3d GroundTexture::tex_from_ground() const {
  // col = E / gsd + (W - 1) / 2, row = -N / gsd + (H - 1) / 2: the texture centre is at the origin.
  Eigen::Matrix3d t;
  t << 1.0 / gsd_m_, 0, 0.5 * (bgr_.cols - 1),  //
      0, -1.0 / gsd_m_, 0.5 * (bgr_.rows - 1),   //
      0, 0, 1;
  return t;
}

Eigen::Vector4d GroundTexture::extent_enu() const {
  if (mip_.mirror) return {-1e9, -1e9, 1e9, 1e9};
  const double half_w = 0.5 * bgr_.cols * gsd_m_, half_h = 0.5 * bgr_.rows * gsd_m_;
  return {-half_w, -half_h, half_w, half_h};
}

MovingObject::State MovingObject::state_at(double t_s) const {
  State s;
  Eigen::Vector2d direction;
  for (int axis = 0; axis < 2; ++axis) {
    const double lo = bounds[axis], hi = bounds[axis + 2], span = hi - lo;
    const double v = velocity[axis];
    if (span <= 0.0) {
      s.centre[axis] = lo;
      direction[axis] = 0.0;
      continue;
    }
    // Reflection at the box edges is a triangle wave of period 2 * span.
    double y = std::fmod(start[axis] - lo + v * t_s, 2.0 * span);
    if (y < 0) y += 2.0 * span;
    const bool forward = y <= span;
    s.centre[axis] = forward ? lo + y : lo + 2.0 * span - y;
    direction[axis] = forward ? v : -v;
  }
  s.heading_deg = direction.squaredNorm() > 0 ? std::atan2(direction.x(), direction.y()) / kDegToRad : 0.0;
  return s;
}

Eigen::Matrix3d MovingObject::tex_from_ground(double t_s) const {
  const State s = state_at(t_s);
  const Eigen::Vector2d fwd(std::sin(s.heading_deg * kDegToRad), std::cos(s.heading_deg * kDegToRad));
  const Eigen::Vector2d right(fwd.y(), -fwd.x());
  const double cx = 0.5 * (texture.levels[0].cols - 2 * texture.border - 1);
  const double cy = 0.5 * (texture.levels[0].rows - 2 * texture.border - 1);
  // ground = centre + gsd * ((col - cx) * fwd + (row - cy) * right)
  Eigen::Matrix3d ground_from_tex;
  ground_from_tex << gsd_m * fwd.x(), gsd_m * right.x(), s.centre.x() - gsd_m * (cx * fwd.x() + cy * right.x()),
      gsd_m * fwd.y(), gsd_m * right.y(), s.centre.y() - gsd_m * (cx * fwd.y() + cy * right.y()),  //
      0, 0, 1;
  return ground_from_tex.inverse();
}

std::vector<MovingObject> make_moving_objects(const Scenario& scenario, const GroundTexture& ground) {
  const GroundOptions& g = scenario.options().ground;
  std::vector<MovingObject> objects;
  if (g.objects <= 0) return objects;
  std::mt19937_64 rng(mix_seed(scenario.options().seed, 0xB0B, 0));
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  // Objects move where the cameras look, inside the texture.
  const Eigen::Vector4d cover = scenario.nominal_coverage_enu();
  const Eigen::Vector4d extent = ground.extent_enu();
  const double margin = 1.5;
  Eigen::Vector4d box(std::max(cover[0], extent[0] + margin), std::max(cover[1], extent[1] + margin),
                      std::min(cover[2], extent[2] - margin), std::min(cover[3], extent[3] - margin));
  if (box[2] < box[0]) box[0] = box[2] = 0.5 * (box[0] + box[2]);
  if (box[3] < box[1]) box[1] = box[3] = 0.5 * (box[1] + box[3]);
  const cv::Mat& bgr = ground.bgr();
  for (int i = 0; i < g.objects; ++i) {
    MovingObject o;
    o.gsd_m = ground.gsd_m();
    o.bounds = box;
    o.start = {box[0] + unit(rng) * (box[2] - box[0]), box[1] + unit(rng) * (box[3] - box[1])};
    const double heading = unit(rng) * 2.0 * std::numbers::pi;
    const double speed = g.object_speed_mps * (0.5 + unit(rng));
    o.velocity = speed * Eigen::Vector2d(std::sin(heading), std::cos(heading));
    const int cols = std::max(4, static_cast<int>(std::lround(o.length_m / o.gsd_m)));
    const int rows = std::max(2, static_cast<int>(std::lround(o.width_m / o.gsd_m)));
    cv::Mat patch;
    if (cols < bgr.cols && rows < bgr.rows) {
      const int x = static_cast<int>(unit(rng) * (bgr.cols - cols));
      const int y = static_cast<int>(unit(rng) * (bgr.rows - rows));
      patch = cv::Scalar::all(255) - bgr(cv::Rect(x, y, cols, rows));
    } else {
      patch = cv::Mat(rows, cols, CV_8UC3, cv::Scalar(40, 40, 220));
    }
    // A dark outline keeps objects visible on uniform ground.
    cv::rectangle(patch, cv::Rect(0, 0, cols, rows), cv::Scalar(20, 20, 20), std::max(1, rows / 12));
    o.texture = MipTexture::from_bgr(patch, 8);
    objects.push_back(std::move(o));
  }
  return objects;
}

namespace {

// The moving objects over a render of the image-plane region `full` (premultiplied CV_8UC4).
void add_objects(const Scenario& scenario, const std::vector<MovingObject>& objects, const UavFrame& frame,
               const cv::Rect& full, int supersample, cv::Mat* premult) {
  const double t = scenario.seconds_since_start(frame.t_us);
  for (const MovingObject& o : objects) {
    // Over relief an object lies flat at the height under its centre (occlusion is not modelled).
    Eigen::Matrix3d object_ground_from_cam = frame.ground_from_cam;
    if (!scenario.terrain().flat()) {
      const Eigen::Vector2d c = o.state_at(t).centre;
      CameraPose lowered = frame.pose;
      lowered.position.z() -= scenario.terrain().height(c.x(), c.y());
      object_ground_from_cam = ground_from_cam(scenario.intrinsics().camera_matrix, lowered);
    }
    const Eigen::Matrix3d cam_from_ground = object_ground_from_cam.inverse();
    const Eigen::Matrix3d tex_from_img = o.tex_from_ground(t) * object_ground_from_cam;
    const Eigen::Matrix3d img_from_tex = cam_from_ground * o.tex_from_ground(t).inverse();
    const cv::Size t0 = o.texture.levels[0].size() - cv::Size(2 * o.texture.border, 2 * o.texture.border);
    double x0 = 1e9, y0 = 1e9, x1 = -1e9, y1 = -1e9;
    for (const Eigen::Vector2d& corner : {Eigen::Vector2d(-0.5, -0.5), Eigen::Vector2d(t0.width - 0.5, -0.5),
                                         Eigen::Vector2d(-0.5, t0.height - 0.5),
                                         Eigen::Vector2d(t0.width - 0.5, t0.height - 0.5)}) {
      const Eigen::Vector2d p = apply_homography(img_from_tex, corner).cwiseMax(-1e6).cwiseMin(1e6);
      x0 = std::min(x0, p.x()), y0 = std::min(y0, p.y()), x1 = std::max(x1, p.x()), y1 = std::max(y1, p.y());
    }
    const cv::Rect box = cv::Rect(cv::Point(static_cast<int>(std::floor(x0)) - 1, static_cast<int>(std::floor(y0)) - 1),
                                  cv::Point(static_cast<int>(std::ceil(x1)) + 2, static_cast<int>(std::ceil(y1)) + 2)) &
                         full;
    if (box.empty()) continue;
    cv::Mat& patch = workspace().patch;
    sample_texture(o.texture, tex_from_img, box, &patch, supersample);
    cv::Mat dst = (*premult)(box - full.tl());
    for (int r = 0; r < box.height; ++r) {
      const cv::Vec4b* s = patch.ptr<cv::Vec4b>(r);
      cv::Vec4b* d = dst.ptr<cv::Vec4b>(r);
      for (int c = 0; c < box.width; ++c) {
        const int a = s[c][3];
        if (a == 0) continue;
        for (int ch = 0; ch < 4; ++ch) d[c][ch] = cv::saturate_cast<uchar>(s[c][ch] + d[c][ch] * (255 - a) / 255.0);
      }
    }
  }
}

}  // namespace

void render_frame(const Scenario& scenario, const GroundTexture& ground, const std::vector<MovingObject>& objects,
                  int uav, const UavFrame& frame, RenderedFrame* rendered) {
  const CameraIntrinsics& k = scenario.intrinsics();
  // A distorting lens: the pinhole image over the (wider) region its pixels see, distorted afterwards.
  const LensDistortion& lens = scenario.lens();
  const cv::Rect full = lens.active() ? lens.pinhole_roi() : cv::Rect(0, 0, k.width, k.height);
  cv::Mat& premult = workspace().premult;
  const int supersample = scenario.options().camera.supersample;
  const Terrain& terrain = scenario.terrain();
  if (terrain.flat()) {
    sample_texture(ground.mip(), ground.tex_from_ground() * frame.ground_from_cam, full, &premult, supersample);
  } else {
    const Eigen::Matrix3d ray_from_img = frame.pose.enu_from_cam * k.camera_matrix.inverse();
    const HeightRaster heights =
        sample_heights(terrain, seen_ground_box(frame.pose.position, ray_from_img, full, terrain), 0.05);
    ReliefView view;
    view.centre = frame.pose.position;
    view.ray_from_img = ray_from_img;
    view.tex_from_ground = ground.tex_from_ground();
    view.heights = &heights;
    sample_texture(ground.mip(), ground.tex_from_ground() * frame.ground_from_cam, full, &premult, supersample, &view);
  }
  if (!objects.empty()) add_objects(scenario, objects, frame, full, supersample, &premult);
  if (lens.active()) premult = lens.distort(premult);

  RenderedFrame& out = *rendered;
  int64_t valid = 0;
  for (int r = 0; r < premult.rows; ++r) {
    const cv::Vec4b* p = premult.ptr<cv::Vec4b>(r);
    for (int c = 0; c < premult.cols; ++c) valid += p[c][3] == 255;
  }
  out.valid_fraction = static_cast<double>(valid) / static_cast<double>(premult.total());

  // Camera response: per-channel gain on what was seen, sensor noise, fill where nothing was seen.
  const std::array<double, 3> gain = scenario.gain_bgr(uav);
  const double sigma = scenario.options().photometric.noise_sigma;
  out.bgr.create(premult.size(), CV_8UC3);
  const uint64_t noise_seed = mix_seed(scenario.options().seed, 0xA015E, static_cast<uint64_t>(uav),
                                       static_cast<uint64_t>(frame.frame));
  for (int r = 0; r < premult.rows; ++r) {
    const cv::Vec4b* p = premult.ptr<cv::Vec4b>(r);
    cv::Vec3b* o = out.bgr.ptr<cv::Vec3b>(r);
    uint64_t counter = mix_seed(noise_seed, static_cast<uint64_t>(r));
    for (int c = 0; c < premult.cols; ++c) {
      const double alpha = p[c][3] / 255.0;
      for (int ch = 0; ch < 3; ++ch) {
        double noise = 0.0;
        if (sigma > 0) {
          // Irwin-Hall: the sum of four 16-bit uniforms, scaled to unit variance, is close to Gaussian.
          const uint64_t bits = splitmix64(counter++);
          const double sum = static_cast<double>((bits & 0xFFFF) + ((bits >> 16) & 0xFFFF) +
                                                 ((bits >> 32) & 0xFFFF) + ((bits >> 48) & 0xFFFF)) /
                             65535.0;
          noise = (sum - 2.0) * std::sqrt(3.0) * sigma;
        }
        const double v = gain[static_cast<size_t>(ch)] * p[c][ch] + alpha * noise + (1.0 - alpha) * kFillBgr[static_cast<size_t>(ch)];
        o[c][ch] = cv::saturate_cast<uchar>(v);
      }
    }
  }
}

RenderedFrame render_frame(const Scenario& scenario, const GroundTexture& ground,
                           const std::vector<MovingObject>& objects, int uav, const UavFrame& frame) {
  RenderedFrame out;
  render_frame(scenario, ground, objects, uav, frame, &out);
  return out;
}

}  // namespace skystitch
