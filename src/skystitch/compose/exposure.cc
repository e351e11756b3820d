#include "skystitch/compose/exposure.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Dense>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace skystitch {
namespace compose_detail {

// Per-channel gains minimising sum_ij N_ij ((g_i m_ij - g_j m_ji)^2 / sn^2 + ((1 - g_i)^2 + (1 - g_j)^2) / sg^2)
// with m_ij the mean of source i over its overlap with j (the error model of OpenCV's GainCompensator).
std::vector<cv::Vec3d> solve_gains(size_t n, const std::vector<OverlapStats>& stats, const ComposeOptions& o) {
  std::vector<cv::Vec3d> gains(n, cv::Vec3d(1, 1, 1));
  std::vector<Eigen::MatrixXd> a(3, Eigen::MatrixXd::Zero(n, n));
  std::vector<Eigen::VectorXd> b(3, Eigen::VectorXd::Zero(n));
  const double sn2 = o.gain_noise_sigma * o.gain_noise_sigma, sg2 = o.gain_prior_sigma * o.gain_prior_sigma;
  for (size_t i = 0; i < n; ++i)
    for (int c = 0; c < 3; ++c) a[c](i, i) += 1e-6, b[c](i) += 1e-6;  // isolated sources keep gain 1
  for (const OverlapStats& st : stats) {
    if (st.count < 16) continue;
    const double count = st.count;
    for (int c = 0; c < 3; ++c) {
      const double mi = st.mean_i[c], mj = st.mean_j[c];
      a[c](st.i, st.i) += count * (mi * mi / sn2 + 1 / sg2);
      a[c](st.j, st.j) += count * (mj * mj / sn2 + 1 / sg2);
      a[c](st.i, st.j) -= count * mi * mj / sn2;
      a[c](st.j, st.i) -= count * mi * mj / sn2;
      b[c](st.i) += count / sg2;
      b[c](st.j) += count / sg2;
    }
  }
  for (int c = 0; c < 3; ++c) {
    const Eigen::VectorXd g = a[c].ldlt().solve(b[c]);
    for (size_t i = 0; i < n; ++i)
      if (std::isfinite(g(i)) && g(i) > 0.2 && g(i) < 5.0) gains[i][c] = g(i);
  }
  return gains;
}

// Multiplies a BGR region by per-channel gains in place: v' = min(255, floor((v + 1/2) g_q8 / 256)),
// which is v for a gain of 1. Sixteen pixels at a time with SSE2 in 16-bit fixed point (a scalar
// table loop took longer than the warps themselves); the rest of a row one byte at a time.
void apply_gains(cv::Mat dst, const std::array<uint16_t, 3>& q8) {
  auto one = [&](uint8_t v, int c) {
    const uint32_t out = ((static_cast<uint32_t>(v) << 8 | 0x80) * q8[c]) >> 16;
    return static_cast<uint8_t>(std::min<uint32_t>(out, 255));
  };
#if defined(__SSE2__)
  // The channel pattern repeats every 3 bytes, so 48 bytes (16 pixels) use three pairs of vectors.
  __m128i mul[6];
  for (int k = 0; k < 6; ++k) {
    alignas(16) uint16_t lanes[8];
    for (int l = 0; l < 8; ++l) lanes[l] = q8[(8 * k + l) % 3];
    mul[k] = _mm_load_si128(reinterpret_cast<const __m128i*>(lanes));
  }
  const __m128i zero = _mm_setzero_si128(), half = _mm_set1_epi16(0x80);
#endif
  const int bytes = 3 * dst.cols;
  for (int y = 0; y < dst.rows; ++y) {
    uint8_t* p = dst.ptr<uint8_t>(y);
    int x = 0;
#if defined(__SSE2__)
    for (; x + 48 <= bytes; x += 48) {
      for (int j = 0; j < 3; ++j) {
        __m128i* at = reinterpret_cast<__m128i*>(p + x + 16 * j);
        const __m128i v = _mm_loadu_si128(at);
        const __m128i lo = _mm_mulhi_epu16(_mm_or_si128(_mm_unpacklo_epi8(zero, v), half), mul[2 * j]);
        const __m128i hi = _mm_mulhi_epu16(_mm_or_si128(_mm_unpackhi_epi8(zero, v), half), mul[2 * j + 1]);
        _mm_storeu_si128(at, _mm_packus_epi16(lo, hi));
      }
    }
#endif
    for (; x < bytes; ++x) p[x] = one(p[x], x % 3);
  }
}

// Gains from the canvas sampled on a grid (every kStep px): at each grid point, the nearest pixel
// of every source covering it, summed per pair. No frame is warped; thousands of points per overlap
// give its means to a fraction of a grey level.
std::vector<cv::Vec3d> sampled_gains(const Canvas& canvas, const std::vector<Placement>& ps, const ComposeOptions& o,
                                     ThreadPool* pool) {
  const int n = static_cast<int>(ps.size());
  constexpr int kStep = 16;
  const int rows = (canvas.height + kStep - 1) / kStep;
  // Per grid row, per pair (i < j): count and the sums of i and of j.
  struct Sums {
    double count = 0;
    cv::Vec3d si, sj;
  };
  const int tasks = std::min(rows, 8);
  std::vector<std::vector<Sums>> per_task(tasks, std::vector<Sums>(static_cast<size_t>(n) * n));
  parallel_for(pool, static_cast<size_t>(tasks), [&](size_t task) {
    std::vector<int> cover;
    std::vector<const uint8_t*> px(n);
    for (int r = static_cast<int>(task); r < rows; r += tasks) {
    const double y = static_cast<double>(r) * kStep + kStep / 2;
    for (int x = kStep / 2; x < canvas.width; x += kStep) {
      cover.clear();
      for (int s = 0; s < n; ++s) {
        if (!ps[s].valid || !ps[s].bbox.contains(cv::Point(x, static_cast<int>(y)))) continue;
        const Eigen::Vector3d q = ps[s].cam_from_pano * Eigen::Vector3d(x, y, 1);
        if (!(q.z() > 1e-12)) continue;
        const double iz = 1.0 / q.z();
        const int u = static_cast<int>(q.x() * iz + 0.5), v = static_cast<int>(q.y() * iz + 0.5);
        if (!(q.x() * iz > -0.5 && q.y() * iz > -0.5) || u >= ps[s].image->cols || v >= ps[s].image->rows) continue;
        px[s] = ps[s].image->ptr<uint8_t>(v) + 3 * u;
        cover.push_back(s);
      }
      for (size_t a = 0; a < cover.size(); ++a) {
        for (size_t b = a + 1; b < cover.size(); ++b) {
          Sums& sum = per_task[task][cover[a] * n + cover[b]];
          sum.count += 1;
          for (int c = 0; c < 3; ++c) sum.si[c] += px[cover[a]][c], sum.sj[c] += px[cover[b]][c];
        }
      }
    }
    }
  });
  std::vector<OverlapStats> stats;
  for (int i = 0; i < n; ++i) {
    for (int j = i + 1; j < n; ++j) {
      OverlapStats st;
      st.i = i, st.j = j;
      for (int r = 0; r < tasks; ++r) {
        const Sums& sum = per_task[r][i * n + j];
        st.count += sum.count;
        st.mean_i += sum.si;
        st.mean_j += sum.sj;
      }
      if (st.count <= 0) continue;
      st.mean_i /= st.count;
      st.mean_j /= st.count;
      // Weighted like the pixel counts of the warped-frame form (every second pixel and row).
      st.count *= kStep * kStep / 4.0;
      stats.push_back(st);
    }
  }
  return solve_gains(ps.size(), stats, o);
}

void set_placement_gains(const cv::Vec3d& g, Placement* p) {
  p->gain = cv::Vec3f(1, 1, 1);
  p->unit_gain = true;
  p->gain_q8 = {256, 256, 256};
  if (std::abs(g[0] - 1) < 2e-3 && std::abs(g[1] - 1) < 2e-3 && std::abs(g[2] - 1) < 2e-3) return;  // < 0.5 grey
  p->gain = cv::Vec3f(static_cast<float>(g[0]), static_cast<float>(g[1]), static_cast<float>(g[2]));
  p->unit_gain = false;
  for (int c = 0; c < 3; ++c) p->gain_q8[c] = static_cast<uint16_t>(std::clamp(std::lround(g[c] * 256), 0L, 65535L));
}

}  // namespace compose_detail

ExposureModel ExposureModel::estimate(const Canvas& canvas, const std::vector<ComposeSource>& sources,
                                      const ComposeOptions& options, ThreadPool* pool) {
  std::vector<compose_detail::Placement> ps(sources.size());
  for (size_t i = 0; i < sources.size(); ++i) ps[i] = compose_detail::place_source(canvas, sources[i]);
  return ExposureModel(compose_detail::sampled_gains(canvas, ps, options, pool));
}

bool ExposureModel::is_unit(size_t source) const {
  compose_detail::Placement p;
  compose_detail::set_placement_gains(gains_.at(source), &p);
  return p.unit_gain;
}

void ExposureModel::apply(size_t source, cv::Mat bgr) const {
  compose_detail::Placement p;
  compose_detail::set_placement_gains(gains_.at(source), &p);
  if (!p.unit_gain) compose_detail::apply_gains(bgr, p.gain_q8);
}

}  // namespace skystitch
