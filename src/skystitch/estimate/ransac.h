// RANSAC, written once over a small estimator interface, and its batched form that runs the
// hypotheses of many problems (all pairs of a frame set) in one parallel pass, as SkyStitch's GPU
// RANSAC does.
//
// An Estimator provides:
//   using Model = ...;
//   static constexpr int kSampleSize;                         // data per minimal sample
//   int num_data() const;
//   bool fit_sample(const int* indices, Model* model) const;  // minimal solver; false when degenerate
//   double squared_error(const Model& model, int i) const;    // squared residual of datum i, px^2
//   Eigen::Vector2d location(int i) const;                    // where datum i lies (spread score)
//   bool fit_inliers(const std::vector<int>& inliers, Model* model) const;  // least squares refit
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include <Eigen/Core>

#include "skystitch/util/enum_names.h"
#include "skystitch/util/options.h"
#include "skystitch/util/thread_pool.h"

namespace skystitch {

enum class RansacScore {
  kInlierSpread,  // inliers * sigma_x * sigma_y of the inliers' locations (SkyStitch eq. 7): prefers
                  // hypotheses supported over a wide area, which constrain a homography better
  kInlierCount,   // plain inlier count
};
inline constexpr EnumName<RansacScore> kRansacScoreNames[] = {{RansacScore::kInlierSpread, "spread"},
                                                              {RansacScore::kInlierCount, "count"}};

struct RansacOptions {
  int iterations = 512;              // hypotheses per problem (fixed, as on a GPU: no early exit)
  double inlier_threshold_px = 3.0;  // residual below which a datum supports a hypothesis
  RansacScore score = RansacScore::kInlierSpread;
  int refit_rounds = 2;              // least-squares refits on the inliers, re-selecting inliers each time
  int min_inliers = 8;               // fewer: no model
  uint64_t random_seed = 1;
  int chunk = 128;                   // hypotheses per parallel task in the batched form
  OptionProblems check() const {
    return OptionProblems()
        .at_least("iterations", iterations, 1)
        .above("inlier_threshold_px", inlier_threshold_px, 0.0)
        .at_least("refit_rounds", refit_rounds, 0)
        .at_least("min_inliers", min_inliers, 4)
        .at_least("chunk", chunk, 1);
  }
};

template <typename Model>
struct RansacReport {
  bool success = false;
  int iterations = 0;      // hypotheses tried
  int inliers = 0;         // after the final refit
  double score = 0.0;      // of the best hypothesis
  double rms_px = 0.0;     // residual RMS of the inliers under the final model
  Model model{};
  std::vector<uint8_t> inlier_mask;  // one per datum
};

namespace ransac_detail {

inline uint64_t mix(uint64_t a, uint64_t b) {
  uint64_t z = a + 0x9E3779B97F4A7C15ull * (b + 1);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

template <typename E>
double score_of(const E& est, const typename E::Model& model, double threshold2, RansacScore score, int* inliers) {
  if constexpr (requires { est.tally(model, threshold2); }) {
    // The estimator's packed single pass (HomographyEstimator::tally).
    const auto t = est.tally(model, threshold2);
    *inliers = t.inliers;
    if (score == RansacScore::kInlierCount || t.inliers == 0) return t.inliers;
    const double vx = std::max(0.0, t.sxx / t.inliers - (t.sx / t.inliers) * (t.sx / t.inliers));
    const double vy = std::max(0.0, t.syy / t.inliers - (t.sy / t.inliers) * (t.sy / t.inliers));
    return t.inliers * (std::sqrt(vx) + 1.0) * (std::sqrt(vy) + 1.0);
  }
  double sx = 0, sy = 0, sxx = 0, syy = 0;
  int n = 0;
  const int total = est.num_data();
  for (int i = 0; i < total; ++i) {
    if (est.squared_error(model, i) < threshold2) {
      ++n;
      if (score == RansacScore::kInlierSpread) {
        const Eigen::Vector2d p = est.location(i);
        sx += p.x(), sy += p.y(), sxx += p.x() * p.x(), syy += p.y() * p.y();
      }
    }
  }
  *inliers = n;
  if (score == RansacScore::kInlierCount || n == 0) return n;
  const double vx = std::max(0.0, sxx / n - (sx / n) * (sx / n));
  const double vy = std::max(0.0, syy / n - (sy / n) * (sy / n));
  // +1 px keeps a tight cluster's score from collapsing to zero while still preferring spread.
  return n * (std::sqrt(vx) + 1.0) * (std::sqrt(vy) + 1.0);
}

template <typename Model>
struct Hypothesis {
  bool valid = false;
  double score = -1;
  Model model{};
};

template <typename E>
Hypothesis<typename E::Model> run_chunk(const E& est, const RansacOptions& o, uint64_t seed, int count) {
  Hypothesis<typename E::Model> best;
  const int n = est.num_data();
  if (n < E::kSampleSize) return best;
  std::mt19937_64 rng(seed);
  std::uniform_int_distribution<int> pick(0, n - 1);
  const double t2 = o.inlier_threshold_px * o.inlier_threshold_px;
  int sample[E::kSampleSize];
  for (int it = 0; it < count; ++it) {
    for (int k = 0; k < E::kSampleSize; ++k) {
      bool fresh;
      do {
        sample[k] = pick(rng);
        fresh = true;
        for (int q = 0; q < k; ++q) fresh = fresh && sample[q] != sample[k];
      } while (!fresh);
    }
    typename E::Model model;
    if (!est.fit_sample(sample, &model)) continue;
    int inliers = 0;
    const double s = score_of(est, model, t2, o.score, &inliers);
    if (s > best.score) {
      best.valid = true;
      best.score = s;
      best.model = model;
    }
  }
  return best;
}

template <typename E>
RansacReport<typename E::Model> finish(const E& est, const RansacOptions& o, const Hypothesis<typename E::Model>& best,
                                       int iterations) {
  RansacReport<typename E::Model> report;
  report.iterations = iterations;
  if (!best.valid) return report;
  report.score = best.score;
  typename E::Model model = best.model;
  const double t2 = o.inlier_threshold_px * o.inlier_threshold_px;
  const int n = est.num_data();
  std::vector<int> inliers;
  auto select = [&](const typename E::Model& m) {
    inliers.clear();
    for (int i = 0; i < n; ++i)
      if (est.squared_error(m, i) < t2) inliers.push_back(i);
  };
  select(model);
  for (int round = 0; round < o.refit_rounds && static_cast<int>(inliers.size()) >= E::kSampleSize; ++round) {
    typename E::Model refit;
    if (!est.fit_inliers(inliers, &refit)) break;
    const size_t before = inliers.size();
    std::vector<int> previous = inliers;
    select(refit);
    if (inliers.size() + 2 < before) {  // the refit lost support: keep the sampled model
      inliers = std::move(previous);
      break;
    }
    model = refit;
  }
  report.model = model;
  report.inliers = static_cast<int>(inliers.size());
  report.inlier_mask.assign(n, 0);
  double sum2 = 0;
  for (int i : inliers) {
    report.inlier_mask[i] = 1;
    sum2 += est.squared_error(model, i);
  }
  report.rms_px = inliers.empty() ? 0.0 : std::sqrt(sum2 / inliers.size());
  report.success = report.inliers >= o.min_inliers;
  return report;
}

}  // namespace ransac_detail

// One problem.
template <typename E>
RansacReport<typename E::Model> ransac(const E& estimator, const RansacOptions& o) {
  auto best = ransac_detail::run_chunk(estimator, o, ransac_detail::mix(o.random_seed, 0), o.iterations);
  return ransac_detail::finish(estimator, o, best, o.iterations);
}

// Many problems in one pass: the hypotheses of every problem, in chunks of o.chunk, are one flat
// list of tasks over the pool (nullptr: this thread). The result does not depend on the thread count.
template <typename E>
std::vector<RansacReport<typename E::Model>> ransac_batch(const std::vector<E>& problems, const RansacOptions& o,
                                                          ThreadPool* pool) {
  using Model = typename E::Model;
  const int chunks = (o.iterations + o.chunk - 1) / o.chunk;
  const size_t tasks = problems.size() * static_cast<size_t>(chunks);
  std::vector<ransac_detail::Hypothesis<Model>> partial(tasks);
  auto task = [&](size_t t) {
    const size_t p = t / chunks;
    const int c = static_cast<int>(t % chunks);
    const int count = std::min(o.chunk, o.iterations - c * o.chunk);
    partial[t] = ransac_detail::run_chunk(problems[p], o, ransac_detail::mix(ransac_detail::mix(o.random_seed, p), c),
                                          count);
  };
  if (pool != nullptr) {
    pool->parallel_for(tasks, task);
  } else {
    for (size_t t = 0; t < tasks; ++t) task(t);
  }
  std::vector<RansacReport<Model>> reports(problems.size());
  auto reduce = [&](size_t p) {
    ransac_detail::Hypothesis<Model> best;
    for (int c = 0; c < chunks; ++c) {
      const auto& h = partial[p * chunks + c];
      if (h.valid && h.score > best.score) best = h;
    }
    reports[p] = ransac_detail::finish(problems[p], o, best, o.iterations);
  };
  if (pool != nullptr) {
    pool->parallel_for(problems.size(), reduce);
  } else {
    for (size_t p = 0; p < problems.size(); ++p) reduce(p);
  }
  return reports;
}

}  // namespace skystitch
