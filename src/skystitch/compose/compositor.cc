#include "skystitch/compose/compositor.h"

#include <algorithm>
#include <array>
#include <cstdint>
#include <atomic>
#include <functional>
#include <cmath>
#include <limits>
#include <stdexcept>

#include <Eigen/Dense>
#include <opencv2/imgproc.hpp>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "skystitch/geometry/homography.h"
#include "skystitch/geometry/opencv_bridge.h"
#include "skystitch/geometry/polygon.h"
#include "skystitch/util/timer.h"

namespace skystitch {

const char* blend_mode_name(BlendMode m) {
  switch (m) {
    case BlendMode::kMultiBand: return "multiband";
    case BlendMode::kFeather: return "feather";
    case BlendMode::kNone: return "none";
  }
  return "none";
}

OptionProblems ComposeOptions::check() const {
  return OptionProblems()
      .in_range("bands", bands, 1, 8)
      .at_least("feather_px", feather_px, 1)
      .above("gain_noise_sigma", gain_noise_sigma, 0.0)
      .above("gain_prior_sigma", gain_prior_sigma, 0.0)
      .at_least("tile_px", tile_px, 16);
}

namespace {

constexpr uint8_t kNoLabel = 255;

struct Warped {
  bool valid = false;
  cv::Rect roi;      // in the canvas
  cv::Mat image;     // CV_8UC3, roi-sized
  cv::Mat mask;      // CV_8U, 255 where the frame has data
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();  // frame centre in the canvas
};

// The canvas pixels under the bounding box of a frame's outline, clipped to the canvas. False when
// the outline is off the canvas, not finite, or absurdly large (a placement near the horizon).
bool outline_roi(const Canvas& canvas, const Polygon& outline, cv::Rect* roi) {
  if (outline.empty()) return false;
  double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
  for (const Eigen::Vector2d& p : outline) {
    if (!p.allFinite()) return false;
    x0 = std::min(x0, p.x()), y0 = std::min(y0, p.y()), x1 = std::max(x1, p.x()), y1 = std::max(y1, p.y());
  }
  const double big = 1e7;
  if (x1 < 0 || y1 < 0 || x0 > canvas.width - 1 || y0 > canvas.height - 1 || x1 - x0 > big || y1 - y0 > big)
    return false;
  roi->x = static_cast<int>(std::floor(std::max(x0, 0.0)));
  roi->y = static_cast<int>(std::floor(std::max(y0, 0.0)));
  roi->width = static_cast<int>(std::ceil(std::min(x1, canvas.width - 1.0))) - roi->x + 1;
  roi->height = static_cast<int>(std::ceil(std::min(y1, canvas.height - 1.0))) - roi->y + 1;
  *roi &= cv::Rect(0, 0, canvas.width, canvas.height);
  return roi->width > 0 && roi->height > 0;
}

Warped warp_source(const Canvas& canvas, const ComposeSource& s) {
  Warped w;
  const cv::Mat& img = *s.image;
  const Polygon outline = transform_polygon(s.pano_from_cam, rectangle(0.5, 0.5, img.cols - 1.5, img.rows - 1.5));
  cv::Rect roi;
  if (!outline_roi(canvas, outline, &roi)) return w;
  const Eigen::Matrix3d cam_from_roi =
      s.pano_from_cam.inverse() * (Eigen::Matrix3d() << 1, 0, roi.x, 0, 1, roi.y, 0, 0, 1).finished();
  cv::warpPerspective(img, w.image, cv_matrix(cam_from_roi), roi.size(), cv::INTER_LINEAR | cv::WARP_INVERSE_MAP,
                      cv::BORDER_CONSTANT, cv::Scalar(0, 0, 0));
  w.mask = cv::Mat::zeros(roi.size(), CV_8U);
  constexpr int kShift = 8;
  std::vector<cv::Point> poly;
  for (const Eigen::Vector2d& p : outline)
    poly.emplace_back(cvRound((p.x() - roi.x) * (1 << kShift)), cvRound((p.y() - roi.y) * (1 << kShift)));
  cv::fillConvexPoly(w.mask, poly, cv::Scalar(255), cv::LINE_8, kShift);
  w.roi = roi;
  w.centre = apply_homography(s.pano_from_cam, {(img.cols - 1) / 2.0, (img.rows - 1) / 2.0});
  w.valid = true;
  return w;
}

// What gain compensation needs of one pair of sources: how many samples of their overlap, and the
// mean B, G, R of each over them.
struct OverlapStats {
  int i = 0, j = 0;
  double count = 0;
  cv::Vec3d mean_i, mean_j;
};

// Per-channel gains minimising sum_ij N_ij ((g_i m_ij - g_j m_ji)^2 / sn^2 + ((1 - g_i)^2 + (1 - g_j)^2) / sg^2)
// with m_ij the mean of source i over its overlap with j (the error model of OpenCV's GainCompensator).
std::vector<cv::Vec3d> solve_gains(size_t n, const std::vector<OverlapStats>& stats, const ComposeOptions& o) {
  std::vector<cv::Vec3d> gains(n, cv::Vec3d(1, 1, 1));
  std::vector<Eigen::MatrixXd> a(3, Eigen::MatrixXd::Zero(n, n));
  std::vector<Eigen::VectorXd> b(3, Eigen::VectorXd::Zero(n));
  const double sn2 = o.gain_noise_sigma * o.gain_noise_sigma, sg2 = o.gain_prior_sigma * o.gain_prior_sigma;
  for (size_t i = 0; i < n; ++i)
    for (int c = 0; c < 3; ++c) a[c](i, i) += 1e-6, b[c](i) += 1e-6;  // isolated sources keep gain 1
  for (const OverlapStats& st : stats) {
    if (st.count < 16) continue;
    const double count = st.count;
    for (int c = 0; c < 3; ++c) {
      const double mi = st.mean_i[c], mj = st.mean_j[c];
      a[c](st.i, st.i) += count * (mi * mi / sn2 + 1 / sg2);
      a[c](st.j, st.j) += count * (mj * mj / sn2 + 1 / sg2);
      a[c](st.i, st.j) -= count * mi * mj / sn2;
      a[c](st.j, st.i) -= count * mi * mj / sn2;
      b[c](st.i) += count / sg2;
      b[c](st.j) += count / sg2;
    }
  }
  for (int c = 0; c < 3; ++c) {
    const Eigen::VectorXd g = a[c].ldlt().solve(b[c]);
    for (size_t i = 0; i < n; ++i)
      if (std::isfinite(g(i)) && g(i) > 0.2 && g(i) < 5.0) gains[i][c] = g(i);
  }
  return gains;
}

// The overlap statistics of warped sources, from every second pixel of every second row.
std::vector<cv::Vec3d> solve_gains(const std::vector<Warped>& w, const ComposeOptions& o) {
  const int n = static_cast<int>(w.size());
  std::vector<OverlapStats> stats;
  for (int i = 0; i < n; ++i) {
    if (!w[i].valid) continue;
    for (int j = i + 1; j < n; ++j) {
      if (!w[j].valid) continue;
      const cv::Rect r = w[i].roi & w[j].roi;
      if (r.area() <= 0) continue;
      OverlapStats st;
      st.i = i, st.j = j;
      for (int y = r.y; y < r.y + r.height; y += 2) {
        const uint8_t* mi = w[i].mask.ptr<uint8_t>(y - w[i].roi.y) - w[i].roi.x;
        const uint8_t* mj = w[j].mask.ptr<uint8_t>(y - w[j].roi.y) - w[j].roi.x;
        const cv::Vec3b* pi = w[i].image.ptr<cv::Vec3b>(y - w[i].roi.y) - w[i].roi.x;
        const cv::Vec3b* pj = w[j].image.ptr<cv::Vec3b>(y - w[j].roi.y) - w[j].roi.x;
        for (int x = r.x; x < r.x + r.width; x += 2) {
          if (!mi[x] || !mj[x]) continue;
          st.count += 1;
          for (int c = 0; c < 3; ++c) st.mean_i[c] += pi[x][c], st.mean_j[c] += pj[x][c];
        }
      }
      if (st.count <= 0) continue;
      st.mean_i /= st.count;
      st.mean_j /= st.count;
      stats.push_back(st);
    }
  }
  return solve_gains(w.size(), stats, o);
}

// Laplacian-pyramid blend of the sources present in canvas region `region`; writes the pixels of
// `tile` (inside region) into *out.
void blend_tile(const cv::Rect& region, const cv::Rect& tile, const cv::Mat& labels, const cv::Mat& hard,
                const std::vector<Warped>& w, const std::vector<int>& present, int bands, cv::Mat* out) {
  std::vector<cv::Mat> acc(bands + 1), wsum(bands + 1);
  cv::Mat base;  // the hard composite, where a source has no pixels of its own
  hard(region).convertTo(base, CV_32FC3);
  const cv::Mat lab = labels(region);
  for (int s : present) {
    cv::Mat img = base.clone();
    const cv::Rect in = region & w[s].roi;
    if (in.area() > 0) {
      cv::Mat src, m;
      w[s].image(in - w[s].roi.tl()).convertTo(src, CV_32FC3);
      m = w[s].mask(in - w[s].roi.tl());
      src.copyTo(img(in - region.tl()), m);
    }
    cv::Mat weight;
    cv::compare(lab, cv::Scalar(s), weight, cv::CMP_EQ);
    weight.convertTo(weight, CV_32F, 1.0 / 255.0);
    // Gaussian pyramids of image and weight; Laplacian of the image.
    std::vector<cv::Mat> gi(bands + 1), gw(bands + 1);
    gi[0] = img;
    gw[0] = weight;
    for (int l = 1; l <= bands; ++l) {
      cv::pyrDown(gi[l - 1], gi[l]);
      cv::pyrDown(gw[l - 1], gw[l]);
    }
    for (int l = 0; l <= bands; ++l) {
      cv::Mat lap;
      if (l < bands) {
        cv::Mat up;
        cv::pyrUp(gi[l + 1], up, gi[l].size());
        lap = gi[l] - up;
      } else {
        lap = gi[l];
      }
      cv::Mat w3;
      cv::cvtColor(gw[l], w3, cv::COLOR_GRAY2BGR);
      if (acc[l].empty()) {
        acc[l] = lap.mul(w3);
        wsum[l] = gw[l].clone();
      } else {
        acc[l] += lap.mul(w3);
        wsum[l] += gw[l];
      }
    }
  }
  for (int l = 0; l <= bands; ++l) {
    cv::Mat inv;
    cv::max(wsum[l], 1e-6f, inv);
    cv::divide(1.0, inv, inv);
    cv::Mat inv3;
    cv::cvtColor(inv, inv3, cv::COLOR_GRAY2BGR);
    acc[l] = acc[l].mul(inv3);
  }
  cv::Mat result = acc[bands];
  for (int l = bands - 1; l >= 0; --l) {
    cv::Mat up;
    cv::pyrUp(result, up, acc[l].size());
    result = up + acc[l];
  }
  cv::Mat result8;
  result(tile - region.tl()).convertTo(result8, CV_8UC3);
  cv::Mat covered;
  cv::compare(labels(tile), cv::Scalar(kNoLabel), covered, cv::CMP_NE);
  result8.copyTo((*out)(tile), covered);
}

// --- The tiled renderer (feather and hard seams) ---------------------------------------------
//
// Every canvas pixel is computed once, from the sources that cover it, without warping whole
// frames: the canvas is cut into tiles, and a tile that lies wholly inside one source's Voronoi cell
// (nearest frame centre), farther than the feather width from every other cell and from that
// frame's border, is one warp of that source. Only the tiles along seams and frame borders are
// blended pixel by pixel. The cross-fade weights are analytic: a source's weight falls linearly with
// its distance beyond the bisector between its centre and the nearest covering centre (a straight
// line, so a tile's distances are bounded by its corners), times a ramp at its own frame border.

struct Placement {
  bool valid = false;
  const cv::Mat* image = nullptr;
  Eigen::Matrix3d cam_from_pano = Eigen::Matrix3d::Identity();
  cv::Rect bbox;  // in the canvas
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();
  cv::Vec3f gain{1, 1, 1};
  bool unit_gain = true;                  // every gain within 0.2 % of 1: nothing to apply
  std::array<uint16_t, 3> gain_q8{256, 256, 256};  // B, G, R gains x 256
};

// Multiplies a BGR region by per-channel gains in place: v' = min(255, floor((v + 1/2) g_q8 / 256)),
// which is v for a gain of 1. Sixteen pixels at a time with SSE2 in 16-bit fixed point (a scalar
// table loop took longer than the warps themselves); the rest of a row one byte at a time.
void apply_gains(cv::Mat dst, const std::array<uint16_t, 3>& q8) {
  auto one = [&](uint8_t v, int c) {
    const uint32_t out = ((static_cast<uint32_t>(v) << 8 | 0x80) * q8[c]) >> 16;
    return static_cast<uint8_t>(std::min<uint32_t>(out, 255));
  };
#if defined(__SSE2__)
  // The channel pattern repeats every 3 bytes, so 48 bytes (16 pixels) use three pairs of vectors.
  __m128i mul[6];
  for (int k = 0; k < 6; ++k) {
    alignas(16) uint16_t lanes[8];
    for (int l = 0; l < 8; ++l) lanes[l] = q8[(8 * k + l) % 3];
    mul[k] = _mm_load_si128(reinterpret_cast<const __m128i*>(lanes));
  }
  const __m128i zero = _mm_setzero_si128(), half = _mm_set1_epi16(0x80);
#endif
  const int bytes = 3 * dst.cols;
  for (int y = 0; y < dst.rows; ++y) {
    uint8_t* p = dst.ptr<uint8_t>(y);
    int x = 0;
#if defined(__SSE2__)
    for (; x + 48 <= bytes; x += 48) {
      for (int j = 0; j < 3; ++j) {
        __m128i* at = reinterpret_cast<__m128i*>(p + x + 16 * j);
        const __m128i v = _mm_loadu_si128(at);
        const __m128i lo = _mm_mulhi_epu16(_mm_or_si128(_mm_unpacklo_epi8(zero, v), half), mul[2 * j]);
        const __m128i hi = _mm_mulhi_epu16(_mm_or_si128(_mm_unpackhi_epi8(zero, v), half), mul[2 * j + 1]);
        _mm_storeu_si128(at, _mm_packus_epi16(lo, hi));
      }
    }
#endif
    for (; x < bytes; ++x) p[x] = one(p[x], x % 3);
  }
}

Placement place_source(const Canvas& canvas, const ComposeSource& s) {
  Placement p;
  const cv::Mat& img = *s.image;
  const Polygon outline = transform_polygon(s.pano_from_cam, rectangle(0, 0, img.cols - 1, img.rows - 1));
  if (!outline_roi(canvas, outline, &p.bbox)) return p;
  p.cam_from_pano = s.pano_from_cam.inverse();
  if (!p.cam_from_pano.allFinite()) return p;
  p.image = &img;
  p.centre = apply_homography(s.pano_from_cam, {(img.cols - 1) / 2.0, (img.rows - 1) / 2.0});
  p.valid = p.centre.allFinite();
  return p;
}

// Gains from the canvas sampled on a grid (every kStep px): at each grid point, the nearest pixel
// of every source covering it, summed per pair. No frame is warped; thousands of points per overlap
// give its means to a fraction of a grey level.
std::vector<cv::Vec3d> sampled_gains(const Canvas& canvas, const std::vector<Placement>& ps, const ComposeOptions& o,
                                     ThreadPool* pool) {
  const int n = static_cast<int>(ps.size());
  constexpr int kStep = 16;
  const int rows = (canvas.height + kStep - 1) / kStep;
  // Per grid row, per pair (i < j): count and the sums of i and of j.
  struct Sums {
    double count = 0;
    cv::Vec3d si, sj;
  };
  const int tasks = std::min(rows, 8);
  std::vector<std::vector<Sums>> per_task(tasks, std::vector<Sums>(static_cast<size_t>(n) * n));
  parallel_for(pool, static_cast<size_t>(tasks), [&](size_t task) {
    std::vector<int> cover;
    std::vector<const uint8_t*> px(n);
    for (int r = static_cast<int>(task); r < rows; r += tasks) {
    const double y = static_cast<double>(r) * kStep + kStep / 2;
    for (int x = kStep / 2; x < canvas.width; x += kStep) {
      cover.clear();
      for (int s = 0; s < n; ++s) {
        if (!ps[s].valid || !ps[s].bbox.contains(cv::Point(x, static_cast<int>(y)))) continue;
        const Eigen::Vector3d q = ps[s].cam_from_pano * Eigen::Vector3d(x, y, 1);
        if (!(q.z() > 1e-12)) continue;
        const double iz = 1.0 / q.z();
        const int u = static_cast<int>(q.x() * iz + 0.5), v = static_cast<int>(q.y() * iz + 0.5);
        if (!(q.x() * iz > -0.5 && q.y() * iz > -0.5) || u >= ps[s].image->cols || v >= ps[s].image->rows) continue;
        px[s] = ps[s].image->ptr<uint8_t>(v) + 3 * u;
        cover.push_back(s);
      }
      for (size_t a = 0; a < cover.size(); ++a) {
        for (size_t b = a + 1; b < cover.size(); ++b) {
          Sums& sum = per_task[task][cover[a] * n + cover[b]];
          sum.count += 1;
          for (int c = 0; c < 3; ++c) sum.si[c] += px[cover[a]][c], sum.sj[c] += px[cover[b]][c];
        }
      }
    }
    }
  });
  std::vector<OverlapStats> stats;
  for (int i = 0; i < n; ++i) {
    for (int j = i + 1; j < n; ++j) {
      OverlapStats st;
      st.i = i, st.j = j;
      for (int r = 0; r < tasks; ++r) {
        const Sums& sum = per_task[r][i * n + j];
        st.count += sum.count;
        st.mean_i += sum.si;
        st.mean_j += sum.sj;
      }
      if (st.count <= 0) continue;
      st.mean_i /= st.count;
      st.mean_j /= st.count;
      // Weighted like the pixel counts of the warped-frame form (every second pixel and row).
      st.count *= kStep * kStep / 4.0;
      stats.push_back(st);
    }
  }
  return solve_gains(ps.size(), stats, o);
}

inline void bilinear(const cv::Mat& img, float u, float v, float* bgr) {
  const int x0 = static_cast<int>(u), y0 = static_cast<int>(v);
  const float fx = u - static_cast<float>(x0), fy = v - static_cast<float>(y0);
  const int x1 = std::min(x0 + 1, img.cols - 1), y1 = std::min(y0 + 1, img.rows - 1);
  const uint8_t* r0 = img.ptr<uint8_t>(y0);
  const uint8_t* r1 = img.ptr<uint8_t>(y1);
  for (int c = 0; c < 3; ++c) {
    const float top = r0[3 * x0 + c] + fx * (r0[3 * x1 + c] - r0[3 * x0 + c]);
    const float bottom = r1[3 * x0 + c] + fx * (r1[3 * x1 + c] - r1[3 * x0 + c]);
    bgr[c] = top + fy * (bottom - top);
  }
}

// Warps source `p` into `dst` (a canvas region at `origin`), then applies its gains (unless they
// are 1). Over a tile the homography is its first-order expansion at the tile's centre to within a
// thousandth of a pixel (the error is second order in the perspective terms), and an affine warp
// costs half a perspective one; the corners check it, and a tile where it is not close enough is
// warped in perspective.
void warp_into(const Placement& p, const cv::Point& origin, cv::Mat dst, int border) {
  const cv::Mat& img = *p.image;
  const Eigen::Matrix3d cam_from_tile =
      p.cam_from_pano * (Eigen::Matrix3d() << 1, 0, origin.x, 0, 1, origin.y, 0, 0, 1).finished();
  const double cx = (dst.cols - 1) / 2.0, cy = (dst.rows - 1) / 2.0;
  const Eigen::Vector3d q = cam_from_tile * Eigen::Vector3d(cx, cy, 1);
  bool affine = q.z() > 1e-12;
  cv::Matx23d a;
  if (affine) {
    // Jacobian of (u, v) = (h0 . x, h1 . x) / (h2 . x) at the centre.
    const double u = q.x() / q.z(), v = q.y() / q.z();
    const Eigen::Matrix3d& h = cam_from_tile;
    const double j00 = (h(0, 0) - u * h(2, 0)) / q.z(), j01 = (h(0, 1) - u * h(2, 1)) / q.z();
    const double j10 = (h(1, 0) - v * h(2, 0)) / q.z(), j11 = (h(1, 1) - v * h(2, 1)) / q.z();
    a = cv::Matx23d(j00, j01, u - j00 * cx - j01 * cy, j10, j11, v - j10 * cx - j11 * cy);
    for (int c = 0; c < 4 && affine; ++c) {
      const double x = (c & 1) ? dst.cols - 1 : 0, y = (c & 2) ? dst.rows - 1 : 0;
      const Eigen::Vector3d e = cam_from_tile * Eigen::Vector3d(x, y, 1);
      affine = e.z() > 1e-12 && std::hypot(e.x() / e.z() - (a(0, 0) * x + a(0, 1) * y + a(0, 2)),
                                           e.y() / e.z() - (a(1, 0) * x + a(1, 1) * y + a(1, 2))) < 1e-3;
    }
  }
  if (affine) {
    cv::warpAffine(img, dst, a, dst.size(), cv::INTER_LINEAR | cv::WARP_INVERSE_MAP, border, cv::Scalar::all(0));
  } else {
    cv::warpPerspective(img, dst, cv_matrix(cam_from_tile), dst.size(), cv::INTER_LINEAR | cv::WARP_INVERSE_MAP, border,
                        cv::Scalar::all(0));
  }
  if (!p.unit_gain) apply_gains(dst, p.gain_q8);
}

struct TileCounts {
  std::vector<int> pixels;
  bool seam = false;
};

// The geometry of one frame set on the canvas: where a canvas point falls in each source, the
// Voronoi distances, and whether one source owns a region outright.
class TileGeometry {
 public:
  TileGeometry(const std::vector<Placement>& ps, double feather) : ps_(ps), feather_(feather) {}

