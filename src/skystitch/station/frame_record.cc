#include "skystitch/station/frame_record.h"

#include "skystitch/geometry/homography.h"

namespace skystitch {

namespace {

nlohmann::json matrix_json(const Eigen::Matrix3d& m) {
  nlohmann::json a = nlohmann::json::array();
  const Eigen::Matrix3d n = normalize_homography(m);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) a.push_back(n(r, c));
  return a;
}

nlohmann::json sources_json(const FrameAlignment& a, const GroundStation& station) {
  nlohmann::json sources = nlohmann::json::array();
  for (size_t s = 0; s < a.sources.size(); ++s) {
    const SourceResult& r = a.sources[s];
    nlohmann::json o = {{"id", station.sources()[s].id}, {"status", source_state_name(r.state)}, {"frame", r.frame}};
    o["pano_from_cam"] = r.state == SourceState::kMissing ? nlohmann::json(nullptr) : matrix_json(r.pano_from_cam);
    o["prior_pano_from_cam"] = r.prior_valid ? matrix_json(r.prior_pano_from_cam) : nlohmann::json(nullptr);
    o["features"] = r.features;
    if (r.telemetry_held) o["telemetry_held"] = true;
    if (r.features_at_ground) o["features_from"] = "ground";  // a third-party stream: computed on arrival
    if (r.telemetry.checked) {
      o["telemetry_check"] = {{"flagged", r.telemetry.flagged},
                              {"position_m", r.telemetry.position_px * station.canvas().gsd_m},
                              {"rotation_deg", r.telemetry.rotation_deg},
                              {"scale", r.telemetry.scale},
                              {"sigmas", r.telemetry.sigmas}};
    }
    if (r.state == SourceState::kExtrapolated) o["extrapolated_pano_from_cam"] = matrix_json(r.extrapolated_pano_from_cam);
    if (r.flow.from_frame >= 0) {
      o["flow"] = {{"from_frame", r.flow.from_frame},
                   {"now_from_prev", r.flow.valid ? matrix_json(r.flow.now_from_prev) : nlohmann::json(nullptr)},
                   {"inliers", r.flow.inliers}};
    }
    sources.push_back(o);
  }
  return sources;
}

nlohmann::json pairs_json(const FrameAlignment& a, const GroundStation& station) {
  nlohmann::json pairs = nlohmann::json::array();
  for (const PairResult& p : a.pairs) {
    nlohmann::json o = {{"a", station.sources()[p.a].id},
                        {"b", station.sources()[p.b].id},
                        {"inliers", p.inliers},
                        {"rms_px", p.rms_px},
                        {"accepted", p.accepted},
                        {"reason", pair_rejection_name(p.rejection)},
                        {"matches", p.matches},
                        {"predicted_overlap", p.predicted_overlap},
                        {"tilt_deg", p.tilt_deg},
                        {"refined", p.refined},
                        {"refined_points", p.refined_points},
                        {"predicted", p.predicted},
                        {"search_radius_px", p.search_radius_px},
                        {"coarse_pass", p.coarse_pass},
                        {"brute_retry", p.brute_retry},
                        {"comparisons", p.comparisons}};
    if (p.prior_residual_px >= 0) o["prior_residual_px"] = p.prior_residual_px;
    if (p.rejection == PairRejection::kContradictsTelemetry) o["telemetry_sigmas"] = p.telemetry_sigmas;
    if (p.seam_residual_px >= 0) o["seam_residual_px"] = p.seam_residual_px;
    if (p.match_residual_px >= 0) o["match_residual_px"] = p.match_residual_px;
    if (!p.refine_note.empty()) o["refine_note"] = p.refine_note;
    o["cam_b_from_cam_a"] = p.inliers > 0 || p.predicted ? matrix_json(p.b_from_a) : nlohmann::json(nullptr);
    pairs.push_back(o);
  }
  return pairs;
}

}  // namespace

std::array<Geodetic, 4> canvas_corners(const Canvas& c, const LocalEnu& enu) {
  const Eigen::Matrix3d g = c.ground_from_pano();
  const double w = c.width - 0.5, h = c.height - 0.5;
  const Eigen::Vector2d px[4] = {{-0.5, -0.5}, {w, -0.5}, {w, h}, {-0.5, h}};
  std::array<Geodetic, 4> out;
  for (int k = 0; k < 4; ++k) {
    const Eigen::Vector2d en = apply_homography(g, px[k]);
    out[k] = enu.geodetic_from_enu({en.x(), en.y(), 0.0});
  }
  return out;
}

nlohmann::json frame_record(const FrameAlignment& a, const GroundStation& station) {
  const Canvas& c = station.canvas();
  nlohmann::json j;
  j["t_us"] = a.t_us;
  nlohmann::json corners = nlohmann::json::array();
  for (const Geodetic& geo : canvas_corners(c, station.enu()))
    corners.push_back({{"lat_deg", geo.lat_deg}, {"lon_deg", geo.lon_deg}});
  // E0 / N0 / m_per_px repeat E0_m / N0_m / gsd_m under the names for tools that expect them.
  j["georef"] = {{"E0_m", c.e0_m},       {"N0_m", c.n0_m},       {"gsd_m", c.gsd_m},
                 {"E0", c.e0_m},         {"N0", c.n0_m},         {"m_per_px", c.gsd_m},
                 {"width_px", c.width},  {"height_px", c.height},
                 {"corners", corners},   {"corner_order", "top-left, top-right, bottom-right, bottom-left (outer pixel edges)"}};
  j["sources"] = sources_json(a, station);
  j["pairs"] = pairs_json(a, station);
  const TemporalOptions& to = station.options().temporal;
  j["temporal"] = {{"mode", temporal_mode_name(to.mode)}, {"fusion", fusion_method_name(to.fusion)}};
  j["align"] = {{"method", align_method_name(station.options().align.method)},
                {"rms_px", a.align_rms_px},
                {"loops_closed", a.loops_closed},
                {"scale_held", a.scale_held},
                {"match_points", a.match_points}};
  if (a.match_residual_px >= 0) j["align"]["match_residual_px"] = a.match_residual_px;
  nlohmann::json t = nlohmann::json::object();
  for (const auto& [k, v] : a.timings_ms) t[k] = v;
  j["timings_ms"] = t;
  return j;
}

}  // namespace skystitch
