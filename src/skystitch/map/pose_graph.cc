#include "skystitch/map/pose_graph.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <optional>
#include <set>
#include <utility>

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include "skystitch/util/timer.h"
#include "skystitch/util/units.h"

namespace skystitch {

namespace {

// A camera point (cam frame) of ENU point `x` for pose p = (centre, enu_from_cam angle-axis).
template <typename T>
void cam_point(const T* pose, const T* x, T* out) {
  const T d[3] = {x[0] - pose[0], x[1] - pose[1], x[2] - pose[2]};
  const T inverse[3] = {-pose[3], -pose[4], -pose[5]};
  ceres::AngleAxisRotatePoint(inverse, d, out);
}

// One observation of a ground point: its reprojection error in pixels, over pixel_sigma.
struct Reprojection {
  // The keyframe's K, which outlives the solve (a copy per view would be 72 bytes more of each).
  const Eigen::Matrix3d* k_matrix;
  Eigen::Vector2d observed;
  double inv_sigma;
  template <typename T>
  bool operator()(const T* pose, const T* point, T* r) const {
    T c[3];
    cam_point(pose, point, c);
    if (c[2] < T(1e-6)) {  // behind the camera: a large, smooth penalty instead of a wrapped projection
      r[0] = r[1] = T(1e3) * inv_sigma;
      return true;
    }
    const Eigen::Matrix3d& k = *k_matrix;
    const T u = (k(0, 0) * c[0] + k(0, 1) * c[1]) / c[2] + k(0, 2);
    const T v = (k(1, 1) * c[1]) / c[2] + k(1, 2);
    r[0] = (u - observed.x()) * inv_sigma;
    r[1] = (v - observed.y()) * inv_sigma;
    return true;
  }
};

struct PointHeight {
  double inv_sigma;
  template <typename T>
  bool operator()(const T* point, T* r) const {
    r[0] = point[2] * inv_sigma;
    return true;
  }
};

struct Position {
  PosePrior prior;
  template <typename T>
  bool operator()(const T* pose, T* r) const {
    int n = 0;
    if (prior.horizontal) {
      r[n++] = (pose[0] - prior.en.x()) / prior.sigma_horizontal_m;
      r[n++] = (pose[1] - prior.en.y()) / prior.sigma_horizontal_m;
    }
    if (prior.altitude) r[n++] = (pose[2] - prior.up_m) / prior.sigma_altitude_m;
    return true;
  }
};

// The rotation from the prior's camera to the pose's, about the prior camera's axes: x and y tilt
// the optical axis, z turns about it.
struct Orientation {
  double prior_q[4];  // w, x, y, z of the prior's enu_from_cam
  double inv_tilt, inv_yaw;
  template <typename T>
  bool operator()(const T* pose, T* r) const {
    T q[4], conj[4] = {T(prior_q[0]), T(-prior_q[1]), T(-prior_q[2]), T(-prior_q[3])}, delta[4], aa[3];
    ceres::AngleAxisToQuaternion(pose + 3, q);
    ceres::QuaternionProduct(conj, q, delta);
    ceres::QuaternionToAngleAxis(delta, aa);
    r[0] = aa[0] * inv_tilt;
    r[1] = aa[1] * inv_tilt;
    r[2] = aa[2] * inv_yaw;
    return true;
  }
};

// The optical axis (camera z) in ENU against straight down: its east and north components.
struct Nadir {
  double inv_sigma;
  template <typename T>
  bool operator()(const T* pose, T* r) const {
    const T z[3] = {T(0), T(0), T(1)};
    T axis[3];
    ceres::AngleAxisRotatePoint(pose + 3, z, axis);
    r[0] = axis[0] * inv_sigma;
    r[1] = axis[1] * inv_sigma;
    return true;
  }
};

void add_prior(ceres::Problem& problem, double* pose, const PosePrior& prior) {
  const int position = (prior.horizontal ? 2 : 0) + (prior.altitude ? 1 : 0);
  if (position == 2) {
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<Position, 2, 6>(new Position{prior}), nullptr,
                             pose);
  } else if (position == 3) {
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<Position, 3, 6>(new Position{prior}), nullptr,
                             pose);
  } else if (position == 1) {
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<Position, 1, 6>(new Position{prior}), nullptr,
                             pose);
  }
  if (prior.attitude) {
    const Eigen::Quaterniond q(prior.enu_from_cam);
    auto* f = new Orientation{{q.w(), q.x(), q.y(), q.z()},
                              1.0 / (prior.sigma_tilt_deg * kDegToRad),
                              1.0 / (prior.sigma_yaw_deg * kDegToRad)};
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<Orientation, 3, 6>(f), nullptr, pose);
  } else if (prior.nadir_sigma_deg > 0) {
    auto* f = new Nadir{1.0 / std::sin(prior.nadir_sigma_deg * kDegToRad)};
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<Nadir, 2, 6>(f), nullptr, pose);
  }
}

