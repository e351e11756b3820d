#include "skystitch/pipeline/temporal.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Dense>
#include <Eigen/Geometry>

#include "skystitch/geometry/homography.h"

namespace skystitch {

const char* temporal_mode_name(TemporalMode m) {
  switch (m) {
    case TemporalMode::kStitching: return "stitch";
    case TemporalMode::kFlow: return "flow";
    case TemporalMode::kFused: return "fused";
  }
  return "fused";
}

const char* fusion_method_name(FusionMethod m) { return m == FusionMethod::kMekf ? "mekf" : "joint"; }

const char* late_policy_name(LatePolicy p) { return p == LatePolicy::kDrop ? "drop" : "extrapolate"; }

bool TemporalOptions::check() const {
  return max_predicted_frames >= 1 && predicted_pair_weight > 0 && predicted_pair_weight <= 1 && min_radius_px > 0 &&
         radius_gain >= 1 && radius_margin_px >= 0 && max_extrapolated_frames >= 0 && mekf_process_deg > 0 &&
         mekf_measurement_deg > 0 && mekf_centre_sigma_m > 0;
}

Eigen::Matrix3d predict_pair(const Eigen::Matrix3d& b_from_a, const Eigen::Matrix3d& flow_a,
                             const Eigen::Matrix3d& flow_b) {
  return normalize_homography(flow_b * b_from_a * flow_a.inverse());
}

double next_search_radius(double residual_px, double start_px, const TemporalOptions& o) {
  if (!std::isfinite(residual_px) || residual_px < 0) return start_px;
  return std::clamp(o.radius_gain * residual_px + o.radius_margin_px, std::min(o.min_radius_px, start_px), start_px);
}

RotationFilterStep rotation_filter(const Eigen::Matrix3d& predicted, const Eigen::Matrix3d& covariance,
                                   double process_rad, const Eigen::Matrix3d& measured, double measurement_rad) {
  const Eigen::Matrix3d p = covariance + process_rad * process_rad * Eigen::Matrix3d::Identity();
  const Eigen::Matrix3d r = measurement_rad * measurement_rad * Eigen::Matrix3d::Identity();
  // Innovation: the rotation vector taking the prediction to the measurement (world frame, left).
  const Eigen::AngleAxisd innovation(measured * predicted.transpose());
  const Eigen::Vector3d dtheta = innovation.angle() * innovation.axis();
  const Eigen::Matrix3d gain = p * (p + r).inverse();
  const Eigen::Vector3d correction = gain * dtheta;
  RotationFilterStep out;
  const double angle = correction.norm();
  const Eigen::Matrix3d dr =
      angle > 0 ? Eigen::AngleAxisd(angle, correction / angle).toRotationMatrix() : Eigen::Matrix3d::Identity();
  out.rotation = dr * predicted;
  out.covariance = (Eigen::Matrix3d::Identity() - gain) * p;
  return out;
}

namespace {

// d(ground point)/d(centre) of a pixel seen from a camera with a known rotation: the ray d = R K^-1 u
// meets z = 0 at C - C_z d / d_z, so ground = J C with J = [1 0 -dx/dz; 0 1 -dy/dz].
bool ground_jacobian(const Eigen::Matrix3d& k_inv, const Eigen::Matrix3d& enu_from_cam, const Eigen::Vector2d& u,
                     Eigen::Matrix<double, 2, 3>* j) {
  const Eigen::Vector3d d = enu_from_cam * (k_inv * Eigen::Vector3d(u.x(), u.y(), 1.0));
  if (!(d.z() < -1e-9)) return false;  // the ray must point down
  *j << 1, 0, -d.x() / d.z(), 0, 1, -d.y() / d.z();
  return true;
}

}  // namespace

bool solve_centres(const std::vector<Eigen::Matrix3d>& camera_matrix, const std::vector<Eigen::Matrix3d>& enu_from_cam,
                   const std::vector<char>& active, const std::vector<CentrePair>& pairs, double pair_sigma_m,
                   double prior_sigma_m, std::vector<Eigen::Vector3d>* centres) {
  const int n = static_cast<int>(centres->size());
  if (static_cast<int>(camera_matrix.size()) != n || static_cast<int>(enu_from_cam.size()) != n ||
      static_cast<int>(active.size()) != n || !(pair_sigma_m > 0) || !(prior_sigma_m > 0))
    return false;
  std::vector<int> var(n, -1);
  int nv = 0;
  for (int s = 0; s < n; ++s)
    if (active[s]) var[s] = nv++;
  if (nv == 0) return true;
  std::vector<Eigen::Matrix3d> k_inv(n);
  for (int s = 0; s < n; ++s) k_inv[s] = camera_matrix[s].inverse();
  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(3 * nv, 3 * nv);
  Eigen::VectorXd b = Eigen::VectorXd::Zero(3 * nv);
  const double wp = 1.0 / (pair_sigma_m * pair_sigma_m);
  for (const CentrePair& p : pairs) {
    if (p.a < 0 || p.b < 0 || p.a >= n || p.b >= n) return false;
    const int va = var[p.a], vb = var[p.b];
    if (va < 0 || vb < 0) continue;
    for (size_t q = 0; q < p.pixels_a.size() && q < p.pixels_b.size(); ++q) {
      Eigen::Matrix<double, 2, 3> ja, jb;
      if (!ground_jacobian(k_inv[p.a], enu_from_cam[p.a], p.pixels_a[q], &ja) ||
          !ground_jacobian(k_inv[p.b], enu_from_cam[p.b], p.pixels_b[q], &jb))
        continue;
      // residual = ja C_a - jb C_b
      const double w = wp * p.weight;
      a.block<3, 3>(3 * va, 3 * va) += w * ja.transpose() * ja;
      a.block<3, 3>(3 * vb, 3 * vb) += w * jb.transpose() * jb;
      a.block<3, 3>(3 * va, 3 * vb) -= w * ja.transpose() * jb;
      a.block<3, 3>(3 * vb, 3 * va) -= w * jb.transpose() * ja;
    }
  }
  const double w0 = 1.0 / (prior_sigma_m * prior_sigma_m);
  for (int s = 0; s < n; ++s) {
    if (var[s] < 0) continue;
    a.block<3, 3>(3 * var[s], 3 * var[s]) += w0 * Eigen::Matrix3d::Identity();
    b.segment<3>(3 * var[s]) += w0 * (*centres)[s];
  }
  const Eigen::VectorXd x = a.ldlt().solve(b);
  if (!x.allFinite()) return false;
  for (int s = 0; s < n; ++s)
    if (var[s] >= 0) (*centres)[s] = x.segment<3>(3 * var[s]);
  return true;
}

}  // namespace skystitch
