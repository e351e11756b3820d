// ORB features (Rublee et al. 2011) as the UAV side extracts them, spread over the image so that
// every overlap with a neighbour has features to match.
#pragma once

#include <cstdint>

#include <opencv2/core.hpp>

#include "skystitch/feature/feature_set.h"
#include "skystitch/util/options.h"

namespace skystitch {

struct OrbOptions {
  int max_features = 1000;    // features kept per frame
  double scale_factor = 1.2;  // pyramid scale between levels
  int levels = 4;             // pyramid levels: 1.2^3 = 1.7x of scale, for hovering UAVs at similar heights
                              //   (OpenCV's default 8 spans 3.6x)
  int fast_threshold = 20;    // FAST corner threshold (grey levels); a third of it in cells of weak texture
  int spread_cols = 8;        // the image is split into spread_cols x spread_rows cells and each cell
  int spread_rows = 8;        //   keeps its share of the strongest features (1 x 1: plain ORB)
  double oversample = 2.0;    // candidates detected per kept feature before spreading
  // UavNode tunes the FAST threshold frame by frame (tune_fast_threshold) so that full resolution has
  // about this many corners per candidate: on busy ground a low threshold finds tens of thousands,
  // and sorting them costs more than the rest of ORB. 0: the threshold stays fast_threshold.
  double corners_per_candidate = 4.0;
  OptionProblems check() const;
};

// Features of a grey (CV_8UC1) or BGR (CV_8UC3) image. A textureless image gives few or none.
// `threshold` > 0 replaces options.fast_threshold (the weak-cell pass uses a third of it).
FeatureSet extract_orb(const cv::Mat& image, const OrbOptions& options, int threshold = 0);

// The FAST threshold, starting from `current`, at which a grey image has about `target` corners,
// estimated on four windows of a sixteenth of the image in all: steps of 1.25x (at most three per
// call, so a video converges over a few frames), never below `floor` nor above 120.
int tune_fast_threshold(const cv::Mat& gray, int current, int floor, double target);

}  // namespace skystitch