double tie_rms_px(const std::vector<MapPose>& poses, const std::vector<Eigen::Matrix3d>& k,
                  const std::vector<TiePoints>& ties, const std::vector<size_t>& use,
                  const std::vector<bool>& variable) {
  double sum = 0.0;
  int64_t n = 0;
  for (size_t t : use) {
    const TiePoints& tie = ties[t];
    if (!variable[static_cast<size_t>(tie.i)] && !variable[static_cast<size_t>(tie.j)]) continue;
    for (size_t m = 0; m < tie.points.size(); ++m) {
      if (tie.is_rejected(m)) continue;
      const Eigen::Vector3d x(tie.points[m][0], tie.points[m][1], tie.points[m][2]);
      sum += (reproject(k[static_cast<size_t>(tie.i)], poses[static_cast<size_t>(tie.i)], x) - tie.xi[m])
                 .squaredNorm();
      sum += (reproject(k[static_cast<size_t>(tie.j)], poses[static_cast<size_t>(tie.j)], x) - tie.xj[m])
                 .squaredNorm();
      n += 2;
    }
  }
  return n > 0 ? std::sqrt(sum / static_cast<double>(n)) : 0.0;
}

}  // namespace

OptionProblems PoseGraphOptions::check() const {
  return OptionProblems()
      .above("pixel_sigma", pixel_sigma, 0.0)
      .above("robust_sigmas", robust_sigmas, 0.0)
      .above("relief_sigma_m", relief_sigma_m, 0.0)
      .above("function_tolerance", function_tolerance, 0.0)
      .at_least("max_iterations", max_iterations, 1)
      .at_least("threads", threads, 1)
      .at_least("max_memory_bytes", max_memory_bytes, int64_t{0});
}

Eigen::Matrix3d MapPose::enu_from_cam() const {
  const Eigen::Vector3d aa(p[3], p[4], p[5]);
  const double angle = aa.norm();
  if (angle < 1e-15) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(angle, aa / angle).toRotationMatrix();
}

MapPose MapPose::from(const CameraPose& pose) {
  MapPose m;
  const Eigen::AngleAxisd aa(pose.enu_from_cam);
  const Eigen::Vector3d v = aa.axis() * aa.angle();
  m.p = {pose.position.x(), pose.position.y(), pose.position.z(), v.x(), v.y(), v.z()};
  return m;
}

std::array<double, 3> ground_point(const Eigen::Matrix3d& camera_matrix, const MapPose& pose,
                                   const Eigen::Vector2d& x) {
  const Eigen::Vector3d ray = pose.enu_from_cam() * (camera_matrix.inverse() * x.homogeneous());
  const Eigen::Vector3d c = pose.centre();
  if (ray.z() > -1e-9) return {c.x(), c.y(), 0.0};
  const Eigen::Vector3d g = c + ray * (-c.z() / ray.z());
  return {g.x(), g.y(), 0.0};
}

Eigen::Vector2d reproject(const Eigen::Matrix3d& camera_matrix, const MapPose& pose,
                          const Eigen::Vector3d& point) {
  const Eigen::Vector3d c = pose.enu_from_cam().transpose() * (point - pose.centre());
  return (camera_matrix * c).hnormalized();
}

