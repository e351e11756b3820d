#include "skystitch/sim/noise_process.h"

#include <cmath>
#include <vector>

#include <gtest/gtest.h>

namespace skystitch {
namespace {

struct Stats {
  double mean = 0, std = 0;
};

Stats stats_of(const SmoothNoise& n, double duration_s, double dt_s) {
  double sum = 0, sum_sq = 0;
  int count = 0;
  for (double t = 0; t < duration_s; t += dt_s, ++count) {
    const double v = n(t);
    sum += v;
    sum_sq += v * v;
  }
  const double mean = sum / count;
  return {mean, std::sqrt(sum_sq / count - mean * mean)};
}

TEST(SmoothNoise, HasTheConfiguredStandardDeviation) {
  for (uint64_t seed : {1u, 2u, 3u}) {
    const SmoothNoise n(2.0, 1.0, seed);
    const Stats s = stats_of(n, 20000.0, 0.05);
    EXPECT_NEAR(s.std, 2.0, 0.1) << "seed " << seed;
    EXPECT_NEAR(s.mean, 0.0, 0.1);
  }
}

TEST(SmoothNoise, AutocorrelationFollowsSecondOrderGaussMarkov) {
  const double tau = 2.0;
  double acf_tau = 0, acf_3tau = 0;
  const int seeds = 8;
  for (int seed = 0; seed < seeds; ++seed) {
    const SmoothNoise n(1.0, tau, 100 + seed);
    double c0 = 0, c1 = 0, c3 = 0;
    int count = 0;
    for (double t = 0; t < 4000.0; t += 0.1, ++count) {
      const double v = n(t);
      c0 += v * v;
      c1 += v * n(t + tau);
      c3 += v * n(t + 3 * tau);
    }
    acf_tau += c1 / c0 / seeds;
    acf_3tau += c3 / c0 / seeds;
  }
  EXPECT_NEAR(acf_tau, 2.0 * std::exp(-1.0), 0.06);         // 0.736
  EXPECT_NEAR(acf_3tau, 4.0 * std::exp(-3.0), 0.06);        // 0.199
}

TEST(SmoothNoise, IsSmoothFromFrameToFrame) {
  // The change over a 50 ms frame of a 1 s process is a small part of its spread: no white jitter.
  const SmoothNoise n(3.0, 1.0, 9);
  double sum_sq = 0;
  int count = 0;
  for (double t = 0; t < 2000.0; t += 0.05, ++count) {
    const double d = n(t + 0.05) - n(t);
    sum_sq += d * d;
  }
  // For rho(dt) = (1 + dt/tau) exp(-dt/tau), var(d) = 2 sigma^2 (1 - rho(0.05)) = 0.0218 for sigma 3.
  EXPECT_LT(std::sqrt(sum_sq / count), 0.25);
}

TEST(SmoothNoise, DeterministicPerSeedAndZeroWhenOff) {
  const SmoothNoise a(1.0, 1.0, mix_seed(5, 1, 2)), b(1.0, 1.0, mix_seed(5, 1, 2)), c(1.0, 1.0, mix_seed(5, 1, 3));
  EXPECT_DOUBLE_EQ(a(12.345), b(12.345));
  EXPECT_NE(a(12.345), c(12.345));
  EXPECT_EQ(SmoothNoise(0.0, 1.0, 1)(3.0), 0.0);
  EXPECT_EQ(SmoothNoise()(3.0), 0.0);
  EXPECT_NE(mix_seed(1, 2, 3), mix_seed(1, 3, 2));
}

}  // namespace
}  // namespace skystitch
