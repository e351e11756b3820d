// The live system end to end, as separate processes over UDP on loopback: `skystitch swarm`
// against the offline `skystitch stitch` of the same scene, the browser view in headless Chromium,
// the panorama re-stream's ST 0601 corners, a UAV node killed and restarted under a running ground
// station, and two minutes of lossy links with the ground station's memory watched.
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
#include "skystitch/util/testing.h"
#include "skystitch/util/timer.h"

namespace skystitch {
namespace {

namespace fs = std::filesystem;
using skystitch::testing::TempDir;

std::string run_capture(const std::string& command, int* exit_code = nullptr) {
  std::string out;
  FILE* pipe = popen((command + " 2>&1").c_str(), "r");
  if (!pipe) return out;
  char buffer[4096];
  size_t n;
  while ((n = fread(buffer, 1, sizeof(buffer), pipe)) > 0) out.append(buffer, n);
  const int status = pclose(pipe);
  if (exit_code) *exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return out;
}

// A child process running the skystitch binary, its output in a log file.
class Process {
 public:
  Process(const std::vector<std::string>& args, const std::string& log) : log_(log) {
    std::vector<std::string> argv = {SKYSTITCH_BINARY};
    argv.insert(argv.end(), args.begin(), args.end());
    pid_ = fork();
    if (pid_ == 0) {
      FILE* f = std::freopen(log.c_str(), "w", stdout);
      if (f) dup2(fileno(stdout), STDERR_FILENO);
      std::vector<char*> a;
      for (std::string& s : argv) a.push_back(s.data());
      a.push_back(nullptr);
      execv(a[0], a.data());
      _exit(127);
    }
  }
  ~Process() {
    if (pid_ > 0 && !done_) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
  }
  void signal(int sig) const { kill(pid_, sig); }
  // Exit status (128 + signal when killed), or -1 after `timeout_s` (the process is then killed).
  int wait(double timeout_s) {
    Stopwatch w;
    while (w.elapsed_s() < timeout_s) {
      int st = 0;
      if (waitpid(pid_, &st, WNOHANG) == pid_) {
        done_ = true;
        return WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    kill(pid_, SIGKILL);
    waitpid(pid_, nullptr, 0);
    done_ = true;
    return -1;
  }
  std::string log() const {
    std::ifstream f(log_);
    return std::string((std::istreambuf_iterator<char>(f)), {});
  }

 private:
  std::string log_;
  pid_t pid_ = -1;
  bool done_ = false;
};

// Whole lines written so far: counted, not parsed, while the station may be writing the next one.
size_t lines_written(const std::string& path) {
  std::ifstream in(path);
  return static_cast<size_t>(std::count(std::istreambuf_iterator<char>(in), {}, '\n'));
}

int port_base(int slot) { return 20000 + static_cast<int>(::getpid() % 1500) * 20 + slot * 10; }

// Whether some socket is bound to local UDP port `port` (/proc/net/udp and udp6).
bool udp_port_bound(int port) {
  char hex[8];
  std::snprintf(hex, sizeof(hex), ":%04X", port);
  for (const char* table : {"/proc/net/udp", "/proc/net/udp6"}) {
    std::ifstream in(table);
    std::string line;
    std::getline(in, line);  // header
    while (std::getline(in, line)) {
      std::istringstream fields(line);
      std::string slot, local;
      fields >> slot >> local;
      if (local.size() > 5 && local.compare(local.size() - 5, 5, hex) == 0) return true;
    }
  }
  return false;
}

// Waits up to 20 s for these UDP ports to be bound (a ground station listening): data sent before is lost.
bool listening(const std::vector<int>& ports) {
  for (Stopwatch w; w.elapsed_s() < 20.0; std::this_thread::sleep_for(std::chrono::milliseconds(20)))
    if (std::all_of(ports.begin(), ports.end(), udp_port_bound)) return true;
  return false;
}

// Forwards UDP datagrams from one loopback port to another once opened, and drops them before: a
// radio link that comes up in the middle of a stream, at a moment the test chooses.
class UdpGate {
 public:
  UdpGate(int from_port, int to_port) {
    fd_ = socket(AF_INET, SOCK_DGRAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    a.sin_port = htons(static_cast<uint16_t>(from_port));
    bound_ = fd_ >= 0 && bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof(a)) == 0;
    timeval tv{0, 50'000};
    if (bound_) setsockopt(fd_, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
    to_ = a;
    to_.sin_port = htons(static_cast<uint16_t>(to_port));
    if (bound_) thread_ = std::thread([this] { run(); });
  }
  ~UdpGate() {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
    if (fd_ >= 0) close(fd_);
  }
  bool bound() const { return bound_; }
  void open() { open_ = true; }
  int64_t dropped() const { return dropped_; }
  int64_t forwarded() const { return forwarded_; }

 private:
  void run() {
    std::vector<char> buffer(65536);
    while (!stop_) {
      const ssize_t n = recv(fd_, buffer.data(), buffer.size(), 0);
      if (n <= 0) continue;
      if (!open_) {
        ++dropped_;
        continue;
      }
      if (sendto(fd_, buffer.data(), static_cast<size_t>(n), 0, reinterpret_cast<const sockaddr*>(&to_),
                 sizeof(to_)) == n)
        ++forwarded_;
    }
  }
  int fd_ = -1;
  bool bound_ = false;
  sockaddr_in to_{};
  std::atomic<bool> stop_{false}, open_{false};
  std::atomic<int64_t> dropped_{0}, forwarded_{0};
  std::thread thread_;
};

bool have(const char* tool) { return std::system((std::string("command -v ") + tool + " > /dev/null 2>&1").c_str()) == 0; }

// Frames ffprobe decodes in a video file (-1: unreadable).
int64_t playable_frames(const std::string& path) {
  int code = 0;
  const std::string out = run_capture("ffprobe -v error -count_frames -select_streams v:0 -show_entries "
                                      "stream=nb_read_frames -of csv=p=0 '" + path + "'", &code);
  if (code != 0) return -1;
  return std::atoll(out.c_str());
}

std::string simulate(const TempDir& dir, const std::string& name, const std::string& args) {
  const std::string scene = dir.file(name);
  int code = 0;
  const std::string out = run_capture(std::string(SKYSTITCH_BINARY) + " simulate --quiet --width 320 --height 256 " +
                                      args + " --out " + scene, &code);
  EXPECT_EQ(code, 0) << out;
  return scene;
}

double relative(double a, double b) { return std::abs(a - b) / std::max(1e-12, std::abs(b)); }

// The swarm (6 node processes and a ground station) gives the offline stitch's figures. The link
// is lossless here (--crf 0), so what is compared is the live system itself: streams, capture-time
// grouping, timing. (With lossy H.264 on the link the ground station's sub-pixel stage and blending
// see re-encoded pictures, and the composited error grows: docs/STITCHING.md gives the figures.)
// Played at a tenth of real time, so that six nodes, the ground station and Chromium on two cores
// keep up with every frame set: the live skipping of sets would otherwise change the figures.
TEST(Live, SwarmMatchesTheOfflineStitchAndServesTheBrowserView) {
  if (!have("ffprobe")) GTEST_SKIP() << "ffprobe is not installed (scripts/install_deps.sh)";
  TempDir dir("live_swarm");
  const std::string scene = simulate(dir, "scene", "--rows 2 --cols 3 --seconds 2");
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
                 std::to_string(base), "--restream", restream, "--no-eval"},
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
  const std::string scene = simulate(dir, "scene", "--rows 1 --cols 3 --seconds 9");
  const int base = port_base(1);
  const std::string out = dir.file("ground");
  std::vector<std::string> ground_args = {"ground", "--scene", scene, "--out", out, "--http-port", "-1", "--quiet"};
  for (int k = 0; k < 3; ++k)
    ground_args.push_back("--stream=uav0" + std::to_string(k) + "=udp://127.0.0.1:" + std::to_string(base + k));
  // The ground station listens first. uav00 sends through a gate that opens 0.5 s into the
  // swarm's time, in the middle of its first GOP (key frames at 0 and 1 s): the join does not
  // depend on how long the station takes to start on a loaded machine.
  UdpGate gate(base + 5, base);
  ASSERT_TRUE(gate.bound()) << "UDP port " << base + 5 << " is taken";
  Process ground(ground_args, dir.file("ground.log"));
  ASSERT_TRUE(listening({base, base + 1, base + 2})) << "the ground station did not open its streams\n"
                                                            << ground.log();
  const int64_t epoch = wall_clock_us() + 1'000'000;
  auto node = [&](int k, const std::string& log) {
    return std::make_unique<Process>(
        std::vector<std::string>{"uav", scene, "--uav", "uav0" + std::to_string(k), "--out",
                                 "udp://127.0.0.1:" + std::to_string(k == 0 ? base + 5 : base + k), "--epoch-us",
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
  nodes[1] = node(1, "uav01_again.log");
  sleep_until(8.0);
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
  std::printf("[ live ] killed at +%.2f s: missing from capture time +%.2f s after its last frame (%.2f s after "
              "the kill, wall clock); %d frames written during the outage, %d with it missing; shown again %.2f s after "
              "the restart\n",
              (killed_us - epoch) / 1e6, (first_missing_t - last_before_kill_t) / 1e6,
              (first_missing_wall - killed_us) / 1e6, outage, outage_missing, (readmitted_wall - restarted_us) / 1e6);
  ASSERT_GE(last_before_kill_t, 0);
  ASSERT_GE(first_missing_t, 0) << "the killed node was never marked missing";
  EXPECT_LE(first_missing_t - last_before_kill_t, 1'000'000);
  EXPECT_LE(first_missing_wall - killed_us, 1'500'000);  // wall clock: the same, plus scheduling on a busy machine
  EXPECT_GE(outage, 10);  // the panorama went on (2.3 s: 46 frames at 20 frames/s, fewer on a loaded machine)
  EXPECT_EQ(outage_missing, outage);
  EXPECT_GE(outage_others_placed, outage * 9 / 10);
  ASSERT_GT(readmitted_wall, 0) << "the restarted node was not re-admitted";
  EXPECT_LT(readmitted_wall - restarted_us, 3'000'000);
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

// Without a recorded scene: one calibration for every UAV, and the world origin and the canvas from
// the first frames. The canvas must hold both UAVs' positions, and the pairs must stitch. At half
// speed: the canvas has a 30 m margin, and on a loaded machine the station would skip sets.
TEST(Live, AGroundStationWithoutASceneTakesItsCanvasFromTheFirstFrames) {
  TempDir dir("live_noscene");
  const std::string scene = simulate(dir, "scene", "--rows 1 --cols 2 --seconds 3");
  const int base = port_base(3);
  const std::string out = dir.file("ground");
  Process ground({"ground", "--calibration", scene + "/camera.yaml", "--out", out, "--http-port", "-1", "--quiet",
                  "--stream=a=udp://127.0.0.1:" + std::to_string(base), "--stream=b=udp://127.0.0.1:" + std::to_string(base + 1)},
                 dir.file("ground.log"));
  ASSERT_TRUE(listening({base, base + 1})) << "the ground station did not open its streams\n" << ground.log();
  const int64_t epoch = wall_clock_us() + 1'000'000;
  std::vector<std::unique_ptr<Process>> nodes;
  for (int k = 0; k < 2; ++k)
    nodes.push_back(std::make_unique<Process>(
        std::vector<std::string>{"uav", scene, "--uav", "uav0" + std::to_string(k), "--out",
                                 "udp://127.0.0.1:" + std::to_string(base + k), "--epoch-us", std::to_string(epoch),
                                 "--speed", "0.5", "--quiet"},
        dir.file("uav" + std::to_string(k) + ".log")));
  for (auto& n : nodes) ASSERT_EQ(n->wait(30), 0);
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  ground.signal(SIGTERM);
  ASSERT_EQ(ground.wait(30), 0) << ground.log();
  const auto records = skystitch::testing::read_jsonl(out + "/frames.jsonl");
  ASSERT_GE(records.size(), 30u) << ground.log();
  int both = 0, accepted = 0;
  for (const auto& r : records) {
    both += r["sources"][0]["status"] == "stitched" && r["sources"][1]["status"] == "stitched";
    for (const auto& p : r["pairs"]) accepted += p["accepted"].get<bool>();
  }
  EXPECT_GE(both, static_cast<int>(records.size()) * 8 / 10);
  EXPECT_GE(accepted, static_cast<int>(records.size()) * 8 / 10);
  // The canvas's corners hold both UAVs' first positions.
  const auto& c = records.back()["georef"]["corners"];
  double lat_min = 90, lat_max = -90, lon_min = 180, lon_max = -180;
  for (const auto& q : c) {
    lat_min = std::min(lat_min, q["lat_deg"].get<double>());
    lat_max = std::max(lat_max, q["lat_deg"].get<double>());
    lon_min = std::min(lon_min, q["lon_deg"].get<double>());
    lon_max = std::max(lon_max, q["lon_deg"].get<double>());
  }
  for (int k = 0; k < 2; ++k) {
    auto telemetry = read_telemetry_csv(scene + "/uav0" + std::to_string(k) + ".csv");
    ASSERT_TRUE(telemetry.ok() && !telemetry->empty());
    const double lat = telemetry->front().lat_deg, lon = telemetry->front().lon_deg;
    EXPECT_GT(lat, lat_min);
    EXPECT_LT(lat, lat_max);
    EXPECT_GT(lon, lon_min);
    EXPECT_LT(lon, lon_max);
  }
  std::printf("[ live ] without a scene: %zu frames, both stitched in %d, canvas %dx%d px\n", records.size(), both,
              records.back()["georef"]["width_px"].get<int>(), records.back()["georef"]["height_px"].get<int>());
}

// Two minutes of 3 % dropped and 2 % damaged transport packets on both links: the ground station
// keeps writing, counts what it drops, and its memory stays flat.
TEST(Live, FivePercentLossForTwoMinutesKeepsTheGroundStationRunningInBoundedMemory) {
  TempDir dir("live_lossy");
  const std::string scene = simulate(dir, "scene", "--rows 1 --cols 2 --seconds 4");
  const std::string out = dir.file("swarm");
  Process swarm({"swarm", scene, "--out", out, "--loop", "--duration", "120", "--drop", "0.03", "--corrupt", "0.02",
                 "--http-port", "-1", "--restream", "", "--no-eval", "--quiet", "--base-port", std::to_string(port_base(2))},
                dir.file("swarm.log"));
  ASSERT_EQ(swarm.wait(240), 0) << swarm.log();
  const auto records = skystitch::testing::read_jsonl(out + "/frames.jsonl");
  std::ifstream sf(out + "/live_summary.json");
  const nlohmann::json live = nlohmann::json::parse(sf);
  double early = 0, late = 0;
  for (const auto& r : records) {
    const double up = r["live"]["stages"]["uptime_s"].get<double>(), rss = r["live"]["stages"]["rss_mb"].get<double>();
    if (up > 20 && up <= 60) early = std::max(early, rss);
    if (up > 60) late = std::max(late, rss);
  }
  int64_t refused = 0, concealed = 0;
  double share = 0;
  for (const auto& u : live["uavs"]) {
    refused += u["refused"].get<int64_t>() + u["before_key"].get<int64_t>();
    concealed += u["concealed"].get<int64_t>();
    share += u["features_share"].get<double>() / 2;
  }
  std::printf("[ live ] 120 s at 5 %% loss: %zu frames out (%.1f frames/s), %lld frames dropped for their metadata, %lld "
              "pictures with concealed errors, %.1f %% of feature chunks arrived; memory peak 20-60 s %.1f MB, after 60 s "
              "%.1f MB\n",
              records.size(), live["fps_out"].get<double>(), static_cast<long long>(refused),
              static_cast<long long>(concealed), 100 * share, early, late);
  EXPECT_GT(records.size(), 1200u);  // half the 20 frames/s of two minutes, at least
  EXPECT_GT(concealed, 0);            // the loss did reach the ground station
  EXPECT_GT(share, 0.5);
  EXPECT_LT(share, 0.99);
  ASSERT_GT(early, 0);
  EXPECT_LT(late, early + 25.0);  // no growth beyond noise once running
}

}  // namespace
}  // namespace skystitch
