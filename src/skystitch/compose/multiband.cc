#include "skystitch/compose/multiband.h"

#include <algorithm>
#include <atomic>
#include <cmath>

#include <Eigen/Dense>
#include <opencv2/imgproc.hpp>

#include "skystitch/compose/exposure.h"
#include "skystitch/compose/placement.h"
#include "skystitch/compose/seams.h"
#include "skystitch/geometry/homography.h"
#include "skystitch/geometry/opencv_bridge.h"
#include "skystitch/geometry/polygon.h"
#include "skystitch/util/timer.h"

namespace skystitch::compose_detail {
namespace {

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

// Voronoi labels and the hard composite (each pixel from its label's source); counts each source's pixels.
cv::Mat label_and_compose_hard(const Canvas& canvas, const std::vector<Warped>& w, ThreadPool* pool, cv::Mat* hard,
                               ComposeReport* report) {
  std::vector<SeamSource> seams(w.size());
  for (size_t s = 0; s < w.size(); ++s) seams[s] = {w[s].valid, w[s].roi, &w[s].mask, w[s].centre};
  cv::Mat labels = voronoi_labels(canvas.width, canvas.height, seams, pool);
  *hard = cv::Mat::zeros(canvas.height, canvas.width, CV_8UC3);
  parallel_for(pool, w.size(), [&](size_t s) {
    if (!w[s].valid) return;
    cv::Mat mine;
    cv::compare(labels(w[s].roi), cv::Scalar(static_cast<double>(s)), mine, cv::CMP_EQ);
    report->pixels[s] = cv::countNonZero(mine);
    w[s].image.copyTo((*hard)(w[s].roi), mine);
  });
  return labels;
}

// Multi-band, only where a seam runs: tiles whose surroundings hold two or more labels. Returns the
// number of such tiles.
int blend_seam_tiles(const Canvas& canvas, const cv::Mat& labels, const cv::Mat& hard, const std::vector<Warped>& w,
                     const ComposeOptions& o, ThreadPool* pool, cv::Mat* out) {
  const int margin = 2 << o.bands;
  const int tiles_x = (canvas.width + o.tile_px - 1) / o.tile_px;
  const int tiles_y = (canvas.height + o.tile_px - 1) / o.tile_px;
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
    blend_tile(region, tile, labels, hard, w, present, o.bands, out);
  });
  return seam_tiles.load();
}

}  // namespace

ComposeReport render_multiband(const Canvas& canvas, const std::vector<ComposeSource>& sources,
                               const ComposeOptions& o, const ExposureModel* exposure, ThreadPool* pool, cv::Mat* pano) {
  ComposeReport report;
  const size_t n = sources.size();
  report.gains.assign(n, cv::Vec3d(1, 1, 1));
  report.pixels.assign(n, 0);
  std::vector<Warped> w(n);
  {
    ScopedTimer t(&report.warp_ms);
    parallel_for(pool, n, [&](size_t i) { w[i] = warp_source(canvas, sources[i]); });
  }
  if (exposure != nullptr || o.gain_compensation) {
    ScopedTimer t(&report.gain_ms);
    report.gains = exposure != nullptr ? exposure->gains() : solve_gains(w, o);
    parallel_for(pool, n, [&](size_t i) {
      if (w[i].valid) cv::multiply(w[i].image, cv::Scalar(report.gains[i][0], report.gains[i][1], report.gains[i][2]),
                                   w[i].image);
    });
  }
  cv::Mat hard, labels;
  {
    ScopedTimer t(&report.seam_ms);
    labels = label_and_compose_hard(canvas, w, pool, &hard, &report);
  }
  for (int p : report.pixels) report.covered_pixels += p;
  ScopedTimer t(&report.blend_ms);
  cv::Mat out = hard.clone();
  report.seam_tiles = blend_seam_tiles(canvas, labels, hard, w, o, pool, &out);
  *pano = out;
  return report;
}

}  // namespace skystitch::compose_detail
