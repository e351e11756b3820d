#include "skystitch/compose/tiled_renderer.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Dense>
#include <opencv2/imgproc.hpp>

#include "skystitch/compose/exposure.h"
#include "skystitch/compose/seams.h"
#include "skystitch/geometry/opencv_bridge.h"
#include "skystitch/geometry/polygon.h"
#include "skystitch/util/timer.h"

namespace skystitch::compose_detail {
namespace {

// Warps source `p` into `dst` (a canvas region at `origin`), then applies its gains (unless they
// are 1). Over a tile the homography is its first-order expansion at the tile's centre to within a
// thousandth of a pixel (the error is second order in the perspective terms), and an affine warp
// costs half a perspective one; the corners check it, and a tile where it is not close enough is
// warped in perspective.
void warp_into(const Placement& p, const cv::Point& origin, cv::Mat dst, int border) {
  const cv::Mat& img = *p.image;
  const Eigen::Matrix3d cam_from_tile =
      p.cam_from_pano * (Eigen::Matrix3d() << 1, 0, origin.x, 0, 1, origin.y, 0, 0, 1).finished();
  const double cx = (dst.cols - 1) / 2.0, cy = (dst.rows - 1) / 2.0;
  const Eigen::Vector3d q = cam_from_tile * Eigen::Vector3d(cx, cy, 1);
  bool affine = q.z() > 1e-12;
  cv::Matx23d a;
  if (affine) {
    // Jacobian of (u, v) = (h0 . x, h1 . x) / (h2 . x) at the centre.
    const double u = q.x() / q.z(), v = q.y() / q.z();
    const Eigen::Matrix3d& h = cam_from_tile;
    const double j00 = (h(0, 0) - u * h(2, 0)) / q.z(), j01 = (h(0, 1) - u * h(2, 1)) / q.z();
    const double j10 = (h(1, 0) - v * h(2, 0)) / q.z(), j11 = (h(1, 1) - v * h(2, 1)) / q.z();
    a = cv::Matx23d(j00, j01, u - j00 * cx - j01 * cy, j10, j11, v - j10 * cx - j11 * cy);
    for (int c = 0; c < 4 && affine; ++c) {
      const double x = (c & 1) ? dst.cols - 1 : 0, y = (c & 2) ? dst.rows - 1 : 0;
      const Eigen::Vector3d e = cam_from_tile * Eigen::Vector3d(x, y, 1);
      affine = e.z() > 1e-12 && std::hypot(e.x() / e.z() - (a(0, 0) * x + a(0, 1) * y + a(0, 2)),
                                           e.y() / e.z() - (a(1, 0) * x + a(1, 1) * y + a(1, 2))) < 1e-3;
    }
  }
  if (affine) {
    cv::warpAffine(img, dst, a, dst.size(), cv::INTER_LINEAR | cv::WARP_INVERSE_MAP, border, cv::Scalar::all(0));
  } else {
    cv::warpPerspective(img, dst, cv_matrix(cam_from_tile), dst.size(), cv::INTER_LINEAR | cv::WARP_INVERSE_MAP, border,
                        cv::Scalar::all(0));
  }
  if (!p.unit_gain) apply_gains(dst, p.gain_q8);
}

struct TileCounts {
  std::vector<int> pixels;
  bool seam = false;
};

// One frame only (the panorama's edge): a warp, black beyond the frame's outline (convex), found
// per row as the span of pixel centres inside it.
void render_edge(const cv::Rect& rect, const Placement& p, int s, cv::Mat* pano, TileCounts* counts) {
  warp_into(p, rect.tl(), (*pano)(rect), cv::BORDER_REPLICATE);
  const Polygon outline =
      transform_polygon(p.cam_from_pano.inverse(), rectangle(0, 0, p.image->cols - 1, p.image->rows - 1));
  for (int y = rect.y; y < rect.y + rect.height; ++y) {
    double lo = std::numeric_limits<double>::infinity(), hi = -lo;
    for (size_t e = 0; e < outline.size(); ++e) {
      const Eigen::Vector2d& a = outline[e];
      const Eigen::Vector2d& b = outline[(e + 1) % outline.size()];
      if ((a.y() > y) == (b.y() > y) && a.y() != y) continue;
      if (a.y() == b.y()) {
        lo = std::min({lo, a.x(), b.x()}), hi = std::max({hi, a.x(), b.x()});
        continue;
      }
      const double x = a.x() + (y - a.y()) * (b.x() - a.x()) / (b.y() - a.y());
      lo = std::min(lo, x), hi = std::max(hi, x);
    }
    const int first = std::clamp(static_cast<int>(std::ceil(lo - 1e-9)), rect.x, rect.x + rect.width);
    const int last = std::clamp(static_cast<int>(std::floor(hi + 1e-9)) + 1, first, rect.x + rect.width);
    cv::Vec3b* row = pano->ptr<cv::Vec3b>(y);
    std::fill(row + rect.x, row + first, cv::Vec3b(0, 0, 0));
    std::fill(row + last, row + rect.x + rect.width, cv::Vec3b(0, 0, 0));
    counts->pixels[s] += last - first;
  }
}

// A seam between two frames s and t that both cover the tile clear of their borders: the weights
// are a function of the distance to their bisector, which is affine, so both are warped whole and
// cross-faded row by row.
void render_two(const cv::Rect& rect, const std::vector<Placement>& ps, int s, int t, double feather, cv::Mat* pano,
                TileCounts* counts) {
  cv::Mat ws(rect.size(), CV_8UC3), wt(rect.size(), CV_8UC3);
  warp_into(ps[s], rect.tl(), ws, cv::BORDER_REPLICATE);
  warp_into(ps[t], rect.tl(), wt, cv::BORDER_REPLICATE);
  // delta: distance beyond the bisector on s's side (nearer s), affine in the tile's pixels.
  const Eigen::Vector2d cs = ps[s].centre - Eigen::Vector2d(rect.x, rect.y);
  const Eigen::Vector2d ct = ps[t].centre - Eigen::Vector2d(rect.x, rect.y);
  const double gap = std::max(1e-9, (cs - ct).norm());
  const Eigen::Vector2d grad = (cs - ct) / gap;  // d delta / d (x, y)
  const double delta0 = (ct.squaredNorm() - cs.squaredNorm()) / (2 * gap);
  const float inv_f = static_cast<float>(1.0 / feather);
  for (int yy = 0; yy < rect.height; ++yy) {
    const uint8_t* a = ws.ptr<uint8_t>(yy);
    const uint8_t* b = wt.ptr<uint8_t>(yy);
    uint8_t* out = pano->ptr<uint8_t>(rect.y + yy) + 3 * rect.x;
    const float d0 = static_cast<float>(delta0 + grad.y() * yy), dx = static_cast<float>(grad.x());
    for (int xx = 0; xx < rect.width; ++xx) {
      const float d = d0 + dx * static_cast<float>(xx);
      // Weights 1 on the near side, 1 - |d| / feather on the far side; normalised.
      const float w_s = d >= 0 ? 1.0f : std::max(0.0f, 1.0f + d * inv_f);
      const float w_t = d <= 0 ? 1.0f : std::max(0.0f, 1.0f - d * inv_f);
      const float k = w_s / (w_s + w_t);
      counts->pixels[d >= 0 ? s : t] += 1;
      for (int c = 0; c < 3; ++c)
        out[3 * xx + c] = static_cast<uint8_t>(b[3 * xx + c] + k * (a[3 * xx + c] - b[3 * xx + c]) + 0.5f);
    }
  }
}

// The rest (junctions, frame borders): per pixel, by the blend rule over the tile's candidates.
class PixelBlender {
 public:
  PixelBlender(const cv::Rect& rect, const std::vector<Placement>& ps, const std::vector<int>& cand, double feather)
      : ps_(ps), cand_(cand), feather_(feather), nc_(static_cast<int>(cand.size())) {
    loc_.resize(nc_);
    for (int i = 0; i < nc_; ++i) {
      const Placement& p = ps[cand[i]];
      Eigen::Matrix3d m = p.cam_from_pano * (Eigen::Matrix3d() << 1, 0, rect.x, 0, 1, rect.y, 0, 0, 1).finished();
      m /= m.norm();
      for (int k = 0; k < 9; ++k) loc_[i].h[k] = static_cast<float>(m(k / 3, k % 3));
      loc_[i].wmax = static_cast<float>(p.image->cols - 1);
      loc_[i].hmax = static_cast<float>(p.image->rows - 1);
      loc_[i].cx = static_cast<float>(p.centre.x() - rect.x);
      loc_[i].cy = static_cast<float>(p.centre.y() - rect.y);
    }
    inv_gap_.assign(static_cast<size_t>(nc_) * nc_, 0.0f);
    for (int i = 0; i < nc_; ++i)
      for (int j = 0; j < nc_; ++j) {
        const double gap = (ps[cand[i]].centre - ps[cand[j]].centre).norm();
        inv_gap_[i * nc_ + j] = gap > 1e-9 ? static_cast<float>(0.5 / gap) : 0.0f;
      }
    inv_feather_ = feather > 0 ? static_cast<float>(1.0 / feather) : 0.0f;
    us_.resize(nc_), vs_.resize(nc_), borders_.resize(nc_), dist2_.resize(nc_), in_.resize(nc_);
  }

