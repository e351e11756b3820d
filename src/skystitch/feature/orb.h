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
  // Frames whose longer side exceeds this are detected on a copy shrunk by the smallest whole factor
  // that brings it within (area averaging), the keypoints scaled back to full-image pixels: a 4000 px
  // survey photo's fine grain (sand, grass) gives corners that do not repeat between photos (4x:
  // 1000 px), and detecting at full size costs ~10x. 1920 px video is detected at 960 px; the
  // simulator's 1280 px frames at full size. 0: always full resolution.
  int detect_max_side = 1280;
  OptionProblems check() const;
};

// Features of a grey (CV_8UC1) or BGR (CV_8UC3) image. A textureless image gives few or none.
// Detected on detection_image(image) (FeatureSet::detect_scale says how much smaller it was).
// `threshold` > 0 replaces options.fast_threshold (the weak-cell pass uses a third of it).
FeatureSet extract_orb(const cv::Mat& image, const OrbOptions& options, int threshold = 0);

// The FAST threshold, starting from `current`, at which a grey image has about `target` corners,
// estimated on four windows of a sixteenth of the image in all: steps of 1.25x (at most three per
// call, so a video converges over a few frames), never below `floor` nor above 120.
// The image features are detected on: `gray` itself, or a copy shrunk by a whole factor to within
// options.detect_max_side; *scale (full-image pixels per detection pixel, the factor) says which.
cv::Mat detection_image(const cv::Mat& gray, const OrbOptions& options, double* scale);

int tune_fast_threshold(const cv::Mat& gray, int current, int floor, double target);

}  // namespace skystitch
