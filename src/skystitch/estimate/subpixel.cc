#include "skystitch/estimate/subpixel.h"

#include <algorithm>
#include <cmath>
#include <optional>

#include <Eigen/Dense>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

#include "skystitch/estimate/homography_solver.h"
#include "skystitch/geometry/homography.h"
#include "skystitch/geometry/opencv_bridge.h"
#include "skystitch/geometry/polygon.h"
#include "skystitch/util/statistics.h"

namespace skystitch {

OptionProblems SubpixelOptions::check() const {
  return OptionProblems()
      .at_least("every_k_frames", every_k_frames, 1)
      .at_least("max_points", max_points, 4)
      .at_least("min_spacing_px", min_spacing_px, 0.0)
      .require(window_px >= 5 && window_px % 2 == 1, "window_px", window_px, "must be odd and >= 5")
      .in_range("pyramid_levels", pyramid_levels, 0, 6)
      .at_least("margin_px", margin_px, 0)
      .above("max_forward_backward_px", max_forward_backward_px, 0.0)
      .above("max_shift_px", max_shift_px, 0.0)
      .at_least("min_points", min_points, 4)
      .at_least("iterations", iterations, 1);
}

namespace {

// Points spread over the overlap: greedy in the given order, at least `spacing` apart.
std::vector<Eigen::Vector2d> spread_points(const std::vector<Eigen::Vector2d>& pts, const Polygon& overlap,
                                           double spacing, int max_points) {
  std::vector<Eigen::Vector2d> out;
  const double s2 = spacing * spacing;
  for (const Eigen::Vector2d& p : pts) {
    if (static_cast<int>(out.size()) >= max_points) break;
    if (!convex_contains(overlap, p)) continue;
    bool far = true;
    for (const Eigen::Vector2d& q : out) far = far && (p - q).squaredNorm() >= s2;
    if (far) out.push_back(p);
  }
  return out;
}

// Too few offered points: corners detected inside the overlap (its box, padded by a window).
std::vector<Eigen::Vector2d> detect_points(const cv::Mat& gray_i, const Polygon& overlap, const SubpixelOptions& o) {
  double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
  for (const Eigen::Vector2d& p : overlap) {
    x0 = std::min(x0, p.x()), y0 = std::min(y0, p.y()), x1 = std::max(x1, p.x()), y1 = std::max(y1, p.y());
  }
  const int pad = o.window_px << o.pyramid_levels;
  cv::Rect roi(static_cast<int>(std::floor(x0)) - pad, static_cast<int>(std::floor(y0)) - pad, 0, 0);
  roi.width = static_cast<int>(std::ceil(x1)) + pad - roi.x + 1;
  roi.height = static_cast<int>(std::ceil(y1)) + pad - roi.y + 1;
  roi &= cv::Rect(0, 0, gray_i.cols, gray_i.rows);
  cv::Mat mask = cv::Mat::zeros(roi.size(), CV_8U);
  std::vector<cv::Point> poly;
  for (const Eigen::Vector2d& p : overlap) poly.emplace_back(cvRound(p.x() - roi.x), cvRound(p.y() - roi.y));
  cv::fillConvexPoly(mask, poly, cv::Scalar(255));
  std::vector<cv::Point2f> corners;
  cv::goodFeaturesToTrack(gray_i(roi), corners, o.max_points, 0.01, o.min_spacing_px, mask, 7);
  std::vector<Eigen::Vector2d> chosen;
  for (const cv::Point2f& c : corners) chosen.emplace_back(c.x + roi.x, c.y + roi.y);
  return chosen;
}

// Around each point, a patch of image i and the same patch of image j resampled through h
// (warped(x) = j(h * x)), laid side by side in two atlases: only the pixels the tracker reads are
// warped, and both pyramids are built once for all points.
struct Atlases {
  cv::Mat i, warped;
  std::vector<cv::Point2f> start;      // each point in the atlases
  std::vector<Eigen::Vector2d> origin;  // per point: image-i position of its patch's pixel (0, 0)
};

Atlases build_atlases(const cv::Mat& gray_i, const cv::Mat& gray_j, const Eigen::Matrix3d& h,
                      const std::vector<Eigen::Vector2d>& chosen, const SubpixelOptions& o) {
  // A patch holds the tracking window at the coarsest level plus the largest shift on every side.
  const int side = (o.window_px << o.pyramid_levels) + 2 * (static_cast<int>(std::ceil(o.max_shift_px)) + 3);
  const int per_row = std::max(1, static_cast<int>(std::ceil(std::sqrt(static_cast<double>(chosen.size())))));
  const int atlas_rows = (static_cast<int>(chosen.size()) + per_row - 1) / per_row;
  Atlases a;
  a.i = cv::Mat(atlas_rows * side, per_row * side, CV_8U, cv::Scalar(0));
  a.warped = cv::Mat(atlas_rows * side, per_row * side, CV_8U, cv::Scalar(0));
  for (size_t k = 0; k < chosen.size(); ++k) {
    const int ax = static_cast<int>(k % per_row) * side, ay = static_cast<int>(k / per_row) * side;
    const Eigen::Vector2d corner(std::floor(chosen[k].x()) - side / 2, std::floor(chosen[k].y()) - side / 2);
    const cv::Rect in_i(static_cast<int>(corner.x()), static_cast<int>(corner.y()), side, side);
    cv::Mat dst_i = a.i(cv::Rect(ax, ay, side, side)), dst_w = a.warped(cv::Rect(ax, ay, side, side));
    const cv::Rect inside = in_i & cv::Rect(0, 0, gray_i.cols, gray_i.rows);
    if (inside == in_i) {
      gray_i(in_i).copyTo(dst_i);
    } else {
      cv::copyMakeBorder(gray_i(inside), dst_i, inside.y - in_i.y, in_i.br().y - inside.br().y, inside.x - in_i.x,
                         in_i.br().x - inside.br().x, cv::BORDER_REPLICATE);
    }
    // Over a patch this small h is its first-order expansion at the point to ~1e-5 px: an affine
    // warp, cheaper than a perspective one.
    const Eigen::Matrix3d j_from_patch = h * (Eigen::Matrix3d() << 1, 0, corner.x(), 0, 1, corner.y(), 0, 0, 1).finished();
    const double c = (side - 1) / 2.0;
    const Eigen::Vector3d q = j_from_patch * Eigen::Vector3d(c, c, 1);
    const double u = q.x() / q.z(), v = q.y() / q.z();
    const double j00 = (j_from_patch(0, 0) - u * j_from_patch(2, 0)) / q.z();
    const double j01 = (j_from_patch(0, 1) - u * j_from_patch(2, 1)) / q.z();
    const double j10 = (j_from_patch(1, 0) - v * j_from_patch(2, 0)) / q.z();
    const double j11 = (j_from_patch(1, 1) - v * j_from_patch(2, 1)) / q.z();
    const cv::Matx23d affine(j00, j01, u - j00 * c - j01 * c, j10, j11, v - j10 * c - j11 * c);
    cv::warpAffine(gray_j, dst_w, affine, dst_w.size(), cv::INTER_LINEAR | cv::WARP_INVERSE_MAP, cv::BORDER_REPLICATE);
    a.start.emplace_back(static_cast<float>(chosen[k].x() - corner.x() + ax), static_cast<float>(chosen[k].y() - corner.y() + ay));
    a.origin.emplace_back(corner.x() - ax, corner.y() - ay);
  }
  // Equalise exposure between the two cameras over the patches (LK assumes constant brightness;
  // the atlases' unused cells are black in both).
  const double sum_i = cv::sum(a.i)[0], sum_w = cv::sum(a.warped)[0];
  if (sum_w > 1.0 && sum_i > 1.0) a.warped.convertTo(a.warped, CV_8U, sum_i / sum_w);
  return a;
}

// Tracks every point from image i into warped j and back: the forward-backward consistent ones as
// correspondences (pixels of i, pixels of j), with how far each moved.
void track_points(const Atlases& a, const Eigen::Matrix3d& h, const SubpixelOptions& o, std::vector<Eigen::Vector2d>* src,
                  std::vector<Eigen::Vector2d>* dst, std::vector<double>* shifts) {
  std::vector<cv::Point2f> forward = a.start, backward;
  std::vector<uchar> ok_f, ok_b;
  std::vector<float> err;
  const cv::TermCriteria term(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 20, 0.01);
  const cv::Size win(o.window_px, o.window_px);
  cv::calcOpticalFlowPyrLK(a.i, a.warped, a.start, forward, ok_f, err, win, o.pyramid_levels, term,
                           cv::OPTFLOW_USE_INITIAL_FLOW);
  backward = forward;
  cv::calcOpticalFlowPyrLK(a.warped, a.i, forward, backward, ok_b, err, win, o.pyramid_levels, term,
                           cv::OPTFLOW_USE_INITIAL_FLOW);
  for (size_t k = 0; k < a.start.size(); ++k) {
    if (!ok_f[k] || !ok_b[k]) continue;
    const Eigen::Vector2d s(a.start[k].x, a.start[k].y), f(forward[k].x, forward[k].y), b(backward[k].x, backward[k].y);
    if ((b - s).norm() > o.max_forward_backward_px || (f - s).norm() > o.max_shift_px) continue;
    src->push_back(s + a.origin[k]);
    dst->push_back(apply_homography(h, f + a.origin[k]));
    shifts->push_back((f - s).norm());
  }
}

// Robust least squares: solve, drop points beyond 3 robust sigmas (never below 0.3 px), solve again
// (twice). The points kept stay in src and dst.
std::optional<Eigen::Matrix3d> robust_solve(std::vector<Eigen::Vector2d>* src, std::vector<Eigen::Vector2d>* dst,
                                            int min_points) {
  auto solved = solve_homography_least_squares(*src, *dst, 3);
  if (!solved) return std::nullopt;
  for (int pass = 0; pass < 2; ++pass) {
    std::vector<double> res(src->size());
    for (size_t k = 0; k < src->size(); ++k) res[k] = (apply_homography(*solved, (*src)[k]) - (*dst)[k]).norm();
    const double cut = std::max(0.3, 3.0 * 1.4826 * median(res));
    std::vector<Eigen::Vector2d> s2, d2;
    for (size_t k = 0; k < src->size(); ++k) {
      if (res[k] <= cut) {
        s2.push_back((*src)[k]);
        d2.push_back((*dst)[k]);
      }
    }
    if (static_cast<int>(s2.size()) < min_points) break;
    auto again = solve_homography_least_squares(s2, d2, 3);
    if (!again) break;
    *src = std::move(s2);
    *dst = std::move(d2);
    solved = again;
  }
  return solved;
}

// One warp-track-solve round from h; false (with the report's reason) when it cannot refine.
bool refine_round(const cv::Mat& gray_i, const cv::Mat& gray_j, const std::vector<Eigen::Vector2d>& points_i,
                  const SubpixelOptions& o, bool first, Eigen::Matrix3d* h, SubpixelReport* report) {
  // The overlap in image i: image i's rectangle and image j's, pulled back through h, both shrunk.
  const double m = o.margin_px;
  const Polygon rect_i = rectangle(m, m, gray_i.cols - 1 - m, gray_i.rows - 1 - m);
  const Polygon rect_j_in_i = transform_polygon(h->inverse(), rectangle(m, m, gray_j.cols - 1 - m, gray_j.rows - 1 - m));
  const Polygon overlap = clip_convex(rect_i, rect_j_in_i);
  if (overlap.empty() || polygon_area(overlap) < 16.0 * o.window_px * o.window_px) {
    report->reason = "overlap too small to refine";
    return false;
  }
  std::vector<Eigen::Vector2d> chosen = spread_points(points_i, overlap, o.min_spacing_px, o.max_points);
  if (static_cast<int>(chosen.size()) < o.min_points) chosen = detect_points(gray_i, overlap, o);
  if (first) report->candidates = static_cast<int>(chosen.size());
  if (static_cast<int>(chosen.size()) < o.min_points) {
    report->reason = "too few textured points in the overlap";
    return false;
  }
  std::vector<Eigen::Vector2d> src, dst;
  std::vector<double> shifts;
  track_points(build_atlases(gray_i, gray_j, *h, chosen, o), *h, o, &src, &dst, &shifts);
  if (first) {
    report->tracked = static_cast<int>(src.size());
    report->median_shift_px = median(shifts);
  }
  if (static_cast<int>(src.size()) < o.min_points) {
    report->reason = "too few points tracked consistently";
    return false;
  }
  const auto solved = robust_solve(&src, &dst, o.min_points);
  if (!solved) {
    report->reason = "degenerate refined correspondences";
    return false;
  }
  *h = *solved;
  std::vector<double> res(src.size());
  for (size_t k = 0; k < src.size(); ++k) res[k] = (apply_homography(*h, src[k]) - dst[k]).norm();
  report->used = static_cast<int>(src.size());
  report->median_residual_px = median(res);
  report->points_i = std::move(src);
  report->points_j = std::move(dst);
  return true;
}

}  // namespace

SubpixelReport refine_subpixel(const cv::Mat& gray_i, const cv::Mat& gray_j, const Eigen::Matrix3d& h_in,
                               const std::vector<Eigen::Vector2d>& points_i, const SubpixelOptions& o) {
  SubpixelReport report;
  report.cam_j_from_cam_i = h_in;
  o.check().throw_if_invalid("refine_subpixel");
  if (gray_i.type() != CV_8UC1 || gray_j.type() != CV_8UC1) throw std::invalid_argument("refine_subpixel: expects CV_8UC1");
  Eigen::Matrix3d h = h_in;
  for (int round = 0; round < o.iterations; ++round)
    if (!refine_round(gray_i, gray_j, points_i, o, round == 0, &h, &report)) return report;
  report.success = true;
  report.cam_j_from_cam_i = h;
  return report;
}

}  // namespace skystitch
