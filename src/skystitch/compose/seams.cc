#include "skystitch/compose/seams.h"

namespace skystitch::compose_detail {

cv::Mat voronoi_labels(int width, int height, const std::vector<SeamSource>& w, ThreadPool* pool) {
  cv::Mat labels(height, width, CV_8U, cv::Scalar(kNoLabel));
  const size_t n = w.size();
  cv::Mat dist(height, width, CV_32F, cv::Scalar(std::numeric_limits<float>::infinity()));
  for (size_t s = 0; s < n; ++s) {
    if (!w[s].valid) continue;
    const cv::Rect r = w[s].roi;
    const double cx = w[s].centre.x(), cy = w[s].centre.y();
    parallel_for(pool, static_cast<size_t>(r.height), [&](size_t yy) {
      const int y = r.y + static_cast<int>(yy);
      const uint8_t* m = w[s].mask->ptr<uint8_t>(static_cast<int>(yy));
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
  return labels;
}

}  // namespace skystitch::compose_detail
