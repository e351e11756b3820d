#include "skystitch/map/height_map.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include <Eigen/Dense>
#include <fmt/format.h>
#include <opencv2/imgproc.hpp>

#include "skystitch/util/statistics.h"

namespace skystitch {

namespace {

constexpr float kNoHeight = std::numeric_limits<float>::quiet_NaN();

// Normalised convolution of point samples: weighted heights and weights splatted bilinearly onto
// the grid, both blurred by a Gaussian of sigma radius / 2, divided; NaN where the blurred weight
// is below what a single sample contributes a radius away.
cv::Mat interpolate(const std::vector<HeightSample>& samples, const std::vector<double>& shift_by, double e0,
                    double n0, double gsd, cv::Size size, double radius_m) {
  cv::Mat sum = cv::Mat::zeros(size, CV_32F), weight = cv::Mat::zeros(size, CV_32F);
  for (size_t i = 0; i < samples.size(); ++i) {
    const HeightSample& s = samples[i];
    const double x = (s.en.x() - e0) / gsd - 0.5, y = (n0 - s.en.y()) / gsd - 0.5;
    const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
    const double fx = x - x0, fy = y - y0;
    const double h = s.height_m + (shift_by.empty() ? 0.0 : shift_by[i]);
    if (!std::isfinite(h)) continue;
    for (int dy = 0; dy < 2; ++dy) {
      for (int dx = 0; dx < 2; ++dx) {
        const int cx = x0 + dx, cy = y0 + dy;
        if (cx < 0 || cy < 0 || cx >= size.width || cy >= size.height) continue;
        const float w = static_cast<float>((dx ? fx : 1 - fx) * (dy ? fy : 1 - fy));
        sum.at<float>(cy, cx) += w * static_cast<float>(h);
        weight.at<float>(cy, cx) += w;
      }
    }
  }
  const double sigma_px = std::max(0.5, 0.5 * radius_m / gsd);
  cv::GaussianBlur(sum, sum, cv::Size(), sigma_px, sigma_px, cv::BORDER_CONSTANT);
  cv::GaussianBlur(weight, weight, cv::Size(), sigma_px, sigma_px, cv::BORDER_CONSTANT);
  // A lone sample's blurred weight two sigmas (one radius) away.
  const float floor = static_cast<float>(std::exp(-2.0) / (2.0 * M_PI * sigma_px * sigma_px));
  cv::Mat out(size, CV_32F);
  for (int r = 0; r < size.height; ++r) {
    const float* s = sum.ptr<float>(r);
    const float* w = weight.ptr<float>(r);
    float* o = out.ptr<float>(r);
    for (int c = 0; c < size.width; ++c) o[c] = w[c] >= floor ? s[c] / w[c] : kNoHeight;
  }
  return out;
}

// Point samples bucketed by raster row, each row's sorted by column: the samples near a cell.
class SampleGrid {
 public:
  struct At {
    int row, col;
    float u, v, h;   // offset from its cell's centre (m: east, north), height
    uint32_t index;  // in the samples given (24 bytes a sample: millions of them over a long survey)
  };
  SampleGrid(const std::vector<HeightSample>& samples, double e0, double n0, double gsd, cv::Size size)
      : gsd_(gsd), size_(size), rows_(static_cast<size_t>(size.height)) {
    for (size_t i = 0; i < samples.size(); ++i) {
      const HeightSample& s = samples[i];
      if (!std::isfinite(s.height_m) || !s.en.allFinite()) continue;
      const double x = (s.en.x() - e0) / gsd, y = (n0 - s.en.y()) / gsd;
      if (!(x >= 0 && y >= 0 && x < size.width && y < size.height)) continue;
      const int c = static_cast<int>(x), r = static_cast<int>(y);
      rows_[static_cast<size_t>(r)].push_back({r, c, static_cast<float>((x - c - 0.5) * gsd),
                                               static_cast<float>((r + 0.5 - y) * gsd),
                                               static_cast<float>(s.height_m), static_cast<uint32_t>(i)});
    }
    for (auto& row : rows_) {
      std::sort(row.begin(), row.end(), [](const At& a, const At& b) { return a.col < b.col; });
      row.shrink_to_fit();
    }
  }
  const std::vector<std::vector<At>>& rows() const { return rows_; }
  // f(sample, u, v) for every sample within `reach` cells of cell (r, c), (u, v) its offset from
  // that cell's centre (m).
  template <typename F>
  void near(int r, int c, int reach, F&& f) const {
    for (int rr = std::max(0, r - reach); rr <= std::min(size_.height - 1, r + reach); ++rr) {
      const std::vector<At>& row = rows_[static_cast<size_t>(rr)];
      auto it =
          std::lower_bound(row.begin(), row.end(), c - reach, [](const At& x, int v) { return x.col < v; });
      for (; it != row.end() && it->col <= c + reach; ++it)
        f(*it, (it->col - c) * gsd_ + it->u, (r - rr) * gsd_ + it->v);
    }
  }

