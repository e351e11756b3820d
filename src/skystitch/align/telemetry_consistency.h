// Telemetry and images checking each other. A frame's telemetry prior places it on the panorama
// (position from GPS, rotation from yaw, scale from altitude); its accepted pairs place it relative
// to its neighbours. Two checks compare them, each against the uncertainty the telemetry states:
//  - per source (check_sources): every connected group of sources is placed from its pairs alone,
//    that placement is fitted to the priors by one similarity (the gauge), robustly, and a source
//    whose prior is off the group's fit beyond max_sigmas is flagged with the size of the
//    disagreement (a reversed yaw, a GPS jump, a frozen attitude). Only a group of at least
//    min_sources with a consistent majority can flag; two sources that disagree flag neither.
//  - per pair (check_pair): the pair's own relative placement against the two priors'; the station
//    rejects a pair beyond max_sigmas (PairRejection::kContradictsTelemetry) unless a source of it
//    is flagged.
#pragma once

#include <vector>

#include <Eigen/Core>

#include "skystitch/align/global_alignment.h"
#include "skystitch/util/options.h"

namespace skystitch {

struct ConsistencyOptions {
  double rotation_sigma_deg = 5.0;  // expected error of a prior's rotation (compass yaw, gimbal yaw)
  double scale_sigma = 0.03;        // expected relative error of a prior's scale (altitude error / altitude);
                                    //   the station uses AlignOptions::prior_shape_sigma
  double max_sigmas = 5.0;          // a disagreement beyond this many sigmas contradicts the telemetry
  int min_sources = 3;              // smallest group of paired sources that can flag one of them
  OptionProblems check() const {
    return OptionProblems()
        .above("rotation_sigma_deg", rotation_sigma_deg, 0.0)
        .above("scale_sigma", scale_sigma, 0.0)
        .above("max_sigmas", max_sigmas, 0.0)
        .at_least("min_sources", min_sources, 3);
  }
};

// One source as the checks see it: its telemetry prior and its stated horizontal uncertainty.
struct ConsistencySource {
  bool valid = false;  // has a telemetry prior
  Eigen::Matrix3d prior_pano_from_cam = Eigen::Matrix3d::Identity();
  int width = 0, height = 0;
  double position_sigma_px = 1.0;  // 1 sigma of the prior's position, panorama pixels
};

// How far one placement of a frame is from another: its image centre moved (panorama px), its
// image x axis turned (degrees, signed, (-180, 180]) and scaled (ratio), and the largest of the
// three in sigmas.
struct Disagreement {
  bool checked = false;  // the source was in a group that could be checked
  bool flagged = false;  // its telemetry contradicts the images beyond max_sigmas
  double position_px = 0.0;
  double rotation_deg = 0.0;
  double scale = 1.0;
  double sigmas = 0.0;
  // check_sources: where the group's pairs place it (its prior moved by the group's similarity).
  Eigen::Matrix3d placed_pano_from_cam = Eigen::Matrix3d::Identity();
};

// The disagreement between placements `placed` and `prior` of a w x h frame, in units of the given
// sigmas.
Disagreement placement_disagreement(const Eigen::Matrix3d& placed, const Eigen::Matrix3d& prior, int width,
                                    int height, double position_sigma_px, double rotation_sigma_deg,
                                    double scale_sigma);

// Per source (same order as `sources`); measured pairs only (predicted ones are not evidence).
std::vector<Disagreement> check_sources(const std::vector<ConsistencySource>& sources,
                                        const std::vector<PairConstraint>& pairs,
                                        const ConsistencyOptions& options);

// Pair a-b placed from a's prior through the pair's b_from_a, against b's prior.
Disagreement check_pair(const ConsistencySource& a, const ConsistencySource& b,
                        const Eigen::Matrix3d& b_from_a, const ConsistencyOptions& options);

}  // namespace skystitch
