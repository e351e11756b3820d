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
                      int gauss_newton_steps = 3)
      : src_(src), dst_(dst), gauss_newton_steps_(gauss_newton_steps) {}

  int num_data() const { return static_cast<int>(src_->size()); }
  bool fit_sample(const int* indices, Model* model) const;
  double squared_error(const Model& dst_from_src, int i) const;
  Eigen::Vector2d location(int i) const { return (*src_)[i]; }
  bool fit_inliers(const std::vector<int>& inliers, Model* model) const;

 private:
  const std::vector<Eigen::Vector2d>* src_;
  const std::vector<Eigen::Vector2d>* dst_;
  int gauss_newton_steps_;
};

}  // namespace skystitch
