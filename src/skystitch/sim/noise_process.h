// Smooth random processes for the simulator's disturbances (wind, wander, sensor errors).
//
// Each is a zero-mean Gaussian-like process with standard deviation sigma and the autocorrelation of a
// second-order Gauss-Markov process, rho(dt) = (1 + |dt|/tau) * exp(-|dt|/tau): correlated over about
// tau seconds and smooth (differentiable), as the attitude of an airframe or a GPS error is. It is
// realised as a sum of cosines whose frequencies are drawn from that process's spectrum (stratified),
// so it can be evaluated at any time, in any order, deterministically for a seed: UAVs with
// capture-time offsets sample the same continuous world.
#pragma once

#include <cstdint>
#include <vector>

namespace skystitch {

class SmoothNoise {
 public:
  SmoothNoise() = default;  // identically zero
  SmoothNoise(double sigma, double tau_s, uint64_t seed, int components = 64);

  double operator()(double t_s) const;
  double sigma() const { return sigma_; }
  double tau_s() const { return tau_s_; }

 private:
  double sigma_ = 0.0;
  double tau_s_ = 1.0;
  std::vector<double> omega_;  // rad/s
  std::vector<double> phase_;  // rad
  double amplitude_ = 0.0;
};

// One step of the splitmix64 generator: a well-mixed 64-bit value for each input.
inline uint64_t splitmix64(uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

// A 64-bit mix of a seed with stream numbers, so each disturbance of each UAV gets its own stream
// that does not depend on how many others exist or in which order they are created.
uint64_t mix_seed(uint64_t seed, uint64_t a, uint64_t b = 0, uint64_t c = 0);

}  // namespace skystitch
