#include "skystitch/sim/noise_process.h"

#include <cmath>
#include <numbers>
#include <random>

namespace skystitch {
namespace {

// Inverse of the CDF of x = omega * tau under the second-order Gauss-Markov spectrum
// p(x) = (4/pi) / (1 + x^2)^2, whose CDF is F(x) = (2/pi) (atan x + x / (1 + x^2)).
double inverse_spectrum_cdf(double u) {
  double lo = 0.0, hi = 1.0;
  auto cdf = [](double x) { return (2.0 / std::numbers::pi) * (std::atan(x) + x / (1.0 + x * x)); };
  while (cdf(hi) < u) hi *= 2.0;
  for (int i = 0; i < 80; ++i) {
    const double mid = 0.5 * (lo + hi);
    (cdf(mid) < u ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

}  // namespace

uint64_t mix_seed(uint64_t seed, uint64_t a, uint64_t b, uint64_t c) {
  return splitmix64(splitmix64(splitmix64(splitmix64(seed) ^ a) ^ b) ^ c);
}

SmoothNoise::SmoothNoise(double sigma, double tau_s, uint64_t seed, int components)
    : sigma_(sigma), tau_s_(tau_s) {
  if (sigma <= 0.0 || components <= 0) {
    sigma_ = 0.0;
    return;
  }
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  omega_.resize(static_cast<size_t>(components));
  phase_.resize(static_cast<size_t>(components));
  for (int i = 0; i < components; ++i) {
    // Stratified draw: one frequency from each of `components` equal-probability bands.
    const double u = (i + unit(rng)) / components;
    omega_[static_cast<size_t>(i)] = inverse_spectrum_cdf(std::min(u, 1.0 - 1e-12)) / tau_s;
    phase_[static_cast<size_t>(i)] = 2.0 * std::numbers::pi * unit(rng);
  }
  // Each cosine of amplitude a has variance a^2 / 2.
  amplitude_ = sigma * std::sqrt(2.0 / components);
}

double SmoothNoise::operator()(double t_s) const {
  double sum = 0.0;
  for (size_t i = 0; i < omega_.size(); ++i) sum += std::cos(omega_[i] * t_s + phase_[i]);
  return amplitude_ * sum;
}

}  // namespace skystitch
