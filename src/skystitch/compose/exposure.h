// The compositor's exposure model: per-source, per-channel (B, G, R) gains that equalise the
// sources where they overlap, with the error model of OpenCV's GainCompensator:
//   sum_ij N_ij ((g_i m_ij - g_j m_ji)^2 / sn^2 + ((1 - g_i)^2 + (1 - g_j)^2) / sg^2)
// with m_ij the mean of source i over its overlap with j. Estimating it is apart from applying it
// (OpenCV's ExposureCompensator::feed() then apply()), so a fixed rig, or a live panorama between
// two refreshes, keeps one model over many frames.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include <opencv2/core.hpp>

#include "skystitch/compose/canvas.h"
#include "skystitch/compose/compositor.h"
#include "skystitch/compose/placement.h"
#include "skystitch/util/thread_pool.h"

namespace skystitch {

class ExposureModel {
 public:
  ExposureModel() = default;
  explicit ExposureModel(std::vector<cv::Vec3d> gains) : gains_(std::move(gains)) {}
  // From the sources' overlaps, sampled on a 16 px grid of the canvas: at each grid point the
  // nearest pixel of every source covering it (no frame is warped). Sources: as compose_panorama().
  static ExposureModel estimate(const Canvas& canvas, const std::vector<ComposeSource>& sources,
                                const ComposeOptions& options, ThreadPool* pool = nullptr);

  const std::vector<cv::Vec3d>& gains() const { return gains_; }
  size_t size() const { return gains_.size(); }
  // Every gain of the source within 0.2 % of 1 (under half a grey level): nothing to apply.
  bool is_unit(size_t source) const;
  // Multiplies a BGR image of `source` by its gains in place, in the renderer's fixed point.
  void apply(size_t source, cv::Mat bgr) const;

 private:
  std::vector<cv::Vec3d> gains_;
};

namespace compose_detail {

// What gain compensation needs of one pair of sources: how many samples of their overlap, and the
// mean B, G, R of each over them.
struct OverlapStats {
  int i = 0, j = 0;
  double count = 0;
  cv::Vec3d mean_i, mean_j;
};

// The gains minimising the error model above (isolated sources keep 1; gains outside (0.2, 5) too).
std::vector<cv::Vec3d> solve_gains(size_t n, const std::vector<OverlapStats>& stats, const ComposeOptions& options);
// The overlap statistics of placed sources from a 16 px grid of the canvas, and their gains.
std::vector<cv::Vec3d> sampled_gains(const Canvas& canvas, const std::vector<Placement>& placements,
                                     const ComposeOptions& options, ThreadPool* pool);
// A source's gains as the renderer applies them: unit_gain, gain and gain_q8 of its placement.
void set_placement_gains(const cv::Vec3d& gains, Placement* p);
// v' = min(255, floor((v + 1/2) g_q8 / 256)) per channel, in place: v for a gain of 1.
void apply_gains(cv::Mat bgr, const std::array<uint16_t, 3>& q8);

}  // namespace compose_detail
}  // namespace skystitch
