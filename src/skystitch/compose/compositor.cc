#include "skystitch/compose/compositor.h"

#include <algorithm>
#include <atomic>
#include <functional>
#include <cmath>
#include <limits>
#include <stdexcept>

#include <Eigen/Dense>
#include <opencv2/imgproc.hpp>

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

bool ComposeOptions::check() const {
  return bands >= 1 && bands <= 8 && feather_px >= 1 && gain_noise_sigma > 0 && gain_prior_sigma > 0 && tile_px >= 16;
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

Warped warp_source(const Canvas& canvas, const ComposeSource& s) {
  Warped w;
  const cv::Mat& img = *s.image;
  const Polygon outline = transform_polygon(s.pano_from_cam, rectangle(0.5, 0.5, img.cols - 1.5, img.rows - 1.5));
  if (outline.empty()) return w;
  double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
  for (const Eigen::Vector2d& p : outline) {
    if (!p.allFinite()) return w;
    x0 = std::min(x0, p.x()), y0 = std::min(y0, p.y()), x1 = std::max(x1, p.x()), y1 = std::max(y1, p.y());
  }
  const double big = 1e7;
  if (x1 < 0 || y1 < 0 || x0 > canvas.width || y0 > canvas.height || x1 - x0 > big || y1 - y0 > big) return w;
  cv::Rect roi(static_cast<int>(std::floor(std::max(x0, 0.0))), static_cast<int>(std::floor(std::max(y0, 0.0))), 0, 0);
  roi.width = static_cast<int>(std::ceil(std::min(x1, canvas.width - 1.0))) - roi.x + 1;
  roi.height = static_cast<int>(std::ceil(std::min(y1, canvas.height - 1.0))) - roi.y + 1;
  roi &= cv::Rect(0, 0, canvas.width, canvas.height);
  if (roi.width <= 0 || roi.height <= 0) return w;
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

// Per-channel gains minimising sum_ij N_ij ((g_i m_ij - g_j m_ji)^2 / sn^2 + ((1 - g_i)^2 + (1 - g_j)^2) / sg^2)
// with m_ij the mean of source i over its overlap with j (the error model of OpenCV's GainCompensator).
std::vector<cv::Vec3d> solve_gains(const std::vector<Warped>& w, const ComposeOptions& o) {
  const int n = static_cast<int>(w.size());
  std::vector<cv::Vec3d> gains(n, cv::Vec3d(1, 1, 1));
  std::vector<Eigen::MatrixXd> a(3, Eigen::MatrixXd::Zero(n, n));
  std::vector<Eigen::VectorXd> b(3, Eigen::VectorXd::Zero(n));
  const double sn2 = o.gain_noise_sigma * o.gain_noise_sigma, sg2 = o.gain_prior_sigma * o.gain_prior_sigma;
  for (int i = 0; i < n; ++i) {
    for (int c = 0; c < 3; ++c) a[c](i, i) += 1e-6, b[c](i) += 1e-6;  // isolated sources keep gain 1
    if (!w[i].valid) continue;
    for (int j = i + 1; j < n; ++j) {
      if (!w[j].valid) continue;
      const cv::Rect r = w[i].roi & w[j].roi;
      if (r.area() <= 0) continue;
      double count = 0;
      cv::Vec3d si(0, 0, 0), sj(0, 0, 0);
      for (int y = r.y; y < r.y + r.height; y += 2) {
        const uint8_t* mi = w[i].mask.ptr<uint8_t>(y - w[i].roi.y) - w[i].roi.x;
        const uint8_t* mj = w[j].mask.ptr<uint8_t>(y - w[j].roi.y) - w[j].roi.x;
        const cv::Vec3b* pi = w[i].image.ptr<cv::Vec3b>(y - w[i].roi.y) - w[i].roi.x;
        const cv::Vec3b* pj = w[j].image.ptr<cv::Vec3b>(y - w[j].roi.y) - w[j].roi.x;
        for (int x = r.x; x < r.x + r.width; x += 2) {
          if (!mi[x] || !mj[x]) continue;
          count += 1;
          for (int c = 0; c < 3; ++c) si[c] += pi[x][c], sj[c] += pj[x][c];
        }
      }
      if (count < 16) continue;
      for (int c = 0; c < 3; ++c) {
        const double mi = si[c] / count, mj = sj[c] / count;
        a[c](i, i) += count * (mi * mi / sn2 + 1 / sg2);
        a[c](j, j) += count * (mj * mj / sn2 + 1 / sg2);
        a[c](i, j) -= count * mi * mj / sn2;
        a[c](j, i) -= count * mi * mj / sn2;
        b[c](i) += count / sg2;
        b[c](j) += count / sg2;
      }
    }
  }
  for (int c = 0; c < 3; ++c) {
    const Eigen::VectorXd g = a[c].ldlt().solve(b[c]);
    for (int i = 0; i < n; ++i)
      if (std::isfinite(g(i)) && g(i) > 0.2 && g(i) < 5.0) gains[i][c] = g(i);
  }
  return gains;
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

}  // namespace

ComposeReport compose_panorama(const Canvas& canvas, const std::vector<ComposeSource>& sources,
                               const ComposeOptions& o, ThreadPool* pool, cv::Mat* pano) {
  if (!o.check()) throw std::invalid_argument("compose_panorama: invalid ComposeOptions");
  if (!canvas.check()) throw std::invalid_argument("compose_panorama: empty canvas");
  if (sources.size() >= kNoLabel) throw std::invalid_argument("compose_panorama: at most 254 sources");
  for (const ComposeSource& s : sources)
    if (s.image == nullptr || s.image->type() != CV_8UC3) throw std::invalid_argument("compose_panorama: expects BGR");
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
  if (o.blend == BlendMode::kNone) {
    *pano = hard;
    return report;
  }
  if (o.blend == BlendMode::kFeather) {
    cv::Mat acc = cv::Mat::zeros(canvas.height, canvas.width, CV_32FC3);
    cv::Mat wsum = cv::Mat::zeros(canvas.height, canvas.width, CV_32F);
    const int k = 2 * o.feather_px + 1;
    std::vector<cv::Mat> weights(n);
    parallel_for(pool, n, [&](size_t s) {
      if (!w[s].valid) return;
      cv::Mat mine;
      cv::compare(labels(w[s].roi), cv::Scalar(static_cast<double>(s)), mine, cv::CMP_EQ);
      mine.convertTo(weights[s], CV_32F, 1.0 / 255.0);
      cv::boxFilter(weights[s], weights[s], CV_32F, cv::Size(k, k), cv::Point(-1, -1), true, cv::BORDER_CONSTANT);
      cv::Mat valid;
      w[s].mask.convertTo(valid, CV_32F, 1.0 / 255.0);
      weights[s] = weights[s].mul(valid);
    });
    for (size_t s = 0; s < n; ++s) {
      if (!w[s].valid) continue;
      cv::Mat img, w3;
      w[s].image.convertTo(img, CV_32FC3);
      cv::cvtColor(weights[s], w3, cv::COLOR_GRAY2BGR);
      acc(w[s].roi) += img.mul(w3);
      wsum(w[s].roi) += weights[s];
    }
    cv::Mat out = hard.clone();
    parallel_for(pool, static_cast<size_t>(canvas.height), [&](size_t yy) {
      const int y = static_cast<int>(yy);
      const cv::Vec3f* a = acc.ptr<cv::Vec3f>(y);
      const float* ws = wsum.ptr<float>(y);
      cv::Vec3b* o8 = out.ptr<cv::Vec3b>(y);
      for (int x = 0; x < canvas.width; ++x) {
        if (ws[x] > 1e-6f) {
          const float inv = 1.0f / ws[x];
          for (int c = 0; c < 3; ++c) o8[x][c] = cv::saturate_cast<uint8_t>(a[x][c] * inv);
        }
      }
    });
    *pano = out;
    return report;
  }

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