  // Where canvas point (x, y) falls in source s: false when outside its frame; *border the distance
  // to the frame's edge (px of the frame).
  bool map(int s, double x, double y, double* u, double* v, double* border) const {
    const Eigen::Matrix3d& h = ps_[s].cam_from_pano;
    const double z = h(2, 0) * x + h(2, 1) * y + h(2, 2);
    if (!(z > 1e-12)) return false;
    *u = (h(0, 0) * x + h(0, 1) * y + h(0, 2)) / z;
    *v = (h(1, 0) * x + h(1, 1) * y + h(1, 2)) / z;
    const int wmax = ps_[s].image->cols - 1, hmax = ps_[s].image->rows - 1;
    if (!(*u >= 0 && *v >= 0 && *u <= wmax && *v <= hmax)) return false;
    *border = std::min(std::min(*u, *v), std::min(wmax - *u, hmax - *v));
    return true;
  }
  // Source s covers the four corners of r, at least `margin` inside its frame.
  bool covers(int s, const cv::Rect& r, double margin) const {
    for (int c = 0; c < 4; ++c) {
      double u, v, b;
      if (!map(s, corner_x(r, c), corner_y(r, c), &u, &v, &b) || b < margin) return false;
    }
    return true;
  }
  double d2(int s, double x, double y) const { return (Eigen::Vector2d(x, y) - ps_[s].centre).squaredNorm(); }
  // Signed distance of (x, y) from the bisector of s and t, positive on t's side (nearer t).
  double beyond(int s, int t, double x, double y) const {
    const double gap = (ps_[s].centre - ps_[t].centre).norm();
    return gap > 1e-9 ? (d2(s, x, y) - d2(t, x, y)) / (2 * gap) : 0.0;
  }
  // The source that owns all of `r`, or -1: it covers every corner (with `feather` to spare from
  // its border) and lies more than `feather` inside its cell from every other candidate's at every
  // corner (the frame minus its border band is convex, and bisector distances are affine).
  int owner_of(const cv::Rect& r, const std::vector<int>& among) const {
    int who = -1;
    double best = std::numeric_limits<double>::infinity();
    for (int s : among) {
      double u, v, b;
      if (map(s, r.x, r.y, &u, &v, &b) && d2(s, r.x, r.y) < best) best = d2(s, r.x, r.y), who = s;
    }
    if (who < 0 || !covers(who, r, feather_)) return -1;
    for (int c = 0; c < 4; ++c)
      for (int t : among)
        if (t != who && !(beyond(t, who, corner_x(r, c), corner_y(r, c)) > std::max(feather_, 0.5))) return -1;
    return who;
  }
  // Candidates that cannot reach `r` dropped: when a source L covers the whole region (its border
  // ramp does not matter: it only lowers weights), the nearest covering centre is never farther
  // than L's, so a source t whose bisector with L lies beyond feather * (its largest centre gap /
  // its gap to L) at every corner has no weight there. L is the covering source nearest the
  // region's centre, which culls the most.
  std::vector<int> reaching(const cv::Rect& r, const std::vector<int>& cand) const {
    const double cx = r.x + (r.width - 1) / 2.0, cy = r.y + (r.height - 1) / 2.0;
    int cover = -1;
    for (int s : cand)
      if (covers(s, r, 0.0) && (cover < 0 || d2(s, cx, cy) < d2(cover, cx, cy))) cover = s;
    if (cover < 0) return cand;
    std::vector<int> kept;
    for (int t : cand) {
      if (t == cover) {
        kept.push_back(t);
        continue;
      }
      double widest = 0;
      for (int q : cand) widest = std::max(widest, (ps_[t].centre - ps_[q].centre).norm());
      const double gap = std::max(1e-9, (ps_[t].centre - ps_[cover].centre).norm());
      bool far = true;
      for (int c = 0; c < 4 && far; ++c)
        far = beyond(t, cover, corner_x(r, c), corner_y(r, c)) > feather_ * widest / gap;
      if (!far) kept.push_back(t);
    }
    return kept;
  }