  // Tile pixel (x, y) from candidate i alone (a block it owns).
  cv::Vec3b owned(int i, float x, float y) const {
    const float* h = loc_[i].h;
    const float iz = 1.0f / (h[6] * x + h[7] * y + h[8]);
    float acc[3] = {0, 0, 0};
    add(i, std::clamp((h[0] * x + h[1] * y + h[2]) * iz, 0.0f, loc_[i].wmax),
        std::clamp((h[3] * x + h[4] * y + h[5]) * iz, 0.0f, loc_[i].hmax), 1.0f, acc);
    cv::Vec3b out;
    for (int c = 0; c < 3; ++c) out[c] = cv::saturate_cast<uint8_t>(acc[c]);
    return out;
  }

  // Tile pixel (x, y) by the blend rule; *nearest receives the candidate whose centre is nearest
  // among those covering it (-1 and black where none does).
  cv::Vec3b blended(float x, float y, int* nearest) {
    const int best = locate(x, y);
    *nearest = best;
    if (best < 0) return cv::Vec3b(0, 0, 0);
    float acc[3] = {0, 0, 0};
    float total = 0;
    for (int i = 0; i < nc_; ++i) {
      if (!in_[i]) continue;
      float weight = 1.0f;
      if (feather_ > 0) {
        if (i != best) weight = 1.0f - (dist2_[i] - dist2_[best]) * inv_gap_[best * nc_ + i] * inv_feather_;
        weight *= std::min(1.0f, borders_[i] * inv_feather_);
      } else if (i != best) {
        continue;
      }
      if (weight <= 0) continue;
      add(i, us_[i], vs_[i], weight, acc);
      total += weight;
    }
    if (total <= 0) {  // at the very edge of the nearest frame, with no other frame near
      add(best, us_[best], vs_[best], 1.0f, acc);
      total = 1;
    }
    const float inv = 1.0f / total;
    cv::Vec3b out;
    for (int c = 0; c < 3; ++c) out[c] = cv::saturate_cast<uint8_t>(acc[c] * inv);
    return out;
  }

