// ORB features (Rublee et al. 2011) as the UAV side extracts them, spread over the image so that
// every overlap with a neighbour has features to match.
#pragma once

#include <cstdint>

#include <opencv2/core.hpp>

#include "skystitch/feature/feature_set.h"

namespace skystitch {

struct OrbOptions {
  int max_features = 1000;    // features kept per frame
  double scale_factor = 1.2;  // pyramid scale between levels
  int levels = 8;             // pyramid levels
  int fast_threshold = 20;    // FAST corner threshold (grey levels); a third of it in cells of weak texture
  int spread_cols = 8;        // the image is split into spread_cols x spread_rows cells and each cell
  int spread_rows = 8;        //   keeps its share of the strongest features (1 x 1: plain ORB)
  double oversample = 2.0;    // candidates detected per kept feature before spreading
  bool check() const;
};

// Features of a grey (CV_8UC1) or BGR (CV_8UC3) image. A textureless image gives few or none.
FeatureSet extract_orb(const cv::Mat& image, const OrbOptions& options);

}  // namespace skystitch
