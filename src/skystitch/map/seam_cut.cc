#include "skystitch/map/seam_cut.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include <opencv2/imgproc.hpp>
#include <opencv2/stitching/detail/seam_finders.hpp>

namespace skystitch {

namespace {

// new_side: where in the overlap's box the cut gives the new frame (CV_8U, 255), at full size.
cv::Mat cut_overlap(const cv::Mat& old_colour, const cv::Mat& old_mask, const cv::Mat& new_colour,
                    const cv::Mat& new_mask, const cv::Rect& box, double max_megapixels) {
  const double scale = std::min(1.0, std::sqrt(max_megapixels * 1e6 / std::max(1, box.area())));
  const cv::Size small(std::max(1, static_cast<int>(std::lround(box.width * scale))),
                       std::max(1, static_cast<int>(std::lround(box.height * scale))));
  std::vector<cv::UMat> images(2), masks(2);
  const cv::Mat* colours[2] = {&old_colour, &new_colour};
  const cv::Mat* own[2] = {&old_mask, &new_mask};
  for (int i = 0; i < 2; ++i) {
    cv::Mat c, m;
    cv::resize((*colours[i])(box), c, small, 0, 0, cv::INTER_AREA);
    c.convertTo(images[static_cast<size_t>(i)], CV_32FC3);
    cv::resize((*own[i])(box), m, small, 0, 0, cv::INTER_NEAREST);
    m.copyTo(masks[static_cast<size_t>(i)]);
  }
  cv::detail::DpSeamFinder finder(cv::detail::DpSeamFinder::COLOR_GRAD);
  finder.find(images, {cv::Point(0, 0), cv::Point(0, 0)}, masks);
  cv::Mat side;
  cv::resize(masks[1].getMat(cv::ACCESS_READ), side, box.size(), 0, 0, cv::INTER_NEAREST);
  return side;
}

}  // namespace

cv::Mat seam_cut_share(const cv::Mat& old_colour, const cv::Mat& old_weight, const cv::Mat& new_colour,
                       const cv::Mat& new_weight, const SeamCutOptions& options, SeamCutStats* stats) {
  const cv::Mat old_mask = old_weight > 0, new_mask = new_weight > 0;
  const cv::Mat overlap = old_mask & new_mask;
  cv::Mat share = cv::Mat::zeros(new_weight.size(), CV_32F);
  share.setTo(1.0f, new_mask);
  const cv::Rect box = cv::boundingRect(overlap);
  if (box.empty()) return share;
  // Each side of the cut: the new frame's (its side of the overlap and where it alone has pixels)
  // and the map's; the share fades from one to the other over the feather either side.
  cv::Mat new_side = new_mask & ~old_mask;
  cv::Mat cut = cv::Mat::zeros(new_weight.size(), CV_8U);
  cut_overlap(old_colour, old_mask, new_colour, new_mask, box, options.max_megapixels).copyTo(cut(box));
  new_side |= cut & overlap;
  const cv::Mat old_side = old_mask & ~new_side;
  cv::Mat to_old, to_new;
  cv::distanceTransform(~old_side, to_old, cv::DIST_L2, 3);
  cv::distanceTransform(~new_side, to_new, cv::DIST_L2, 3);
  cv::Mat grey_old, grey_new, difference;
  cv::cvtColor(old_colour, grey_old, cv::COLOR_BGR2GRAY);
  cv::cvtColor(new_colour, grey_new, cv::COLOR_BGR2GRAY);
  cv::absdiff(grey_old, grey_new, difference);
  const float f = static_cast<float>(std::max(1, options.feather_px));
  for (int y = box.y; y < box.y + box.height; ++y) {
    const uchar* o = overlap.ptr<uchar>(y);
    const uchar* ns = new_side.ptr<uchar>(y);
    const uchar* nw = new_weight.ptr<uchar>(y);
    const uchar* d = difference.ptr<uchar>(y);
    const float* a = to_old.ptr<float>(y);
    const float* b = to_new.ptr<float>(y);
    float* s = share.ptr<float>(y);
    for (int x = box.x; x < box.x + box.width; ++x) {
      if (!o[x]) continue;
      const float signed_distance = ns[x] ? std::min(a[x], f) : -std::min(b[x], f);
      s[x] = std::min(std::clamp(0.5f + signed_distance / (2.0f * f), 0.0f, 1.0f), nw[x] / 255.0f);
      // The figures: where the cut was free (clear of the frame's own feathered border), the
      // overlap's pixels, and the seam's (the new side's pixels next to the map's).
      if (stats && nw[x] == 255) {
        stats->overlap_difference_sum += d[x];
        ++stats->overlap_px;
        if (ns[x] && a[x] <= 1.5f) {
          stats->seam_difference_sum += d[x];
          ++stats->seam_px;
        }
      }
    }
  }
  if (stats) ++stats->cuts;
  return share;
}

}  // namespace skystitch