 private:
  double gsd_;
  cv::Size size_;
  std::vector<std::vector<At>> rows_;
};

// A Gaussian-weighted plane through samples: accumulated normal equations.
struct PlaneFit {
  Eigen::Matrix3d a = Eigen::Matrix3d::Zero();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  double lo = std::numeric_limits<double>::infinity(), hi = -std::numeric_limits<double>::infinity();
  void add(double u, double v, double h, double w) {
    const Eigen::Vector3d x(1.0, u, v);
    a.noalias() += w * x * x.transpose();
    b.noalias() += w * h * x;
    lo = std::min(lo, h);
    hi = std::max(hi, h);
  }
  double weight() const { return a(0, 0); }
  // The plane (height at the origin, east and north slopes); a slope the samples do not determine
  // (all on a line) stays near 0.
  Eigen::Vector3d solve() const {
    Eigen::Matrix3d ridged = a;
    ridged(1, 1) += 1e-6 * a(0, 0);
    ridged(2, 2) += 1e-6 * a(0, 0);
    return ridged.ldlt().solve(b);
  }
  double mean() const { return b[0] / a(0, 0); }
  // The plane's height at the origin; the weighted mean where the samples spread too little about
  // their centroid in some direction (m^2, min_spread) or the plane leaves their range of heights.
  double at_origin(double min_spread) const {
    const Eigen::Vector2d centroid = a.block<2, 1>(1, 0) / a(0, 0);
    const Eigen::Matrix2d spread = a.block<2, 2>(1, 1) / a(0, 0) - centroid * centroid.transpose();
    if (Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(spread).eigenvalues()[0] < min_spread) return mean();
    const Eigen::Vector3d plane = solve();
    return std::isfinite(plane[0]) && plane[0] >= lo && plane[0] <= hi ? plane[0] : mean();
  }
};

// Samples that contradict their neighbours: a plane fitted through the others within `radius_m`
// (at least 6 of them), a sample farther from it than max(floor_m, 3.5 robust sigmas of the
// neighbours' own distances from it) is left out. A match slipped along its epipolar line keeps a
// small reprojection error and gives a wrong height; its neighbours give it away.
std::vector<HeightSample> without_outliers(const std::vector<HeightSample>& samples, double e0, double n0,
                                           double gsd, cv::Size size, double radius_m, double floor_m,
                                           int64_t* dropped) {
  const SampleGrid grid(samples, e0, n0, gsd, size);
  const int reach = static_cast<int>(std::ceil(radius_m / gsd));
  const double r2 = radius_m * radius_m;
  std::vector<HeightSample> out;
  out.reserve(samples.size());
  std::vector<std::array<double, 3>> near;
  for (const auto& row : grid.rows()) {
    for (const SampleGrid::At& s : row) {
      near.clear();
      PlaneFit fit;
      grid.near(s.row, s.col, reach, [&](const SampleGrid::At& o, double u, double v) {
        u -= s.u;
        v -= s.v;
        if (&o == &s || u * u + v * v > r2) return;
        near.push_back({u, v, o.h});
        fit.add(u, v, o.h, 1.0);
      });
      if (near.size() >= 6) {
        // The plane through all neighbours, then through those within its limit (strays among
        // the neighbours pull the first).
        Eigen::Vector3d plane = fit.solve();
        double limit = 0.0;
        std::vector<double> residuals;
        for (int pass = 0; pass < 2 && plane.allFinite(); ++pass) {
          residuals.clear();
          for (const auto& q : near)
            residuals.push_back(std::abs(q[2] - plane[0] - plane[1] * q[0] - plane[2] * q[1]));
          limit = std::max(floor_m, 3.5 * 1.4826 * median(residuals));
          if (pass == 1) break;
          PlaneFit inliers;
          for (size_t q = 0; q < near.size(); ++q)
            if (residuals[q] <= limit) inliers.add(near[q][0], near[q][1], near[q][2], 1.0);
          if (inliers.weight() >= 6) plane = inliers.solve();
        }
        if (plane.allFinite() && std::abs(s.h - plane[0]) > limit) {
          ++*dropped;
          continue;
        }
      }
      out.push_back(samples[s.index]);
    }
  }
  return out;
}

// First-order normalised convolution (a plane fitted per cell by Gaussian-weighted least squares over
// the samples within three sigmas, sigma = radius / 2): where the samples beside a cell lie mostly on
// one side of it, as they do on a slope between textured patches, the plane's value at the cell's
// centre is free of the bias a weighted mean has there (slope times the offset of the samples'
// centroid). Cells whose samples are too few, or too nearly on a line, for a plane, and planes whose
// value leaves the range of the heights they were fitted to, keep the weighted mean. NaN where the
// summed weight is below what a lone sample contributes a radius away.
cv::Mat interpolate_planes(const std::vector<HeightSample>& samples, double e0, double n0, double gsd,
                           cv::Size size, double radius_m) {
  const double sigma_m = std::max(0.5 * gsd, 0.5 * radius_m);
  const int reach = static_cast<int>(std::ceil(3.0 * sigma_m / gsd));
  const SampleGrid grid(samples, e0, n0, gsd, size);
  const double floor = std::exp(-2.0), inv_two_var = 1.0 / (2.0 * sigma_m * sigma_m);
  cv::Mat out(size, CV_32F, cv::Scalar(kNoHeight));
  for (int r = 0; r < size.height; ++r) {
    float* o = out.ptr<float>(r);
    for (int c = 0; c < size.width; ++c) {
      PlaneFit fit;
      grid.near(r, c, reach, [&](const SampleGrid::At& s, double u, double v) {
        const double w = std::exp(-(u * u + v * v) * inv_two_var);
        if (w >= 1e-4) fit.add(u, v, s.h, w);
      });
      if (!(fit.weight() >= floor)) continue;
      o[c] = static_cast<float>(fit.weight() >= 3.0 * floor ? fit.at_origin(0.04 * sigma_m * sigma_m)
                                                            : fit.mean());
    }
  }
  return out;
}

double bilinear(const cv::Mat& m, double x, double y) {
  const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
  if (x0 < 0 || y0 < 0 || x0 + 1 >= m.cols || y0 + 1 >= m.rows) {
    const int xi = static_cast<int>(std::lround(x)), yi = static_cast<int>(std::lround(y));
    if (xi < 0 || yi < 0 || xi >= m.cols || yi >= m.rows) return std::numeric_limits<double>::quiet_NaN();
    return m.at<float>(yi, xi);
  }
  const double fx = x - x0, fy = y - y0;
  return (1 - fy) * ((1 - fx) * m.at<float>(y0, x0) + fx * m.at<float>(y0, x0 + 1)) +
         fy * ((1 - fx) * m.at<float>(y0 + 1, x0) + fx * m.at<float>(y0 + 1, x0 + 1));
}

}  // namespace

OptionProblems HeightMapOptions::check() const {
  return OptionProblems()
      .above_at_most("gsd_m", gsd_m, 0.0, 1000.0)
      .above_at_most("ranger_radius_m", ranger_radius_m, 0.0, 1000.0)
      .above_at_most("parallax_radius_m", parallax_radius_m, 0.0, 1000.0)
      .above_at_most("ranger_sigma_m", ranger_sigma_m, 0.0, 100.0)
      .above_at_most("parallax_sigma_m", parallax_sigma_m, 0.0, 100.0)
      .above_at_most("outlier_m", outlier_m, 0.0, 1000.0)
      .above_at_most("point_outlier_m", point_outlier_m, 0.0, 1000.0)
      .in_range("dense_points", dense_points, 0, 100000);
}

double HeightMap::fused_at(double e, double n) const {
  if (fused.empty()) return std::numeric_limits<double>::quiet_NaN();
  return bilinear(fused, (e - e0) / gsd_m - 0.5, (n0 - n) / gsd_m - 0.5);
}

Result<HeightMap> build_height_map(const std::vector<HeightSample>& ranger,
                                   const std::vector<HeightSample>& parallax, const Eigen::Vector4d& box,
                                   const HeightMapOptions& o) {
  HeightMap m;
  m.gsd_m = o.gsd_m;
  m.e0 = std::floor(box[0] / o.gsd_m) * o.gsd_m;
  m.n0 = std::ceil(box[3] / o.gsd_m) * o.gsd_m;
  const double cols = std::ceil((box[2] - m.e0) / o.gsd_m), rows = std::ceil((m.n0 - box[1]) / o.gsd_m);
  if (!(cols >= 1 && rows >= 1) || cols * rows > static_cast<double>(o.max_cells))
    return Status::error(fmt::format(
        "height map: {:.0f} x {:.0f} cells at {} m: choose a coarser --height-gsd", cols, rows, o.gsd_m));
  const cv::Size size(static_cast<int>(cols), static_cast<int>(rows));
  m.ranger_samples = static_cast<int64_t>(ranger.size());
  m.parallax_samples = static_cast<int64_t>(parallax.size());
  // Readings along a flight line do not determine a plane across it: the ranger's heights are means.
  m.ranger = interpolate(ranger, {}, m.e0, m.n0, o.gsd_m, size, o.ranger_radius_m);
  const std::vector<HeightSample> points = without_outliers(
      parallax, m.e0, m.n0, o.gsd_m, size, o.parallax_radius_m, o.point_outlier_m, &m.parallax_outliers);
  m.parallax = interpolate_planes(points, m.e0, m.n0, o.gsd_m, size, o.parallax_radius_m);

  // The readings against the parallax heights where they fall: the shift between the two, and the
  // readings the images contradict.
  std::vector<double> differences, magnitudes;
  std::vector<bool> at_parallax(ranger.size(), false);
  std::vector<double> parallax_at(ranger.size(), 0.0);
  for (size_t i = 0; i < ranger.size(); ++i) {
    const double p = bilinear(m.parallax, (ranger[i].en.x() - m.e0) / o.gsd_m - 0.5,
                              (m.n0 - ranger[i].en.y()) / o.gsd_m - 0.5);
    if (!std::isfinite(p)) continue;
    at_parallax[i] = true;
    parallax_at[i] = p;
    differences.push_back(ranger[i].height_m - p);
  }
  m.parallax_shift_m = differences.empty() ? 0.0 : median(differences);
  std::vector<HeightSample> trusted;
  for (size_t i = 0; i < ranger.size(); ++i) {
    if (at_parallax[i]) {
      const double d = std::abs(ranger[i].height_m - parallax_at[i] - m.parallax_shift_m);
      magnitudes.push_back(d);
      if (d > o.outlier_m) {
        ++m.ranger_flagged;
        continue;
      }
    }
    trusted.push_back(ranger[i]);
  }
  m.ranger_vs_parallax_median_m = magnitudes.empty() ? 0.0 : median(magnitudes);
  m.ranger_vs_parallax_p95_m = magnitudes.empty() ? 0.0 : quantile(magnitudes, 0.95);
  const cv::Mat ranger_trusted = interpolate(trusted, {}, m.e0, m.n0, o.gsd_m, size, o.ranger_radius_m);

  // Holes between the triangulated points (weak texture, the overlap's edge) are filled from wider
  // interpolations of them, 4 and 16 radii, so that the map draws every pixel over some height
  // (means: a plane over 4 radii strays where it extrapolates beyond the points' edge).
  cv::Mat wide = interpolate(points, {}, m.e0, m.n0, o.gsd_m, size, 4.0 * o.parallax_radius_m);
  const cv::Mat widest = interpolate(points, {}, m.e0, m.n0, o.gsd_m, size, 16.0 * o.parallax_radius_m);
  for (int r = 0; r < size.height; ++r) {
    float* w = wide.ptr<float>(r);
    const float* x = widest.ptr<float>(r);
    for (int c = 0; c < size.width; ++c)
      if (!std::isfinite(w[c])) w[c] = x[c];
  }
  const double wr = 1.0 / (o.ranger_sigma_m * o.ranger_sigma_m);
  const double wp = 1.0 / (o.parallax_sigma_m * o.parallax_sigma_m);
  m.fused.create(size, CV_32F);
  for (int r = 0; r < size.height; ++r) {
    const float* a = ranger_trusted.ptr<float>(r);
    const float* p = m.parallax.ptr<float>(r);
    float* f = m.fused.ptr<float>(r);
    for (int c = 0; c < size.width; ++c) {
      const bool has_r = std::isfinite(a[c]), has_p = std::isfinite(p[c]);
      const double shifted = p[c];
      if (has_r && has_p)
        f[c] = static_cast<float>((wr * a[c] + wp * shifted) / (wr + wp));
      else if (has_r)
        f[c] = a[c];
      else if (has_p)
        f[c] = static_cast<float>(shifted);
      else
        f[c] = wide.ptr<float>(r)[c];
    }
  }
  return m;
}

cv::Mat height_picture(const cv::Mat& heights, int max_px, const std::string& title) {
  std::vector<double> values;
  for (int r = 0; r < heights.rows; ++r) {
    const float* h = heights.ptr<float>(r);
    for (int c = 0; c < heights.cols; ++c)
      if (std::isfinite(h[c])) values.push_back(h[c]);
  }
  double lo = values.empty() ? 0.0 : quantile(values, 0.02),
         hi = values.empty() ? 1.0 : quantile(values, 0.98);
  if (!(hi > lo)) hi = lo + 1.0;
  const double scale = std::min(1.0, static_cast<double>(max_px) / std::max(heights.cols, heights.rows));
  cv::Mat small;
  cv::resize(heights, small, cv::Size(), scale, scale, cv::INTER_NEAREST);
  small = small.empty() ? cv::Mat(1, 1, CV_32F, cv::Scalar(kNoHeight)) : small;
  cv::Mat grey(small.size(), CV_8U), colour;
  for (int r = 0; r < small.rows; ++r) {
    for (int c = 0; c < small.cols; ++c) {
      const float h = small.at<float>(r, c);
      grey.at<uchar>(r, c) = std::isfinite(h) ? cv::saturate_cast<uchar>(255.0 * (h - lo) / (hi - lo)) : 0;
    }
  }
  cv::applyColorMap(grey, colour, cv::COLORMAP_TURBO);
  // The legend: a bar with five labelled ticks, on a white panel of its own.
  const int bar_h = std::max(120, std::min(small.rows, 600)), panel_w = 150;
  cv::Mat out(std::max(small.rows, bar_h + 60), small.cols + panel_w, CV_8UC4,
              cv::Scalar(255, 255, 255, 255));
  for (int r = 0; r < small.rows; ++r) {
    for (int c = 0; c < small.cols; ++c) {
      const cv::Vec3b v = colour.at<cv::Vec3b>(r, c);
      const bool has = std::isfinite(small.at<float>(r, c));
      out.at<cv::Vec4b>(r, c) = has ? cv::Vec4b(v[0], v[1], v[2], 255) : cv::Vec4b(0, 0, 0, 0);
    }
  }
  for (int r = small.rows; r < out.rows; ++r)
    for (int c = 0; c < small.cols; ++c) out.at<cv::Vec4b>(r, c) = cv::Vec4b(0, 0, 0, 0);
  cv::Mat ramp(bar_h, 1, CV_8U), ramp_colour;
  for (int r = 0; r < bar_h; ++r)
    ramp.at<uchar>(r) = cv::saturate_cast<uchar>(255.0 * (bar_h - 1 - r) / (bar_h - 1));
  cv::applyColorMap(ramp, ramp_colour, cv::COLORMAP_TURBO);
  const int x0 = small.cols + 12, y0 = 40;
  for (int r = 0; r < bar_h; ++r) {
    const cv::Vec3b v = ramp_colour.at<cv::Vec3b>(r);
    cv::line(out, {x0, y0 + r}, {x0 + 24, y0 + r}, cv::Scalar(v[0], v[1], v[2], 255));
  }
  const cv::Scalar ink(0, 0, 0, 255);
  cv::putText(out, title, {small.cols + 6, 24}, cv::FONT_HERSHEY_SIMPLEX, 0.5, ink, 1, cv::LINE_AA);
  for (int k = 0; k <= 4; ++k) {
    const int y = y0 + static_cast<int>(std::lround((bar_h - 1) * (1.0 - k / 4.0)));
    cv::line(out, {x0 + 24, y}, {x0 + 30, y}, ink);
    cv::putText(out, fmt::format("{:.2f}", lo + (hi - lo) * k / 4.0), {x0 + 34, y + 5},
                cv::FONT_HERSHEY_SIMPLEX, 0.45, ink, 1, cv::LINE_AA);
  }
  return out;
}

}  // namespace skystitch