 private:
  // Per candidate: its homography from tile pixels (small numbers, so floats keep 1e-4 px).
  struct Local {
    float h[9];
    float wmax, hmax;
    float cx, cy;  // centre, tile pixels
  };
  // Where (x, y) falls in every candidate; the nearest covering one, or -1.
  int locate(float x, float y) {
    int best = -1;
    for (int i = 0; i < nc_; ++i) {
      const float* h = loc_[i].h;
      const float z = h[6] * x + h[7] * y + h[8];
      in_[i] = 0;
      if (!(z > 1e-20f)) continue;
      const float iz = 1.0f / z;
      const float u = (h[0] * x + h[1] * y + h[2]) * iz, v = (h[3] * x + h[4] * y + h[5]) * iz;
      if (!(u >= 0 && v >= 0 && u <= loc_[i].wmax && v <= loc_[i].hmax)) continue;
      in_[i] = 1;
      us_[i] = u, vs_[i] = v;
      borders_[i] = std::min(std::min(u, v), std::min(loc_[i].wmax - u, loc_[i].hmax - v));
      const float dx = x - loc_[i].cx, dy = y - loc_[i].cy;
      dist2_[i] = dx * dx + dy * dy;
      if (best < 0 || dist2_[i] < dist2_[best]) best = i;
    }
    return best;
  }
  // Candidate i's pixel at (u, v) of its frame, times its gain and `weight`, added to acc.
  void add(int i, float u, float v, float weight, float* acc) const {
    float bgr[3];
    bilinear(*ps_[cand_[i]].image, u, v, bgr);
    const cv::Vec3f& g = ps_[cand_[i]].gain;
    for (int c = 0; c < 3; ++c) acc[c] += weight * g[c] * bgr[c];
  }

