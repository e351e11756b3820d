#include "skystitch/feature/orb.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <stdexcept>

#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

namespace skystitch {

OptionProblems OrbOptions::check() const {
  return OptionProblems()
      .at_least("max_features", max_features, 1)
      .require(scale_factor > 1.0 && scale_factor < 4.0, "scale_factor", scale_factor, "must be in (1, 4)")
      .in_range("levels", levels, 1, 16)
      .in_range("fast_threshold", fast_threshold, 1, 254)
      .at_least("corners_per_candidate", corners_per_candidate, 0.0)
      .at_least("spread_cols", spread_cols, 1)
      .at_least("spread_rows", spread_rows, 1)
      .at_least("oversample", oversample, 1.0)
      .require(detect_max_side == 0 || detect_max_side >= 64, "detect_max_side", detect_max_side,
               "must be 0 (full resolution) or at least 64");
}

cv::Mat detection_image(const cv::Mat& gray, const OrbOptions& o, double* scale) {
  *scale = 1.0;
  const int side = std::max(gray.cols, gray.rows);
  if (o.detect_max_side <= 0 || side <= o.detect_max_side) return gray;
  const int factor = (side + o.detect_max_side - 1) / o.detect_max_side;
  cv::Mat small;
  // A whole factor keeps the pixel grids aligned: full = (small + 0.5) * factor - 0.5 exactly.
  cv::resize(gray(cv::Rect(0, 0, gray.cols / factor * factor, gray.rows / factor * factor)), small,
             cv::Size(gray.cols / factor, gray.rows / factor), 0, 0, cv::INTER_AREA);
  *scale = factor;
  return small;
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

FeatureSet extract_orb(const cv::Mat& image, const OrbOptions& o, int threshold) {
  o.check().throw_if_invalid("extract_orb");
  if (image.empty() || (image.type() != CV_8UC1 && image.type() != CV_8UC3))
    throw std::invalid_argument("extract_orb: expects a non-empty CV_8UC1 or CV_8UC3 image");
  cv::Mat full;
  if (image.channels() == 3) {
    cv::cvtColor(image, full, cv::COLOR_BGR2GRAY);
  } else {
    full = image;
  }
  FeatureSet out;
  out.image_width = full.cols;
  out.image_height = full.rows;
  double scale = 1.0;
  const cv::Mat gray = detection_image(full, o, &scale);
  out.detect_scale = static_cast<float>(scale);
  const int candidates = static_cast<int>(o.max_features * o.oversample);
  auto orb_with = [&](int threshold) {
    return cv::ORB::create(candidates, static_cast<float>(o.scale_factor), o.levels, 31, 0, 2, cv::ORB::HARRIS_SCORE,
                           31, threshold);
  };
  std::vector<cv::KeyPoint> kps;
  const int primary = threshold > 0 ? std::min(threshold, 254) : o.fast_threshold;
  cv::Ptr<cv::ORB> orb = orb_with(primary);
  orb->detect(gray, kps);
  // Cells of weak texture (a road, a lawn) get few candidates (under a quarter of their share) at the
  // usual threshold because the strongest corners elsewhere take the whole budget; a second pass at
  // a third of the threshold, masked to those cells, gives every part of the image features to match
  // with its neighbours.
  const int cells = o.spread_cols * o.spread_rows;
  const size_t share = (static_cast<size_t>(o.max_features) + cells - 1) / cells;
  std::vector<size_t> per_cell(cells, 0);
  auto cell_of = [&](const cv::Point2f& p) {
    const int cx = std::clamp(static_cast<int>(p.x * o.spread_cols / gray.cols), 0, o.spread_cols - 1);
    const int cy = std::clamp(static_cast<int>(p.y * o.spread_rows / gray.rows), 0, o.spread_rows - 1);
    return cy * o.spread_cols + cx;
  };
  for (const cv::KeyPoint& k : kps) ++per_cell[cell_of(k.pt)];
  const int low_threshold = std::max(3, primary / 3);
  if (low_threshold < primary) {
    cv::Ptr<cv::ORB> low;
    // Runs of consecutive weak cells along each cell row, searched as one strip each.
    for (int cy = 0; cy < o.spread_rows; ++cy) {
      for (int cx = 0; cx < o.spread_cols;) {
        if (per_cell[cy * o.spread_cols + cx] * 4 >= share) {
          ++cx;
          continue;
        }
        int end = cx;
        while (end < o.spread_cols && per_cell[cy * o.spread_cols + end] * 4 < share) ++end;
        const int x0 = cx * gray.cols / o.spread_cols, x1 = end * gray.cols / o.spread_cols;
        const int y0 = cy * gray.rows / o.spread_rows, y1 = (cy + 1) * gray.rows / o.spread_rows;
        // The run plus the border ORB needs around a keypoint, so that the run itself is searched.
        constexpr int kBorder = 32;
        const cv::Rect crop = cv::Rect(x0 - kBorder, y0 - kBorder, x1 - x0 + 2 * kBorder, y1 - y0 + 2 * kBorder) &
                              cv::Rect(0, 0, gray.cols, gray.rows);
        if (!low) {
          low = cv::ORB::create(1, static_cast<float>(o.scale_factor), std::min(o.levels, 2), 31, 0, 2,
                                cv::ORB::HARRIS_SCORE, 31, low_threshold);
        }
        low->setMaxFeatures(static_cast<int>(2 * share) * (end - cx));
        std::vector<cv::KeyPoint> extra;
        low->detect(gray(crop), extra);
        for (cv::KeyPoint k : extra) {
          k.pt.x += static_cast<float>(crop.x);
          k.pt.y += static_cast<float>(crop.y);
          if (k.pt.x >= x0 && k.pt.x < x1 && k.pt.y >= y0 && k.pt.y < y1) kps.push_back(k);
        }
        cx = end;
      }
    }
  }
  const std::vector<int> keep = spread(kps, gray.cols, gray.rows, o, static_cast<size_t>(o.max_features));
  std::vector<cv::KeyPoint> kept;
  kept.reserve(keep.size());
  for (int i : keep) kept.push_back(kps[i]);
  cv::Mat desc;
  orb->compute(gray, kept, desc);
  kps = std::move(kept);
  out.keypoints.reserve(kps.size());
  const float sc = static_cast<float>(scale);
  for (const cv::KeyPoint& k : kps) {
    // Pixel centres on integers in both images: full = (detected + 0.5) * scale - 0.5.
    out.keypoints.push_back({(k.pt.x + 0.5f) * sc - 0.5f, (k.pt.y + 0.5f) * sc - 0.5f, k.size * sc, k.angle,
                             k.response, k.octave});
  }
  out.descriptors = kps.empty() ? cv::Mat() : desc.clone();
  return out;
}

int tune_fast_threshold(const cv::Mat& gray, int current, int floor, double target) {
  if (gray.empty() || gray.type() != CV_8UC1 || target <= 0) return current;
  const int w = gray.cols / 8, h = gray.rows / 8;
  if (w < 16 || h < 16) return current;
  auto estimate = [&](int t) {
    size_t n = 0;
    std::vector<cv::KeyPoint> k;
    for (int qy = 0; qy < 2; ++qy) {
      for (int qx = 0; qx < 2; ++qx) {
        const cv::Rect r(gray.cols / 4 + qx * gray.cols / 2 - w / 2, gray.rows / 4 + qy * gray.rows / 2 - h / 2, w, h);
        cv::FAST(gray(r), k, t, true);
        n += k.size();
      }
    }
    return 16.0 * static_cast<double>(n);
  };
  int t = std::clamp(current, floor, 120);
  for (int step = 0; step < 3; ++step) {
    const double n = estimate(t);
    int next = t;
    if (n > 1.5 * target) next = std::min(120, std::max(t + 1, static_cast<int>(t * 1.25)));
    if (n < target / 1.5) next = std::max(floor, std::min(t - 1, static_cast<int>(t / 1.25)));
    if (next == t) break;
    t = next;
  }
  return t;
}

}  // namespace skystitch
