#include "skystitch/track/temporal_filter.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include <Eigen/Dense>
#include <Eigen/Geometry>

#include "skystitch/geometry/camera.h"
#include "skystitch/geometry/homography.h"

namespace skystitch {

OptionProblems TemporalOptions::check() const {
  return OptionProblems()
      .at_least("max_predicted_frames", max_predicted_frames, 1)
      .above_at_most("predicted_pair_weight", predicted_pair_weight, 0.0, 1.0)
      .above("min_radius_px", min_radius_px, 0.0)
      .at_least("radius_gain", radius_gain, 1.0)
      .at_least("radius_margin_px", radius_margin_px, 0.0)
      .at_least("max_extrapolated_frames", max_extrapolated_frames, 0)
      .above("mekf_process_deg", mekf_process_deg, 0.0)
      .above("mekf_measurement_deg", mekf_measurement_deg, 0.0)
      .above("mekf_centre_sigma_m", mekf_centre_sigma_m, 0.0);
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

// Adds one pair's normal equations (residual ja C_a - jb C_b per matched pixel) to `a`.
void add_centre_pair(const CentrePair& p, int va, int vb, const std::vector<Eigen::Matrix3d>& k_inv,
                     const std::vector<Eigen::Matrix3d>& enu_from_cam, double wp, Eigen::MatrixXd* a) {
  for (size_t q = 0; q < p.pixels_a.size() && q < p.pixels_b.size(); ++q) {
    Eigen::Matrix<double, 2, 3> ja, jb;
    if (!ground_jacobian(k_inv[p.a], enu_from_cam[p.a], p.pixels_a[q], &ja) ||
        !ground_jacobian(k_inv[p.b], enu_from_cam[p.b], p.pixels_b[q], &jb))
      continue;
    const double w = wp * p.weight;
    a->block<3, 3>(3 * va, 3 * va) += w * ja.transpose() * ja;
    a->block<3, 3>(3 * vb, 3 * vb) += w * jb.transpose() * jb;
    a->block<3, 3>(3 * va, 3 * vb) -= w * ja.transpose() * jb;
    a->block<3, 3>(3 * vb, 3 * va) -= w * jb.transpose() * ja;
  }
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
    if (var[p.a] >= 0 && var[p.b] >= 0) add_centre_pair(p, var[p.a], var[p.b], k_inv, enu_from_cam, wp, &a);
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

// ---------------------------------------------------------------------------------------------------

TemporalFilter::TemporalFilter(TemporalOptions options, double start_radius_px)
    : options_(std::move(options)), start_radius_px_(start_radius_px) {
  options_.check().throw_if_invalid("TemporalFilter");
  if (!(start_radius_px > 0)) throw std::invalid_argument("TemporalFilter: the start radius must be positive");
}

void TemporalFilter::reset() {
  sources_.clear();
  pairs_.clear();
}

const TemporalFilter::Source* TemporalFilter::source(int s) const {
  return s >= 0 && s < static_cast<int>(sources_.size()) ? &sources_[s] : nullptr;
}

void TemporalFilter::grow(size_t n) {
  if (sources_.size() < n) sources_.resize(n);
}

std::optional<Eigen::Matrix3d> TemporalFilter::predict(int s, const InterFrameMotion& flow) const {
  const Source* ts = source(s);
  if (ts == nullptr || !ts->valid || !flow.valid || flow.from_frame != ts->frame) return std::nullopt;
  const Eigen::Matrix3d p = normalize_homography(ts->pano_from_cam * flow.now_from_prev.inverse());
  if (!p.allFinite()) return std::nullopt;
  return p;
}

std::optional<Eigen::Matrix3d> TemporalFilter::corrected_prior(int s, const Eigen::Matrix3d& prior) const {
  const Source* ts = source(s);
  if (!options_.drift_compensation || ts == nullptr || !ts->correction_valid) return std::nullopt;
  return normalize_homography(ts->correction * prior);
}

std::optional<double> TemporalFilter::verified_radius(int a, int b) const {
  if (!options_.drift_compensation) return std::nullopt;
  const auto it = pairs_.find({a, b});
  if (it == pairs_.end() || !(it->second.radius_px > 0) || !(it->second.radius_px < start_radius_px_))
    return std::nullopt;
  return it->second.radius_px;
}

std::optional<Eigen::Matrix3d> TemporalFilter::recover_pair(int a, int b, const InterFrameMotion& flow_a,
                                                            const InterFrameMotion& flow_b, int min_flow_inliers) const {
  if (!options_.fused() || !options_.recover_pairs) return std::nullopt;
  const auto it = pairs_.find({a, b});
  if (it == pairs_.end() || !it->second.valid || it->second.predicted_frames >= options_.max_predicted_frames)
    return std::nullopt;
  const Pair& p = it->second;
  if (!flow_a.valid || !flow_b.valid || flow_a.from_frame != p.frame_a || flow_b.from_frame != p.frame_b)
    return std::nullopt;
  if (std::min(flow_a.inliers, flow_b.inliers) < min_flow_inliers) return std::nullopt;
  const Eigen::Matrix3d h = predict_pair(p.b_from_a, flow_a.now_from_prev, flow_b.now_from_prev);
  if (!h.allFinite()) return std::nullopt;
  return h;
}

// One stitched source's rotation through the MEKF; *measured_rotation and *centre receive its
// stitched pose. False when that pose cannot be recovered from its placement.
bool TemporalFilter::filter_rotation(const PanoGround& pano, const std::optional<Eigen::Matrix3d>& prediction, int s,
                                     const MekfSource& in, Eigen::Matrix3d* measured_rotation, Eigen::Vector3d* centre) {
  const double deg = M_PI / 180.0;
  auto pose_of = [&](const Eigen::Matrix3d& pano_from_cam, CameraPose* pose) {
    return pose_from_ground_homography(in.camera_matrix, pano.ground_from_pano * pano_from_cam, pose);
  };
  CameraPose measured;
  if (!pose_of(in.pano_from_cam, &measured)) return false;
  Source& ts = sources_[s];
  CameraPose predicted, before;
  *centre = measured.position;
  *measured_rotation = measured.enu_from_cam;
  if (ts.filter_valid && prediction && pose_of(*prediction, &predicted) && pose_of(ts.pano_from_cam, &before)) {
    // The flow turned the camera as it moved its placement: apply that turn to the filtered rotation.
    const Eigen::Matrix3d turn = predicted.enu_from_cam * before.enu_from_cam.transpose();
    const RotationFilterStep step = rotation_filter(turn * ts.rotation, ts.covariance, options_.mekf_process_deg * deg,
                                                    measured.enu_from_cam, options_.mekf_measurement_deg * deg);
    ts.rotation = step.rotation;
    ts.covariance = step.covariance;
  } else {
    ts.rotation = measured.enu_from_cam;
    ts.covariance = std::pow(options_.mekf_measurement_deg * deg, 2) * Eigen::Matrix3d::Identity();
  }
  ts.filter_valid = true;
  return true;
}

bool TemporalFilter::fuse_mekf(const PanoGround& pano, const std::vector<std::optional<Eigen::Matrix3d>>& predictions,
                               const std::vector<CentrePair>& pairs, double pair_sigma_m,
                               std::vector<MekfSource>* sources) {
  const int n = static_cast<int>(sources->size());
  grow(sources->size());
  std::vector<Eigen::Matrix3d> k(n), rotation(n, Eigen::Matrix3d::Identity()), stitched_rotation(n);
  std::vector<Eigen::Vector3d> centre(n, Eigen::Vector3d::Zero()), stitched_centre(n);
  std::vector<char> active(n, 0);
  for (int s = 0; s < n; ++s) {
    const MekfSource& in = (*sources)[s];
    k[s] = in.camera_matrix;
    if (!in.stitched) continue;
    const std::optional<Eigen::Matrix3d> prediction = s < static_cast<int>(predictions.size()) ? predictions[s] : std::nullopt;
    if (!filter_rotation(pano, prediction, s, in, &stitched_rotation[s], &centre[s])) continue;
    stitched_centre[s] = centre[s];
    rotation[s] = sources_[s].rotation;
    active[s] = 1;
  }
  // Translations: least squares on the pairs' overlap points with the filtered rotations.
  if (!solve_centres(k, rotation, active, pairs, pair_sigma_m, options_.mekf_centre_sigma_m, &centre)) return false;
  // The filtered pose replaces the stitched one as a correction of the stitched placement, so that
  // what a rigid camera cannot express of the 8-parameter fit (the sub-pixel detail) is kept.
  for (int s = 0; s < n; ++s) {
    if (!active[s]) continue;
    MekfSource& out = (*sources)[s];
    const Eigen::Matrix3d filtered = ground_from_cam(k[s], CameraPose{centre[s], rotation[s]});
    const Eigen::Matrix3d rigid = ground_from_cam(k[s], CameraPose{stitched_centre[s], stitched_rotation[s]});
    const Eigen::Matrix3d fused = normalize_homography(pano.pano_from_ground * filtered * rigid.inverse() *
                                                       pano.ground_from_pano * out.pano_from_cam);
    if (fused.allFinite()) out.pano_from_cam = fused;
  }
  return true;
}

std::optional<Extrapolation> TemporalFilter::extrapolate(int s, int64_t last_frame,
                                                         const InterFrameMotion& last_flow) const {
  const Source* ts = source(s);
  if (options_.late != LatePolicy::kExtrapolate || ts == nullptr || !ts->valid ||
      ts->extrapolated >= options_.max_extrapolated_frames || last_frame != ts->frame)
    return std::nullopt;
  // Warping the last frame by the flow F and placing it at the advanced pose X F^-1 puts its ground
  // content exactly where X puts the unwarped frame (the flow cancels), so the last frame is shown
  // at its own alignment and the advanced pose is what tools that want the camera's place now read.
  Extrapolation e;
  e.frame = ts->frame;
  e.pano_from_cam = ts->pano_from_cam;
  e.advanced_pano_from_cam = ts->pano_from_cam;
  const Eigen::Matrix3d step =
      last_flow.valid ? Eigen::Matrix3d(last_flow.now_from_prev.inverse()) : Eigen::Matrix3d::Identity();
  for (int k = 0; k <= ts->extrapolated; ++k) e.advanced_pano_from_cam = normalize_homography(e.advanced_pano_from_cam * step);
  return e;
}

void TemporalFilter::advance(const std::vector<SourceOutcome>& sources, const std::vector<PairOutcome>& pairs) {
  grow(sources.size());
  for (size_t s = 0; s < sources.size(); ++s) {
    Source& ts = sources_[s];
    const SourceOutcome& r = sources[s];
    if (!r.present) {
      ++ts.extrapolated;
      continue;
    }
    ts.valid = r.placed;
    ts.frame = r.frame;
    ts.extrapolated = 0;
    if (!r.placed) {
      ts.filter_valid = false;
      continue;
    }
    ts.pano_from_cam = r.pano_from_cam;
    if (r.prior_valid) {
      ts.correction = normalize_homography(r.pano_from_cam * r.prior_pano_from_cam.inverse());
      ts.correction_valid = ts.correction.allFinite();
    }
  }
  for (const PairOutcome& pr : pairs) {
    Pair& tp = pairs_[{pr.a, pr.b}];
    if (pr.accepted || pr.predicted) {
      tp.valid = true;
      tp.frame_a = pr.frame_a;
      tp.frame_b = pr.frame_b;
      tp.b_from_a = pr.b_from_a;
      tp.predicted_frames = pr.accepted ? 0 : tp.predicted_frames + 1;
    } else {
      tp = Pair{};
    }
    tp.radius_px = pr.accepted ? next_search_radius(pr.prior_residual_px, start_radius_px_, options_) : 0.0;
  }
}

}  // namespace skystitch
