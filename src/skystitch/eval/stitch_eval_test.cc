// The evaluation itself, on frames.jsonl files made from the truth: exact placements score zero, a
// known shift scores that shift.
#include <gtest/gtest.h>

#include <fstream>

#include <Eigen/Dense>
#include <nlohmann/json.hpp>

#include "skystitch/eval/stitch_eval.h"
#include "skystitch/sim/simulator.h"
#include "skystitch/sim/testing.h"
#include "skystitch/sim/truth.h"

namespace skystitch {
namespace {

nlohmann::json flat(const Eigen::Matrix3d& m) {
  nlohmann::json a = nlohmann::json::array();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) a.push_back(m(r, c) / m(2, 2));
  return a;
}

class EvalOnTruth : public ::testing::Test {
 protected:
  void SetUp() override {
    SimulatorOptions o = testing::one_uav_options(320, 256, false);
    o.formation.rows = 1;
    o.formation.cols = 3;
    o.formation.overlap = 0.5;
    o.seconds = 0.25;
    SimulateRunOptions run;
    run.progress = false;
    run.write_video = false;
    scene_ = (dir_.path() / "scene").string();
    out_ = (dir_.path() / "out").string();
    std::filesystem::create_directories(out_);
    ASSERT_TRUE(simulate_scene(o, scene_, run).ok());
    for (const char* id : {"uav00", "uav01", "uav02"}) {
      auto rows = read_truth_csv(scene_ + "/truth/" + id + ".csv");
      ASSERT_TRUE(rows.ok());
      truth_.push_back(*rows);
    }
  }
  // frames.jsonl with pano_from_cam = P * G (exact up to the panorama frame P), source 2 shifted by
  // `shift_px` panorama pixels east (in odd frames only when `alternate`), priors shifted by
  // `prior_px`; source 1 marked "prior" in frame `prior_frame`.
  void write(double shift_px, double prior_px, bool alternate = false, int prior_frame = -1) {
    std::ofstream f(out_ + "/frames.jsonl");
    Eigen::Matrix3d pano_from_ground;
    pano_from_ground << 50, 0, 400, 0, -50, 300, 0, 0, 1;  // 2 cm per pixel
    for (size_t k = 0; k < truth_[0].size(); ++k) {
      nlohmann::json j;
      j["t_us"] = truth_[0][k].t_us;
      j["georef"] = {{"E0_m", -8.0}, {"N0_m", 6.0}, {"gsd_m", 0.02}};
      j["sources"] = nlohmann::json::array();
      for (int s = 0; s < 3; ++s) {
        Eigen::Matrix3d shift = Eigen::Matrix3d::Identity();
        if (s == 2 && (!alternate || k % 2 == 1)) shift(0, 2) = shift_px;
        Eigen::Matrix3d prior = Eigen::Matrix3d::Identity();
        prior(0, 2) = prior_px * (s - 1);
        const Eigen::Matrix3d p = pano_from_ground * truth_[s][k].ground_from_cam;
        j["sources"].push_back({{"id", "uav0" + std::to_string(s)},
                                {"status", s == 1 && static_cast<int>(k) == prior_frame ? "prior" : "stitched"},
                                {"frame", static_cast<int64_t>(k)},
                                {"pano_from_cam", flat(shift * p)},
                                {"prior_pano_from_cam", flat(prior * p)}});
      }
      j["pairs"] = nlohmann::json::array();
      f << j.dump() << '\n';
    }
  }
  testing::TempDir dir_{"eval"};
  std::string scene_, out_;
  std::vector<std::vector<TruthSample>> truth_;
};

TEST_F(EvalOnTruth, ExactPlacementsScoreZero) {
  write(0.0, 0.0);
  auto r = evaluate_stitch(scene_, out_, EvalOptions{});
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->frames, 5);
  EXPECT_EQ(r->composited.count, 10);  // 0-1 and 1-2 overlap by half; 0-2 do not overlap
  EXPECT_LT(r->composited.max, 1e-6);
  EXPECT_EQ(r->success_rate, 1.0);
  EXPECT_EQ(r->jitter_samples, 9);  // 3 sources x the 3 frames that have a frame before and after
  EXPECT_LT(r->jitter_px, 1e-6);
  EXPECT_EQ(r->delivery_rate, 1.0);
  EXPECT_EQ(r->dropped_rate, 0.0);
}

TEST_F(EvalOnTruth, JitterAndDeliveryCountWhatTheyShould) {
  // Source 2 jumps 3 px east every other frame: its corners' second difference is 6 px in its 3
  // interior frames, the others' 0, so the RMS over the 9 samples is sqrt(3 * 36 / 9).
  write(3.0, 0.0, /*alternate=*/true, /*prior_frame=*/2);
  auto r = evaluate_stitch(scene_, out_, EvalOptions{});
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->jitter_samples, 9);
  EXPECT_NEAR(r->jitter_px, std::sqrt(12.0), 1e-6);
  // Frame 2 composited source 1 from its prior: dropped, not delivered; the rest are under 2 px.
  EXPECT_NEAR(r->dropped_rate, 0.2, 1e-12);
  EXPECT_NEAR(r->delivery_rate, 0.8, 1e-12);
}

TEST_F(EvalOnTruth, AShiftShowsUpInTheCameraPixelsOfItsPairs) {
  // 3 panorama pixels of 2 cm move source 2 by 6 cm on the ground: in camera pixels that is
  // 6 cm / (the camera's metres per pixel) at every point of its overlaps.
  write(3.0, 200.0);
  auto r = evaluate_stitch(scene_, out_, EvalOptions{});
  ASSERT_TRUE(r.ok()) << r.status().message();
  const Eigen::Matrix3d g = truth_[2][0].ground_from_cam;
  const double cam_m_per_px = (Eigen::Vector2d(g(0, 0), g(1, 0)) / g(2, 2)).norm();
  const double expected = 0.06 / cam_m_per_px;
  // Pair 1-2 carries the shift, pair 0-1 none: the median is between, the max is the shift.
  EXPECT_NEAR(r->composited.max, expected, 0.1 * expected);
  EXPECT_NEAR(r->worst_composited.median, expected, 0.1 * expected);
  EXPECT_LT(r->composited.median, expected);
  EXPECT_EQ(r->success_rate, expected < 2.0 ? 1.0 : 0.0);
  // The priors: 200 pano px (4 m) between neighbours.
  EXPECT_NEAR(r->priors.median, 4.0 / cam_m_per_px, 0.1 * 4.0 / cam_m_per_px);
  EXPECT_EQ(r->prior_success_rate, 0.0);
}

TEST_F(EvalOnTruth, BadLinesAreErrorsNamingTheLine) {
  write(0.0, 0.0);
  std::ofstream(out_ + "/frames.jsonl", std::ios::app) << "{not json\n";
  auto r = evaluate_stitch(scene_, out_, EvalOptions{});
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("frames.jsonl:6"), std::string::npos) << r.status().message();
}

}  // namespace
}  // namespace skystitch