std::optional<Eigen::Vector3d> rays_meet(const Eigen::Matrix3d& k_a, const MapPose& a,
                                         const Eigen::Vector2d& x_a, const Eigen::Matrix3d& k_b,
                                         const MapPose& b, const Eigen::Vector2d& x_b, double min_sin2) {
  const Eigen::Vector3d ca = a.centre(), cb = b.centre();
  const Eigen::Vector3d da = (a.enu_from_cam() * k_a.inverse() * x_a.homogeneous()).normalized();
  const Eigen::Vector3d db = (b.enu_from_cam() * k_b.inverse() * x_b.homogeneous()).normalized();
  const double ab = da.dot(db), d = 1.0 - ab * ab;
  if (!(d > min_sin2)) return std::nullopt;
  const Eigen::Vector3d w = ca - cb;
  const double ta = (ab * db.dot(w) - da.dot(w)) / d, tb = (db.dot(w) - ab * da.dot(w)) / d;
  if (!(ta > 0.0 && tb > 0.0)) return std::nullopt;
  return Eigen::Vector3d(0.5 * (ca + ta * da + cb + tb * db));
}

namespace {

// The Ceres problem of a solve, filled tie by tie: every point that `take` accepts (by its root: the
// tie and index of the point it is, itself when not carried), with its views, and its height prior.
class TieProblem {
 public:
  TieProblem(std::vector<MapPose>* poses, const std::vector<Eigen::Matrix3d>& camera_matrix,
             const std::vector<bool>& variable, std::vector<TiePoints>* ties, const std::vector<size_t>& use,
             const PoseGraphOptions& options, bool poses_constant, bool count_only = false)
      : poses_(poses),
        k_(camera_matrix),
        variable_(variable),
        ties_(ties),
        use_(use),
        o_(options),
        poses_constant_(poses_constant),
        count_only_(count_only),
        loss_(options.robust_sigmas),
        in_problem_(poses->size(), 0),
        in_use_(ties->size(), 0) {
    ceres::Problem::Options po;
    po.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    problem_ = std::make_unique<ceres::Problem>(po);
    for (size_t t : use) in_use_[t] = 1;
  }

  template <typename Take>
  void add_points(const Take& take) {
    for (size_t t : use_) {
      TiePoints& tie = (*ties_)[t];
      if (!moves(tie)) continue;
      for (size_t m = 0; m < tie.points.size(); ++m) {
        if (tie.is_rejected(m)) continue;
        if (!tie.carried(m)) {
          if (!take(static_cast<int>(t), static_cast<int>(m))) continue;
          double* x = tie.points[m].data();
          observe(tie.i, tie.xi[m], x);
          observe(tie.j, tie.xj[m], x);
          add_height(x);
          continue;
        }
        const auto [rt, rm] = tie.same_as[m];
        TiePoints& root = (*ties_)[static_cast<size_t>(rt)];
        if (root.is_rejected(static_cast<size_t>(rm)) || !take(rt, rm)) continue;
        double* x = root.points[static_cast<size_t>(rm)].data();
        observe(tie.i, tie.xi[m], x);  // its xj is the root's own view in j
        // A root outside `use` joins with its two views once.
        const bool root_added = in_use_[static_cast<size_t>(rt)] && moves(root);
        if (!root_added && roots_seen_.insert({rt, rm}).second) {
          observe(root.i, root.xi[static_cast<size_t>(rm)], x);
          observe(root.j, root.xj[static_cast<size_t>(rm)], x);
          add_height(x);
        }
      }
    }
  }

  void add_priors(const std::vector<PosePrior>& priors) {
    for (size_t k = 0; k < poses_->size(); ++k) {
      if (!variable_[k]) continue;
      touch(static_cast<int>(k));
      add_prior(*problem_, (*poses_)[k].p.data(), priors[k]);
    }
  }

  // Solves; false when there was nothing to fit.
  bool solve(int max_iterations, ceres::LinearSolverType solver, ceres::Solver::Summary* summary) {
    if (problem_->NumResidualBlocks() == 0) return false;
    ceres::Solver::Options so;
    so.linear_solver_type = solver;
    so.max_num_iterations = max_iterations;
    so.function_tolerance = o_.function_tolerance;
    so.num_threads = o_.threads;
    so.logging_type = ceres::SILENT;
    ceres::Solve(so, problem_.get(), summary);
    return true;
  }

  int64_t observations() const { return observations_; }
  int64_t heights() const { return heights_; }

