// The homography estimator for ransac(): correspondences src_i <-> dst_i, model dst_from_src,
// residual the transfer error in dst pixels.
#pragma once

#include <vector>

#include <Eigen/Core>

namespace skystitch {

class HomographyEstimator {
 public:
  using Model = Eigen::Matrix3d;
  static constexpr int kSampleSize = 4;

  HomographyEstimator(const std::vector<Eigen::Vector2d>* src, const std::vector<Eigen::Vector2d>* dst,
                      int gauss_newton_steps = 3);

  int num_data() const { return static_cast<int>(src_->size()); }
  bool fit_sample(const int* indices, Model* model) const;
  double squared_error(const Model& dst_from_src, int i) const;
  Eigen::Vector2d location(int i) const { return (*src_)[i]; }
  bool fit_inliers(const std::vector<int>& inliers, Model* model) const;
  // The hypothesis score in one pass over packed single-precision copies of the data (what
  // ransac() spends its time on): the inlier count below threshold2 (px^2), and the sums of the
  // inliers' src locations and their squares (taken about the data's mean, for precision).
  struct Tally {
    int inliers = 0;
    double sx = 0, sy = 0, sxx = 0, syy = 0;
  };
  Tally tally(const Model& dst_from_src, double threshold2) const;

 private:
  const std::vector<Eigen::Vector2d>* src_;
  const std::vector<Eigen::Vector2d>* dst_;
  int gauss_newton_steps_;
  // Packed copies: src x, y, dst x, y, and src about its mean.
  std::vector<float> sx_, sy_, dx_, dy_, cx_, cy_;
};

}  // namespace skystitch