  static double corner_x(const cv::Rect& r, int c) { return (c & 1) ? r.x + r.width - 1 : r.x; }
  static double corner_y(const cv::Rect& r, int c) { return (c & 2) ? r.y + r.height - 1 : r.y; }

 private:
  const std::vector<Placement>& ps_;
  double feather_;
};

// One frame only (the panorama's edge): a warp, black beyond the frame's outline (convex), found
// per row as the span of pixel centres inside it.
void render_edge(const cv::Rect& rect, const Placement& p, int s, cv::Mat* pano, TileCounts* counts) {
  warp_into(p, rect.tl(), (*pano)(rect), cv::BORDER_REPLICATE);
  const Polygon outline =
      transform_polygon(p.cam_from_pano.inverse(), rectangle(0, 0, p.image->cols - 1, p.image->rows - 1));
  for (int y = rect.y; y < rect.y + rect.height; ++y) {
    double lo = std::numeric_limits<double>::infinity(), hi = -lo;
    for (size_t e = 0; e < outline.size(); ++e) {
      const Eigen::Vector2d& a = outline[e];
      const Eigen::Vector2d& b = outline[(e + 1) % outline.size()];
      if ((a.y() > y) == (b.y() > y) && a.y() != y) continue;
      if (a.y() == b.y()) {
        lo = std::min({lo, a.x(), b.x()}), hi = std::max({hi, a.x(), b.x()});
        continue;
      }
      const double x = a.x() + (y - a.y()) * (b.x() - a.x()) / (b.y() - a.y());
      lo = std::min(lo, x), hi = std::max(hi, x);
    }
    const int first = std::clamp(static_cast<int>(std::ceil(lo - 1e-9)), rect.x, rect.x + rect.width);
    const int last = std::clamp(static_cast<int>(std::floor(hi + 1e-9)) + 1, first, rect.x + rect.width);
    cv::Vec3b* row = pano->ptr<cv::Vec3b>(y);
    std::fill(row + rect.x, row + first, cv::Vec3b(0, 0, 0));
    std::fill(row + last, row + rect.x + rect.width, cv::Vec3b(0, 0, 0));
    counts->pixels[s] += last - first;
  }
}

// A seam between two frames s and t that both cover the tile clear of their borders: the weights
// are a function of the distance to their bisector, which is affine, so both are warped whole and
// cross-faded row by row.
void render_two(const cv::Rect& rect, const std::vector<Placement>& ps, int s, int t, double feather, cv::Mat* pano,
                TileCounts* counts) {
  cv::Mat ws(rect.size(), CV_8UC3), wt(rect.size(), CV_8UC3);
  warp_into(ps[s], rect.tl(), ws, cv::BORDER_REPLICATE);
  warp_into(ps[t], rect.tl(), wt, cv::BORDER_REPLICATE);
  // delta: distance beyond the bisector on s's side (nearer s), affine in the tile's pixels.
  const Eigen::Vector2d cs = ps[s].centre - Eigen::Vector2d(rect.x, rect.y);
  const Eigen::Vector2d ct = ps[t].centre - Eigen::Vector2d(rect.x, rect.y);
  const double gap = std::max(1e-9, (cs - ct).norm());
  const Eigen::Vector2d grad = (cs - ct) / gap;  // d delta / d (x, y)
  const double delta0 = (ct.squaredNorm() - cs.squaredNorm()) / (2 * gap);
  const float inv_f = static_cast<float>(1.0 / feather);
  for (int yy = 0; yy < rect.height; ++yy) {
    const uint8_t* a = ws.ptr<uint8_t>(yy);
    const uint8_t* b = wt.ptr<uint8_t>(yy);
    uint8_t* out = pano->ptr<uint8_t>(rect.y + yy) + 3 * rect.x;
    const float d0 = static_cast<float>(delta0 + grad.y() * yy), dx = static_cast<float>(grad.x());
    for (int xx = 0; xx < rect.width; ++xx) {
      const float d = d0 + dx * static_cast<float>(xx);
      // Weights 1 on the near side, 1 - |d| / feather on the far side; normalised.
      const float w_s = d >= 0 ? 1.0f : std::max(0.0f, 1.0f + d * inv_f);
      const float w_t = d <= 0 ? 1.0f : std::max(0.0f, 1.0f - d * inv_f);
      const float k = w_s / (w_s + w_t);
      counts->pixels[d >= 0 ? s : t] += 1;
      for (int c = 0; c < 3; ++c)
        out[3 * xx + c] = static_cast<uint8_t>(b[3 * xx + c] + k * (a[3 * xx + c] - b[3 * xx + c]) + 0.5f);
    }
  }
}

// The rest (junctions, frame borders): per pixel, in 8 px blocks; a block one source owns is a
// plain warp of it.
void render_pixels(const cv::Rect& rect, const std::vector<Placement>& ps, const std::vector<int>& cand,
                   const TileGeometry& geo, double feather, cv::Mat* pano, TileCounts* counts) {
  const int nc = static_cast<int>(cand.size());
  // Per candidate: its homography from tile pixels (small numbers, so floats keep 1e-4 px).
  struct Local {
    float h[9];
    float wmax, hmax;
    float cx, cy;  // centre, tile pixels
  };
  std::vector<Local> loc(nc);
  for (int i = 0; i < nc; ++i) {
    const Placement& p = ps[cand[i]];
    Eigen::Matrix3d m = p.cam_from_pano * (Eigen::Matrix3d() << 1, 0, rect.x, 0, 1, rect.y, 0, 0, 1).finished();
    m /= m.norm();
    for (int k = 0; k < 9; ++k) loc[i].h[k] = static_cast<float>(m(k / 3, k % 3));
    loc[i].wmax = static_cast<float>(p.image->cols - 1);
    loc[i].hmax = static_cast<float>(p.image->rows - 1);
    loc[i].cx = static_cast<float>(p.centre.x() - rect.x);
    loc[i].cy = static_cast<float>(p.centre.y() - rect.y);
  }
  std::vector<float> inv_gap(static_cast<size_t>(nc) * nc, 0.0f);
  for (int i = 0; i < nc; ++i)
    for (int j = 0; j < nc; ++j) {
      const double gap = (ps[cand[i]].centre - ps[cand[j]].centre).norm();
      inv_gap[i * nc + j] = gap > 1e-9 ? static_cast<float>(0.5 / gap) : 0.0f;
    }
  const float inv_feather = feather > 0 ? static_cast<float>(1.0 / feather) : 0.0f;
  std::vector<float> us(nc), vs(nc), borders(nc), dist2(nc);
  std::vector<char> in(nc);
  // Candidate i's pixel at (u, v) of its frame, times its gain and `weight`, added to acc.
  auto add = [&](int i, float u, float v, float weight, float* acc) {
    float bgr[3];
    bilinear(*ps[cand[i]].image, u, v, bgr);
    const cv::Vec3f& g = ps[cand[i]].gain;
    for (int c = 0; c < 3; ++c) acc[c] += weight * g[c] * bgr[c];
  };
  constexpr int kBlock = 8;
  for (int by = rect.y; by < rect.y + rect.height; by += kBlock) {
    for (int bx = rect.x; bx < rect.x + rect.width; bx += kBlock) {
      const cv::Rect block = cv::Rect(bx, by, kBlock, kBlock) & rect;
      const int who = geo.owner_of(block, cand);
      const int owned = who < 0 ? -1 : static_cast<int>(std::find(cand.begin(), cand.end(), who) - cand.begin());
      for (int yy = block.y - rect.y; yy < block.y - rect.y + block.height; ++yy) {
        cv::Vec3b* out = pano->ptr<cv::Vec3b>(rect.y + yy) + rect.x;
        const float y = static_cast<float>(yy);
        for (int xx = block.x - rect.x; xx < block.x - rect.x + block.width; ++xx) {
          const float x = static_cast<float>(xx);
          float acc[3] = {0, 0, 0};
          if (owned >= 0) {
            const int i = owned;
            const float* h = loc[i].h;
            const float iz = 1.0f / (h[6] * x + h[7] * y + h[8]);
            add(i, std::clamp((h[0] * x + h[1] * y + h[2]) * iz, 0.0f, loc[i].wmax),
                std::clamp((h[3] * x + h[4] * y + h[5]) * iz, 0.0f, loc[i].hmax), 1.0f, acc);
            for (int c = 0; c < 3; ++c) out[xx][c] = cv::saturate_cast<uint8_t>(acc[c]);
            continue;
          }
          int best = -1;
          for (int i = 0; i < nc; ++i) {
            const float* h = loc[i].h;
            const float z = h[6] * x + h[7] * y + h[8];
            in[i] = 0;
            if (!(z > 1e-20f)) continue;
            const float iz = 1.0f / z;
            const float u = (h[0] * x + h[1] * y + h[2]) * iz, v = (h[3] * x + h[4] * y + h[5]) * iz;
            if (!(u >= 0 && v >= 0 && u <= loc[i].wmax && v <= loc[i].hmax)) continue;
            in[i] = 1;
            us[i] = u, vs[i] = v;
            borders[i] = std::min(std::min(u, v), std::min(loc[i].wmax - u, loc[i].hmax - v));
            const float dx = x - loc[i].cx, dy = y - loc[i].cy;
            dist2[i] = dx * dx + dy * dy;
            if (best < 0 || dist2[i] < dist2[best]) best = i;
          }
          if (best < 0) {
            out[xx] = cv::Vec3b(0, 0, 0);
            continue;
          }
          ++counts->pixels[cand[best]];
          float total = 0;
          for (int i = 0; i < nc; ++i) {
            if (!in[i]) continue;
            float weight = 1.0f;
            if (feather > 0) {
              if (i != best) weight = 1.0f - (dist2[i] - dist2[best]) * inv_gap[best * nc + i] * inv_feather;
              weight *= std::min(1.0f, borders[i] * inv_feather);
            } else if (i != best) {
              continue;
            }
            if (weight <= 0) continue;
            add(i, us[i], vs[i], weight, acc);
            total += weight;
          }
          if (total <= 0) {  // at the very edge of the nearest frame, with no other frame near
            add(best, us[best], vs[best], 1.0f, acc);
            total = 1;
          }
          const float inv = 1.0f / total;
          for (int c = 0; c < 3; ++c) out[xx][c] = cv::saturate_cast<uint8_t>(acc[c] * inv);
        }
      }
      if (who >= 0) counts->pixels[who] += block.area();
    }
  }
}

// Renders canvas tile `rect` into *pano; `feather` is the cross-fade half-width (0: hard seams).
TileCounts render_tile(const cv::Rect& rect, const std::vector<Placement>& ps, double feather, cv::Mat* pano) {
  TileCounts counts;
  counts.pixels.assign(ps.size(), 0);
  std::vector<int> cand;
  for (size_t s = 0; s < ps.size(); ++s)
    if (ps[s].valid && (ps[s].bbox & rect).area() > 0) cand.push_back(static_cast<int>(s));
  if (cand.empty()) {
    (*pano)(rect).setTo(cv::Scalar::all(0));
    return counts;
  }
  const TileGeometry geo(ps, feather);
  const int owner = geo.owner_of(rect, cand);
  if (owner >= 0) {
    warp_into(ps[owner], rect.tl(), (*pano)(rect), cv::BORDER_REPLICATE);
    counts.pixels[owner] = rect.area();
    return counts;
  }
  // A large tile that is not one source's is split in four, down to 32 px: a warp call costs some
  // microseconds whatever its size, so the owned parts are warped in as few calls as possible.
  if (rect.width > 32 || rect.height > 32) {
    const int hw = (rect.width + 1) / 2, hh = (rect.height + 1) / 2;
    for (const cv::Rect& q : {cv::Rect(rect.x, rect.y, hw, hh), cv::Rect(rect.x + hw, rect.y, rect.width - hw, hh),
                              cv::Rect(rect.x, rect.y + hh, hw, rect.height - hh),
                              cv::Rect(rect.x + hw, rect.y + hh, rect.width - hw, rect.height - hh)}) {
      if (q.area() <= 0) continue;
      const TileCounts part = render_tile(q, ps, feather, pano);
      counts.seam = counts.seam || part.seam;
      for (size_t k = 0; k < part.pixels.size(); ++k) counts.pixels[k] += part.pixels[k];
    }
    return counts;
  }
  if (cand.size() == 1) {
    render_edge(rect, ps[cand.front()], cand.front(), pano, &counts);
    return counts;
  }
  counts.seam = true;
  if (feather > 0) cand = geo.reaching(rect, cand);
  if (cand.size() == 2 && feather > 0 && geo.covers(cand[0], rect, feather) && geo.covers(cand[1], rect, feather)) {
    render_two(rect, ps, cand[0], cand[1], feather, pano, &counts);
    return counts;
  }
  render_pixels(rect, ps, cand, geo, feather, pano, &counts);
  return counts;
}

ComposeReport render_tiled(const Canvas& canvas, const std::vector<ComposeSource>& sources, const ComposeOptions& o,
                           ThreadPool* pool, cv::Mat* pano) {
  ComposeReport report;
  const size_t n = sources.size();
  report.gains.assign(n, cv::Vec3d(1, 1, 1));
  report.pixels.assign(n, 0);
  std::vector<Placement> ps(n);
  {
    ScopedTimer t(&report.warp_ms);
    for (size_t i = 0; i < n; ++i) ps[i] = place_source(canvas, sources[i]);
  }
  if (o.gain_compensation) {
    ScopedTimer t(&report.gain_ms);
    report.gains = sampled_gains(canvas, ps, o, pool);
    for (size_t i = 0; i < n; ++i) {
      const cv::Vec3d& g = report.gains[i];
      if (std::abs(g[0] - 1) < 2e-3 && std::abs(g[1] - 1) < 2e-3 && std::abs(g[2] - 1) < 2e-3) continue;  // < 0.5 grey
      ps[i].gain = cv::Vec3f(static_cast<float>(g[0]), static_cast<float>(g[1]), static_cast<float>(g[2]));
      ps[i].unit_gain = false;
      for (int c = 0; c < 3; ++c)
        ps[i].gain_q8[c] = static_cast<uint16_t>(std::clamp(std::lround(g[c] * 256), 0L, 65535L));
    }
  }
  ScopedTimer t(&report.blend_ms);
  if (pano->size() != cv::Size(canvas.width, canvas.height) || pano->type() != CV_8UC3 || !pano->isContinuous())
    pano->create(canvas.height, canvas.width, CV_8UC3);
  constexpr int kTile = 128;
  const int tiles_x = (canvas.width + kTile - 1) / kTile, tiles_y = (canvas.height + kTile - 1) / kTile;
  std::vector<TileCounts> counts(static_cast<size_t>(tiles_x) * tiles_y);
  const double feather = o.blend == BlendMode::kFeather ? o.feather_px : 0.0;
  parallel_for(pool, counts.size(), [&](size_t i) {
    const cv::Rect rect = cv::Rect(static_cast<int>(i % tiles_x) * kTile, static_cast<int>(i / tiles_x) * kTile, kTile,
                                   kTile) &
                          cv::Rect(0, 0, canvas.width, canvas.height);
    counts[i] = render_tile(rect, ps, feather, pano);
  });
  for (const TileCounts& c : counts) {
    report.seam_tiles += c.seam;
    for (size_t s = 0; s < c.pixels.size(); ++s) report.pixels[s] += c.pixels[s];
  }
  for (int p : report.pixels) report.covered_pixels += p;
  return report;
}

}  // namespace

ComposeReport compose_panorama(const Canvas& canvas, const std::vector<ComposeSource>& sources,
                               const ComposeOptions& o, ThreadPool* pool, cv::Mat* pano) {
  o.check().throw_if_invalid("compose_panorama");
  if (!canvas.check()) throw std::invalid_argument("compose_panorama: empty canvas");
  if (sources.size() >= kNoLabel) throw std::invalid_argument("compose_panorama: at most 254 sources");
  for (const ComposeSource& s : sources)
    if (s.image == nullptr || s.image->type() != CV_8UC3) throw std::invalid_argument("compose_panorama: expects BGR");
  if (o.blend != BlendMode::kMultiBand) return render_tiled(canvas, sources, o, pool, pano);
  ComposeReport report;
  const size_t n = sources.size();
  report.gains.assign(n, cv::Vec3d(1, 1, 1));
  report.pixels.assign(n, 0);

  std::vector<Warped> w(n);
  {
    ScopedTimer t(&report.warp_ms);
    parallel_for(pool, n, [&](size_t i) { w[i] = warp_source(canvas, sources[i]); });
  }
  if (o.gain_compensation) {
    ScopedTimer t(&report.gain_ms);
    report.gains = solve_gains(w, o);
    parallel_for(pool, n, [&](size_t i) {
      if (w[i].valid) cv::multiply(w[i].image, cv::Scalar(report.gains[i][0], report.gains[i][1], report.gains[i][2]),
                                   w[i].image);
    });
  }

  // Voronoi labels: nearest frame centre among the sources covering the pixel.
  cv::Mat labels(canvas.height, canvas.width, CV_8U, cv::Scalar(kNoLabel));
  cv::Mat hard = cv::Mat::zeros(canvas.height, canvas.width, CV_8UC3);
  {
    ScopedTimer t(&report.seam_ms);
    cv::Mat dist(canvas.height, canvas.width, CV_32F, cv::Scalar(std::numeric_limits<float>::infinity()));
    for (size_t s = 0; s < n; ++s) {
      if (!w[s].valid) continue;
      const cv::Rect r = w[s].roi;
      const double cx = w[s].centre.x(), cy = w[s].centre.y();
      parallel_for(pool, static_cast<size_t>(r.height), [&](size_t yy) {
        const int y = r.y + static_cast<int>(yy);
        const uint8_t* m = w[s].mask.ptr<uint8_t>(static_cast<int>(yy));
        float* d = dist.ptr<float>(y);
        uint8_t* l = labels.ptr<uint8_t>(y);
        const double dy2 = (y - cy) * (y - cy);
        for (int x = r.x; x < r.x + r.width; ++x) {
          if (!m[x - r.x]) continue;
          const float d2 = static_cast<float>((x - cx) * (x - cx) + dy2);
          if (d2 < d[x]) {
            d[x] = d2;
            l[x] = static_cast<uint8_t>(s);
          }
        }
      });
    }
    parallel_for(pool, n, [&](size_t s) {
      if (!w[s].valid) return;
      cv::Mat mine;
      cv::compare(labels(w[s].roi), cv::Scalar(static_cast<double>(s)), mine, cv::CMP_EQ);
      report.pixels[s] = cv::countNonZero(mine);
      w[s].image.copyTo(hard(w[s].roi), mine);
    });
  }
  for (int p : report.pixels) report.covered_pixels += p;

  ScopedTimer t(&report.blend_ms);
  // Multi-band, only where a seam runs: tiles whose surroundings hold two or more labels.
  const int margin = 2 << o.bands;
  const int tiles_x = (canvas.width + o.tile_px - 1) / o.tile_px;
  const int tiles_y = (canvas.height + o.tile_px - 1) / o.tile_px;
  cv::Mat out = hard.clone();
  std::atomic<int> seam_tiles{0};
  parallel_for(pool, static_cast<size_t>(tiles_x) * tiles_y, [&](size_t t) {
    const cv::Rect tile = cv::Rect(static_cast<int>(t % tiles_x) * o.tile_px, static_cast<int>(t / tiles_x) * o.tile_px,
                                   o.tile_px, o.tile_px) &
                          cv::Rect(0, 0, canvas.width, canvas.height);
    const cv::Rect region =
        cv::Rect(tile.x - margin, tile.y - margin, tile.width + 2 * margin, tile.height + 2 * margin) &
        cv::Rect(0, 0, canvas.width, canvas.height);
    bool seen[256] = {false};
    std::vector<int> present;
    for (int y = region.y; y < region.y + region.height; ++y) {
      const uint8_t* l = labels.ptr<uint8_t>(y);
      for (int x = region.x; x < region.x + region.width; ++x) {
        if (l[x] != kNoLabel && !seen[l[x]]) {
          seen[l[x]] = true;
          present.push_back(l[x]);
        }
      }
    }
    if (present.size() < 2) return;
    ++seam_tiles;
    blend_tile(region, tile, labels, hard, w, present, o.bands, &out);
  });
  report.seam_tiles = seam_tiles.load();
  *pano = out;
  return report;
}

}  // namespace skystitch