 private:
  bool moves(const TiePoints& tie) const {
    return variable_[static_cast<size_t>(tie.i)] || variable_[static_cast<size_t>(tie.j)];
  }
  void touch(int k) {
    const size_t s = static_cast<size_t>(k);
    if (in_problem_[s]) return;
    in_problem_[s] = 1;
    problem_->AddParameterBlock((*poses_)[s].p.data(), 6);
    if (poses_constant_ || !variable_[s]) problem_->SetParameterBlockConstant((*poses_)[s].p.data());
  }
  void observe(int k, const Eigen::Vector2d& x, double* point) {
    ++observations_;
    if (count_only_) return;
    touch(k);
    problem_->AddResidualBlock(new ceres::AutoDiffCostFunction<Reprojection, 2, 6, 3>(
                                   new Reprojection{&k_[static_cast<size_t>(k)], x, 1.0 / o_.pixel_sigma}),
                               &loss_, (*poses_)[static_cast<size_t>(k)].p.data(), point);
  }
  void add_height(double* point) {
    ++heights_;
    if (count_only_) return;
    problem_->AddResidualBlock(
        new ceres::AutoDiffCostFunction<PointHeight, 1, 3>(new PointHeight{1.0 / o_.relief_sigma_m}), nullptr,
        point);
  }

  std::vector<MapPose>* poses_;
  const std::vector<Eigen::Matrix3d>& k_;
  const std::vector<bool>& variable_;
  std::vector<TiePoints>* ties_;
  const std::vector<size_t>& use_;
  const PoseGraphOptions& o_;
  bool poses_constant_;
  bool count_only_;  // only counts the views and heights it would add
  ceres::CauchyLoss loss_;
  std::unique_ptr<ceres::Problem> problem_;
  std::vector<char> in_problem_, in_use_;
  std::set<std::pair<int, int>> roots_seen_;
  int64_t observations_ = 0, heights_ = 0;
};

// Per tie, the stride of the points the solve over poses takes (1: all; s: every s-th, by the root
// point's index, so that a carried point goes with its root): the largest share of every tie's points
// whose views fit max_observations, at least kMinPointsPerTie per tie. 0 in *left_out: all taken.
std::vector<int> point_strides(const std::vector<TiePoints>& ties, const std::vector<size_t>& use,
                               const std::vector<bool>& variable, int64_t max_observations,
                               int64_t* left_out) {
  constexpr int64_t kMinPointsPerTie = 12;
  std::vector<int> stride(ties.size(), 1);
  *left_out = 0;
  // Per tie its points and their views (two of a point of its own, one of a carried point).
  std::vector<std::pair<int64_t, int64_t>> counts;
  int64_t total = 0;
  for (size_t t : use) {
    const TiePoints& tie = ties[t];
    if (!variable[static_cast<size_t>(tie.i)] && !variable[static_cast<size_t>(tie.j)]) continue;
    int64_t v = 0;
    for (size_t m = 0; m < tie.points.size(); ++m) v += tie.is_rejected(m) ? 0 : tie.carried(m) ? 1 : 2;
    counts.emplace_back(static_cast<int64_t>(tie.points.size()), v);
    total += v;
  }
  if (max_observations <= 0 || total <= max_observations) return stride;
  // The largest cap c on the points per tie whose share of the views fits the bound.
  auto views = [&](int64_t c) {
    int64_t sum = 0;
    for (const auto& [n, v] : counts) sum += n <= c ? v : v * c / n;
    return sum;
  };
  int64_t lo = kMinPointsPerTie, hi = kMinPointsPerTie;
  for (const auto& [n, v] : counts) hi = std::max(hi, n);
  while (lo < hi) {
    const int64_t mid = (lo + hi + 1) / 2;
    if (views(mid) <= max_observations)
      lo = mid;
    else
      hi = mid - 1;
  }
  for (size_t t = 0; t < ties.size(); ++t) {
    const int64_t n = static_cast<int64_t>(ties[t].points.size());
    stride[t] = static_cast<int>(std::max<int64_t>(1, (n + lo - 1) / lo));
  }
  *left_out = total - views(lo);
  return stride;
}

}  // namespace