  const std::vector<Placement>& ps_;
  const std::vector<int>& cand_;
  double feather_;
  int nc_;
  std::vector<Local> loc_;
  std::vector<float> inv_gap_;
  float inv_feather_ = 0;
  std::vector<float> us_, vs_, borders_, dist2_;
  std::vector<char> in_;
};

// Per pixel, in 8 px blocks; a block one source owns is a plain warp of it.
void render_pixels(const cv::Rect& rect, const std::vector<Placement>& ps, const std::vector<int>& cand,
                   const VoronoiGeometry& geo, double feather, cv::Mat* pano, TileCounts* counts) {
  PixelBlender blender(rect, ps, cand, feather);
  constexpr int kBlock = 8;
  for (int by = rect.y; by < rect.y + rect.height; by += kBlock) {
    for (int bx = rect.x; bx < rect.x + rect.width; bx += kBlock) {
      const cv::Rect block = cv::Rect(bx, by, kBlock, kBlock) & rect;
      const int who = geo.owner_of(block, cand);
      const int owned = who < 0 ? -1 : static_cast<int>(std::find(cand.begin(), cand.end(), who) - cand.begin());
      for (int yy = block.y - rect.y; yy < block.y - rect.y + block.height; ++yy) {
        cv::Vec3b* out = pano->ptr<cv::Vec3b>(rect.y + yy) + rect.x;
        const float y = static_cast<float>(yy);
        for (int xx = block.x - rect.x; xx < block.x - rect.x + block.width; ++xx) {
          const float x = static_cast<float>(xx);
          if (owned >= 0) {
            out[xx] = blender.owned(owned, x, y);
            continue;
          }
          int nearest = -1;
          out[xx] = blender.blended(x, y, &nearest);
          if (nearest >= 0) ++counts->pixels[cand[nearest]];
        }
      }
      if (who >= 0) counts->pixels[who] += block.area();
    }
  }
}

// Renders canvas tile `rect` into *pano; `feather` is the cross-fade half-width (0: hard seams).
TileCounts render_tile(const cv::Rect& rect, const std::vector<Placement>& ps, double feather, cv::Mat* pano) {
  TileCounts counts;
  counts.pixels.assign(ps.size(), 0);
  std::vector<int> cand;
  for (size_t s = 0; s < ps.size(); ++s)
    if (ps[s].valid && (ps[s].bbox & rect).area() > 0) cand.push_back(static_cast<int>(s));
  if (cand.empty()) {
    (*pano)(rect).setTo(cv::Scalar::all(0));
    return counts;
  }
  const VoronoiGeometry geo(ps, feather);
  const int owner = geo.owner_of(rect, cand);
  if (owner >= 0) {
    warp_into(ps[owner], rect.tl(), (*pano)(rect), cv::BORDER_REPLICATE);
    counts.pixels[owner] = rect.area();
    return counts;
  }
  // A large tile that is not one source's is split in four, down to 32 px: a warp call costs some
  // microseconds whatever its size, so the owned parts are warped in as few calls as possible.
  if (rect.width > 32 || rect.height > 32) {
    const int hw = (rect.width + 1) / 2, hh = (rect.height + 1) / 2;
    for (const cv::Rect& q : {cv::Rect(rect.x, rect.y, hw, hh), cv::Rect(rect.x + hw, rect.y, rect.width - hw, hh),
                              cv::Rect(rect.x, rect.y + hh, hw, rect.height - hh),
                              cv::Rect(rect.x + hw, rect.y + hh, rect.width - hw, rect.height - hh)}) {
      if (q.area() <= 0) continue;
      const TileCounts part = render_tile(q, ps, feather, pano);
      counts.seam = counts.seam || part.seam;
      for (size_t k = 0; k < part.pixels.size(); ++k) counts.pixels[k] += part.pixels[k];
    }
    return counts;
  }
  if (cand.size() == 1) {
    render_edge(rect, ps[cand.front()], cand.front(), pano, &counts);
    return counts;
  }
  counts.seam = true;
  if (feather > 0) cand = geo.reaching(rect, cand);
  if (cand.size() == 2 && feather > 0 && geo.covers(cand[0], rect, feather) && geo.covers(cand[1], rect, feather)) {
    render_two(rect, ps, cand[0], cand[1], feather, pano, &counts);
    return counts;
  }
  render_pixels(rect, ps, cand, geo, feather, pano, &counts);
  return counts;
}

}  // namespace

ComposeReport render_tiled(const Canvas& canvas, const std::vector<ComposeSource>& sources, const ComposeOptions& o,
                           const ExposureModel* exposure, ThreadPool* pool, cv::Mat* pano) {
  ComposeReport report;
  const size_t n = sources.size();
  report.gains.assign(n, cv::Vec3d(1, 1, 1));
  report.pixels.assign(n, 0);
  std::vector<Placement> ps(n);
  {
    ScopedTimer t(&report.warp_ms);
    for (size_t i = 0; i < n; ++i) ps[i] = place_source(canvas, sources[i]);
  }
  if (exposure != nullptr || o.gain_compensation) {
    ScopedTimer t(&report.gain_ms);
    report.gains = exposure != nullptr ? exposure->gains() : sampled_gains(canvas, ps, o, pool);
    for (size_t i = 0; i < n; ++i) set_placement_gains(report.gains[i], &ps[i]);
  }
  ScopedTimer t(&report.blend_ms);
  if (pano->size() != cv::Size(canvas.width, canvas.height) || pano->type() != CV_8UC3 || !pano->isContinuous())
    pano->create(canvas.height, canvas.width, CV_8UC3);
  constexpr int kTile = 128;
  const int tiles_x = (canvas.width + kTile - 1) / kTile, tiles_y = (canvas.height + kTile - 1) / kTile;
  std::vector<TileCounts> counts(static_cast<size_t>(tiles_x) * tiles_y);
  const double feather = o.blend == BlendMode::kFeather ? o.feather_px : 0.0;
  parallel_for(pool, counts.size(), [&](size_t i) {
    const cv::Rect rect = cv::Rect(static_cast<int>(i % tiles_x) * kTile, static_cast<int>(i / tiles_x) * kTile, kTile,
                                   kTile) &
                          cv::Rect(0, 0, canvas.width, canvas.height);
    counts[i] = render_tile(rect, ps, feather, pano);
  });
  for (const TileCounts& c : counts) {
    report.seam_tiles += c.seam;
    for (size_t s = 0; s < c.pixels.size(); ++s) report.pixels[s] += c.pixels[s];
  }
  for (int p : report.pixels) report.covered_pixels += p;
  return report;
}

}  // namespace skystitch::compose_detail
