// The live system end to end, as separate processes over UDP on loopback: `skystitch swarm`
// against the offline `skystitch stitch` of the same scene, the browser view in headless Chromium,
// the panorama re-stream's ST 0601 corners, and a UAV node killed and restarted under a running
// ground station.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "skystitch/eval/stitch_eval.h"
#include "skystitch/io/video.h"
#include "skystitch/klv/klv.h"
#include "skystitch/klv/st0601.h"
#include "skystitch/station/testing.h"
#include "skystitch/sensor/telemetry.h"
#include "skystitch/exe/live_testing.h"
#include "skystitch/util/testing.h"
#include "skystitch/util/timer.h"

namespace skystitch {
namespace {

namespace fs = std::filesystem;
using namespace skystitch::testing;

// The swarm (6 node processes and a ground station) gives the offline stitch's figures. The link
// is lossless here (--crf 0), so what is compared is the live system itself: streams, capture-time
// grouping, timing. (With lossy H.264 on the link the ground station's sub-pixel stage and blending
// see re-encoded pictures, and the composited error grows: docs/STITCHING.md gives the figures.)
// Played at a tenth of real time, so that six nodes, the ground station and Chromium on two cores
// keep up with every frame set: the live skipping of sets would otherwise change the figures.
TEST(Live, SwarmMatchesTheOfflineStitchAndServesTheBrowserView) {
  if (!have("ffprobe")) GTEST_SKIP() << "ffprobe is not installed (scripts/install_deps.sh)";
  TempDir dir("live_swarm");
  const std::string scene = simulate_cli(dir, "scene", "--rows 2 --cols 3 --seconds 2");
  int code = 0;
  const std::string off = dir.file("offline");
  const std::string stitched = run_capture(std::string(SKYSTITCH_BINARY) + " stitch --quiet " + scene + " --out " + off, &code);
  ASSERT_EQ(code, 0) << stitched;
  auto offline = evaluate_stitch(scene, off, EvalOptions{});
  ASSERT_TRUE(offline.ok()) << offline.status().message();

  const int base = port_base(0);
  const std::string out = dir.file("swarm");
  const std::string restream = "udp://127.0.0.1:" + std::to_string(base - 1);
  // The re-stream, read as a client would while the swarm runs.
  std::atomic<bool> stop{false};
  std::vector<std::array<double, 8>> corners;
  int restream_frames = 0;
  std::thread client([&] {
    VideoReaderOptions ro;
    ro.timeout_s = 3.0;
    ro.open_timeout_s = 30.0;
    ro.cancel = &stop;
    auto r = VideoReader::open(restream, ro);
    if (!r.ok()) return;
    cv::Mat img;
    std::vector<std::vector<uint8_t>> klv;
    while ((*r)->read(&img, nullptr, nullptr, &klv)) {
      ++restream_frames;
      for (const auto& unit : klv) {
        auto m = klv::decode_0601(unit);
        if (m.ok() && m->corners_deg) corners.push_back(*m->corners_deg);
      }
    }
  });
  Process swarm({"swarm", scene, "--out", out, "--crf", "0", "--speed", "0.1", "--http-port", "0", "--base-port",
                 std::to_string(base), "--restream", restream, "--no-eval", "--start-delay",
                 std::to_string(kNodeStartMarginUs / 1e6)},
                dir.file("swarm.log"));
  // The browser view, once the panorama is flowing.
  std::string dom;
  bool chromium = have("chromium");
  for (Stopwatch w; chromium && w.elapsed_s() < 60;) {
    std::ifstream f(out + "/http_url.txt");
    std::string url;
    if (!(f >> url) || lines_written(out + "/frames.jsonl") < 5) {
      std::this_thread::sleep_for(std::chrono::milliseconds(200));
      continue;
    }
    dom = run_capture("timeout 60 chromium --headless --no-sandbox --disable-gpu --disable-dev-shm-usage "
                      "--virtual-time-budget=3000 --dump-dom '" + url + "' 2>/dev/null");
    break;
  }
  const int status = swarm.wait(180);
  stop = true;
  client.join();
  ASSERT_EQ(status, 0) << swarm.log();

  const auto records = skystitch::testing::read_jsonl(out + "/frames.jsonl");
  ASSERT_FALSE(records.empty());
  if (chromium) {
    std::smatch m;
    ASSERT_TRUE(std::regex_search(dom, m, std::regex("frame (\\d+) shown, (\\d+)x(\\d+) px"))) << dom.substr(0, 2000);
    EXPECT_GE(std::stoi(m[1]), 1);
    EXPECT_EQ(std::stoi(m[2]), records[0]["georef"]["width_px"].get<int>());
    EXPECT_EQ(std::stoi(m[3]), records[0]["georef"]["height_px"].get<int>());
    // The per-UAV table: six rows, each connected.
    int rows = 0;
    const std::regex row("<td class=\"id\">uav0\\d</td><td>connected</td>");
    for (std::sregex_iterator it(dom.begin(), dom.end(), row), end; it != end; ++it) ++rows;
    EXPECT_EQ(rows, 6) << dom.substr(0, 3000);
  } else {
    std::printf("[ live ] chromium is not installed: the browser view was not checked (scripts/install_deps.sh)\n");
  }

  // Every frame of every node arrived whole.
  std::ifstream sf(out + "/live_summary.json");
  const nlohmann::json live = nlohmann::json::parse(sf);
  ASSERT_EQ(live["uavs"].size(), 6u);
  for (const auto& u : live["uavs"]) {
    EXPECT_EQ(u["frames_in"].get<int>(), 40) << u.dump();
    EXPECT_EQ(u["refused"].get<int>(), 0) << u.dump();
    EXPECT_DOUBLE_EQ(u["features_share"].get<double>(), 1.0) << u.dump();
  }
  auto swarm_eval = evaluate_stitch(scene, out, EvalOptions{});
  ASSERT_TRUE(swarm_eval.ok()) << swarm_eval.status().message();
  const EvalReport& a = *swarm_eval;
  const EvalReport& b = *offline;
  std::printf("[ live ] swarm vs offline: frames %d / %d, composited median %.4f / %.4f px, p95 %.4f / %.4f px, success "
              "%.3f / %.3f, delivery %.3f / %.3f, jitter %.4f / %.4f px; latency median %.0f ms, %.2f frames/s\n",
              a.frames, b.frames, a.composited.median, b.composited.median, a.composited.p95, b.composited.p95,
              a.success_rate, b.success_rate, a.delivery_rate, b.delivery_rate, a.jitter_px, b.jitter_px,
              live["median_latency_ms"].get<double>(), live["fps_out"].get<double>());
  EXPECT_GE(a.frames, b.frames * 9 / 10);
  EXPECT_LT(relative(a.composited.median, b.composited.median), 0.10);
  EXPECT_LT(relative(a.composited.p95, b.composited.p95), 0.10);
  EXPECT_LT(relative(a.success_rate, b.success_rate), 0.10);
  EXPECT_LT(relative(a.delivery_rate, b.delivery_rate), 0.10);
  EXPECT_LT(relative(a.jitter_px, b.jitter_px), 0.10);

  // The recording is playable and holds every output frame.
  EXPECT_EQ(playable_frames(out + "/panorama.mp4"), static_cast<int64_t>(records.size()));
  // The re-stream carried the panorama with its corners (ST 0601 tags 82-89).
  EXPECT_GE(restream_frames, static_cast<int>(records.size()) / 2);
  ASSERT_FALSE(corners.empty());
  const auto& c = records[0]["georef"]["corners"];
  for (int k = 0; k < 4; ++k) {
    EXPECT_NEAR(corners.back()[2 * k], c[k]["lat_deg"].get<double>(), 1e-6);
    EXPECT_NEAR(corners.back()[2 * k + 1], c[k]["lon_deg"].get<double>(), 1e-6);
  }
}

// Kill one node (SIGKILL) under a running ground station and start it again: the panorama goes on
// without it, it is missing within a second, re-admitted when it sends again, and the recording
// stays playable after SIGTERM. One node's link comes up in the middle of its first GOP.
TEST(Live, AKilledNodeIsMissingWithinASecondAndReadmittedWhenItReturns) {
  if (!have("ffprobe")) GTEST_SKIP() << "ffprobe is not installed (scripts/install_deps.sh)";
  TempDir dir("live_kill");
  const std::string scene = simulate_cli(dir, "scene", "--rows 1 --cols 3 --seconds 14");
  const int base = port_base(1);
  const std::string out = dir.file("ground");
  std::vector<std::string> ground_args = {"ground", "--scene", scene, "--out", out, "--http-port", "-1", "--quiet"};
  for (int k = 0; k < 3; ++k)
    ground_args.push_back("--stream=uav0" + std::to_string(k) + "=udp://127.0.0.1:" + std::to_string(base + k));
  // The ground station listens first. uav00 sends through a gate that opens 0.5 s into the
  // swarm's time, in the middle of its first GOP (key frames at 0 and 1 s): the join does not
  // depend on how long the station takes to start on a loaded machine. uav01 sends through a gate
  // that stays open: it tells when the restarted node's first datagram came.
  UdpGate gate(base + 5, base), gate1(base + 6, base + 1);
  ASSERT_TRUE(gate.bound()) << "UDP port " << base + 5 << " is taken";
  ASSERT_TRUE(gate1.bound()) << "UDP port " << base + 6 << " is taken";
  gate1.open();
  Process ground(ground_args, dir.file("ground.log"));
  ASSERT_TRUE(listening({base, base + 1, base + 2})) << "the ground station did not open its streams\n"
                                                            << ground.log();
  const int64_t epoch = wall_clock_us() + kNodeStartMarginUs;
  auto node = [&](int k, const std::string& log) {
    return std::make_unique<Process>(
        std::vector<std::string>{"uav", scene, "--uav", "uav0" + std::to_string(k), "--out",
                                 "udp://127.0.0.1:" + std::to_string(k == 0 ? base + 5 : k == 1 ? base + 6 : base + k), "--epoch-us",
                                 std::to_string(epoch), "--quiet"},
        dir.file(log));
  };
  auto sleep_until = [&](double s) {
    std::this_thread::sleep_until(std::chrono::system_clock::time_point(std::chrono::microseconds(epoch)) +
                                  std::chrono::microseconds(static_cast<int64_t>(s * 1e6)));
  };
  std::vector<std::unique_ptr<Process>> nodes;
  for (int k = 0; k < 3; ++k) nodes.push_back(node(k, "uav0" + std::to_string(k) + ".log"));
  sleep_until(0.5);
  gate.open();
  sleep_until(2.5);
  nodes[1]->signal(SIGKILL);
  const int64_t killed_us = wall_clock_us();
  nodes[1]->wait(5);
  sleep_until(5.0);
  const int64_t restarted_us = wall_clock_us();
  gate1.mark();
  nodes[1] = node(1, "uav01_again.log");
  // A restarted node on a loaded machine (a build beside the suite) took 4.6 s to send again.
  sleep_until(13.5);
  ground.signal(SIGTERM);
  ASSERT_EQ(ground.wait(30), 0) << ground.log();
  for (auto& n : nodes) n->wait(10);

  const auto records = skystitch::testing::read_jsonl(out + "/frames.jsonl");
  ASSERT_GT(records.size(), 60u) << ground.log();
  // The killed node's last frame (by capture time) and the first frame set shown without it. A
  // loaded station may lag; capture times keep that lag out of the measure.
  int64_t last_before_kill_t = -1, first_missing_t = -1, first_missing_wall = -1, readmitted_wall = -1;
  int outage = 0, outage_missing = 0, outage_others_placed = 0;
  for (const auto& r : records) {
    const int64_t wall = r["live"]["output_wall_us"].get<int64_t>();
    const std::string status = r["sources"][1]["status"];
    const bool placed = status != "missing";
    const bool own_frame = status == "stitched" || status == "predicted" || status == "prior";
    if (first_missing_t < 0 && own_frame) last_before_kill_t = r["t_us"].get<int64_t>();
    if (wall < killed_us) continue;
    if (!placed && first_missing_t < 0) {
      first_missing_t = r["t_us"].get<int64_t>();
      first_missing_wall = wall;
    }
    if (wall > killed_us + 1'200'000 && wall < restarted_us) {
      ++outage;
      outage_missing += !placed && !r["live"]["uavs"][1]["connected"].get<bool>();
      outage_others_placed += r["sources"][0]["status"] != "missing" && r["sources"][2]["status"] != "missing";
    }
    if (wall > restarted_us && placed && readmitted_wall < 0) readmitted_wall = wall;
  }
  const int64_t returned_us = gate1.first_forwarded_us();  // the restarted node's first datagram
  std::printf("[ live ] killed at +%.2f s: missing from capture time +%.2f s after its last frame (%.2f s after "
              "the kill, wall clock); %d frames written during the outage, %d with it missing; restarted, it sent "
              "again after %.2f s and was shown again %.2f s after that\n",
              (killed_us - epoch) / 1e6, (first_missing_t - last_before_kill_t) / 1e6,
              (first_missing_wall - killed_us) / 1e6, outage, outage_missing, (returned_us - restarted_us) / 1e6,
              (readmitted_wall - returned_us) / 1e6);
  ASSERT_GE(last_before_kill_t, 0);
  ASSERT_GE(first_missing_t, 0) << "the killed node was never marked missing";
  EXPECT_LE(first_missing_t - last_before_kill_t, 1'000'000);
  EXPECT_LE(first_missing_wall - killed_us, 1'500'000);  // wall clock: the same, plus scheduling on a busy machine
  EXPECT_GE(outage, 10);  // the panorama went on (2.3 s: 46 frames at 20 frames/s, fewer on a loaded machine)
  EXPECT_EQ(outage_missing, outage);
  EXPECT_GE(outage_others_placed, outage * 9 / 10);
  ASSERT_GT(returned_us, 0) << "the restarted node sent nothing";
  ASSERT_GT(readmitted_wall, 0) << "the restarted node was not re-admitted";
  // From its first datagram: the stream opened again (probed from its key frame) and its frame shown.
  EXPECT_LT(readmitted_wall - returned_us, 2'000'000);
  // Finalised on SIGTERM: playable, every frame there.
  EXPECT_EQ(playable_frames(out + "/panorama.mp4"), static_cast<int64_t>(records.size()));
  // Joined mid-GOP: what came before the first key frame was dropped and counted, not shown.
  std::ifstream sf(out + "/live_summary.json");
  const nlohmann::json live = nlohmann::json::parse(sf);
  const auto& u0 = live["uavs"][0];
  const int64_t before_key = u0["before_key"].get<int64_t>() + u0["undecodable"].get<int64_t>();
  std::printf("[ live ] uav00 joined mid-GOP: %lld datagrams held back by the gate; %lld pictures or packets "
              "before the first key frame dropped and counted\n",
              static_cast<long long>(gate.dropped()), static_cast<long long>(before_key));
  ASSERT_GT(gate.dropped(), 0) << "uav00 sent nothing before the gate opened";
  EXPECT_GT(before_key, 0) << live.dump(2);
  EXPECT_NE(ground.log().find("mid-GOP"), std::string::npos) << ground.log();
}

}  // namespace
}  // namespace skystitch