PoseGraphReport solve_pose_graph(std::vector<MapPose>* poses, const std::vector<PosePrior>& priors,
                                 const std::vector<Eigen::Matrix3d>& camera_matrix,
                                 const std::vector<bool>& variable, std::vector<TiePoints>* ties,
                                 const std::vector<size_t>& use, const PoseGraphOptions& options) {
  const Stopwatch watch;
  PoseGraphReport report;
  const int64_t max_views = options.max_memory_bytes > 0 ? options.max_memory_bytes / kSolveBytesPerView : 0;
  int64_t left_out = 0;
  std::vector<int> stride = point_strides(*ties, use, variable, max_views, &left_out);
  auto taken = [&](int t, int m) { return m % stride[static_cast<size_t>(t)] == 0; };
  // The strides estimate the views taken; carried points (which go with their roots) and roots from
  // ties outside `use` make the count differ: counted, and the strides widened until it fits.
  auto count_views = [&](const auto& take) {
    TieProblem count(poses, camera_matrix, variable, ties, use, options, false, true);
    count.add_points(take);
    return count.observations();
  };
  if (left_out > 0) {
    int64_t in_solve = count_views(taken);
    for (int round = 0; in_solve > max_views && round < 4; ++round) {
      const double widen = static_cast<double>(in_solve) / static_cast<double>(max_views);
      for (int& s : stride) s = static_cast<int>(std::ceil(s * widen));
      in_solve = count_views(taken);
    }
    left_out = count_views([](int, int) { return true; }) - in_solve;
  }
  ceres::Solver::Summary summary;
  {
    TieProblem problem(poses, camera_matrix, variable, ties, use, options, false);
    problem.add_points(taken);
    problem.add_priors(priors);
    if (!problem.solve(options.max_iterations, ceres::SPARSE_SCHUR, &summary)) return report;
    report.residuals = static_cast<int>(2 * problem.observations() + problem.heights());
    report.views = problem.observations();
  }
  report.converged = summary.termination_type == ceres::CONVERGENCE;
  report.iterations = static_cast<int>(summary.iterations.size());
  // The points the bound left out, under the solved poses, in batches within the bound: each alone
  // with its views (the poses held), so the batches are independent.
  if (left_out > 0 && options.fit_left_out) {
    const int batches = static_cast<int>(std::max<int64_t>(1, (left_out + max_views - 1) / max_views));
    for (int b = 0; b < batches; ++b) {
      TieProblem problem(poses, camera_matrix, variable, ties, use, options, true);
      problem.add_points([&](int t, int m) { return !taken(t, m) && (t + m) % batches == b; });
      ceres::Solver::Summary s;
      problem.solve(options.max_iterations, ceres::SPARSE_NORMAL_CHOLESKY, &s);
      report.views_after += problem.observations();
    }
  }
  // Or, where they are not to be fitted, each put where its two rays now pass closest: a stand-in
  // for the fit, as close where the rays cross at a fair angle (a relaxation of 729 keyframes took
  // 2.4 s so, 6.2 s fitting its points; the seams as built came out alike). A point
  // whose rays are nearly parallel, or that would move a quarter of its distance from camera j
  // (a false match), keeps where it was.
  if (left_out > 0 && !options.fit_left_out) {
    for (size_t t : use) {
      TiePoints& tie = (*ties)[t];
      const auto i = static_cast<size_t>(tie.i), j = static_cast<size_t>(tie.j);
      if (!variable[i] && !variable[j]) continue;
      for (size_t m = 0; m < tie.points.size(); ++m) {
        if (tie.carried(m) || tie.is_rejected(m) || taken(static_cast<int>(t), static_cast<int>(m))) continue;
        const auto p = rays_meet(camera_matrix[i], (*poses)[i], tie.xi[m], camera_matrix[j], (*poses)[j],
                                 tie.xj[m], 1e-6);
        const Eigen::Vector3d was(tie.points[m][0], tie.points[m][1], tie.points[m][2]);
        if (p && (*p - was).norm() < 0.25 * (was - (*poses)[j].centre()).norm())
          tie.points[m] = {p->x(), p->y(), p->z()};
      }
    }
  }
  // Carried points read their shared point back.
  for (size_t t : use) {
    TiePoints& tie = (*ties)[t];
    for (size_t m = 0; m < tie.points.size(); ++m)
      if (tie.carried(m))
        tie.points[m] =
            (*ties)[static_cast<size_t>(tie.same_as[m][0])].points[static_cast<size_t>(tie.same_as[m][1])];
  }
  report.rms_px = tie_rms_px(*poses, camera_matrix, *ties, use, variable);
  report.seconds = watch.elapsed_s();
  return report;
}

}  // namespace skystitch
