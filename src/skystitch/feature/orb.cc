#include "skystitch/feature/orb.h"

#include <algorithm>
#include <numeric>
#include <stdexcept>

#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

namespace skystitch {

bool OrbOptions::check() const {
  return max_features > 0 && scale_factor > 1.0 && scale_factor < 4.0 && levels >= 1 && levels <= 16 &&
         fast_threshold >= 1 && fast_threshold < 255 && spread_cols >= 1 && spread_rows >= 1 && oversample >= 1.0;
}

namespace {

// Keeps `keep` keypoints: first each cell's strongest up to its share, then the strongest of the rest.
std::vector<int> spread(const std::vector<cv::KeyPoint>& kps, int width, int height, const OrbOptions& o,
                        size_t keep) {
  std::vector<int> order(kps.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return kps[a].response > kps[b].response; });
  if (kps.size() <= keep) return order;
  const int cells = o.spread_cols * o.spread_rows;
  const size_t share = (keep + cells - 1) / cells;
  std::vector<size_t> used(cells, 0);
  std::vector<char> taken(kps.size(), 0);
  std::vector<int> out;
  out.reserve(keep);
  for (int idx : order) {
    const int cx = std::clamp(static_cast<int>(kps[idx].pt.x * o.spread_cols / width), 0, o.spread_cols - 1);
    const int cy = std::clamp(static_cast<int>(kps[idx].pt.y * o.spread_rows / height), 0, o.spread_rows - 1);
    size_t& n = used[cy * o.spread_cols + cx];
    if (n < share && out.size() < keep) {
      ++n;
      taken[idx] = 1;
      out.push_back(idx);
    }
  }
  for (int idx : order) {
    if (out.size() >= keep) break;
    if (!taken[idx]) out.push_back(idx);
  }
  return out;
}

}  // namespace

FeatureSet extract_orb(const cv::Mat& image, const OrbOptions& o) {
  if (!o.check()) throw std::invalid_argument("extract_orb: invalid OrbOptions");
  if (image.empty() || (image.type() != CV_8UC1 && image.type() != CV_8UC3))
    throw std::invalid_argument("extract_orb: expects a non-empty CV_8UC1 or CV_8UC3 image");
  cv::Mat gray;
  if (image.channels() == 3) {
    cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
  } else {
    gray = image;
  }
  FeatureSet out;
  out.image_width = gray.cols;
  out.image_height = gray.rows;
  const int candidates = static_cast<int>(o.max_features * o.oversample);
  std::vector<cv::KeyPoint> kps;
  cv::Mat desc;
  // Low-contrast ground (haze, water, dusk) gives few FAST corners at the usual threshold: retry lower.
  for (int threshold = o.fast_threshold;; threshold = std::max(1, threshold / 2)) {
    cv::Ptr<cv::ORB> orb = cv::ORB::create(candidates, static_cast<float>(o.scale_factor), o.levels, 31, 0, 2,
                                           cv::ORB::HARRIS_SCORE, 31, threshold);
    kps.clear();
    orb->detect(gray, kps);
    if (static_cast<int>(kps.size()) >= o.max_features / 2 || threshold <= 5) {
      const std::vector<int> keep = spread(kps, gray.cols, gray.rows, o, static_cast<size_t>(o.max_features));
      std::vector<cv::KeyPoint> kept;
      kept.reserve(keep.size());
      for (int i : keep) kept.push_back(kps[i]);
      orb->compute(gray, kept, desc);
      kps = std::move(kept);
      break;
    }
  }
  out.keypoints.reserve(kps.size());
  for (const cv::KeyPoint& k : kps) {
    out.keypoints.push_back({k.pt.x, k.pt.y, k.size, k.angle, k.response, k.octave});
  }
  out.descriptors = kps.empty() ? cv::Mat() : desc.clone();
  return out;
}

}  // namespace skystitch
