#include "skystitch/pipeline/live_ground.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <sstream>
#include <thread>

#include <opencv2/imgcodecs.hpp>
#include <spdlog/spdlog.h>

#include "skystitch/geometry/homography.h"
#include "skystitch/io/scene.h"
#include "skystitch/io/video.h"
#include "skystitch/klv/st0601.h"
#include "skystitch/pipeline/live_view.h"
#include "skystitch/pipeline/offline_stitch.h"
#include "skystitch/pipeline/uav_link.h"
#include "skystitch/sensor/calibration.h"
#include "skystitch/util/statistics.h"
#include "skystitch/util/timer.h"

namespace skystitch {

namespace fs = std::filesystem;

bool LiveGroundOptions::check() const {
  return !streams.empty() && streams.size() <= 250 && station.check() && canvas.check() && live_margin_m >= 0 &&
         first_frames_wait_s >= 0 && fps >= 0 && fps <= 1000 && sync_tolerance_ms >= 0 && max_wait_ms >= 0 &&
         missing_after_s > 0 && queue_frames >= 1 && stream_timeout_s > 0 && !out_dir.empty() && http_port >= -1 &&
         http_port <= 65535 && jpeg_quality >= 1 && jpeg_quality <= 100 && duration_s >= 0 && max_frames >= 0 &&
         crf >= 0 && crf <= 51 && threads >= 0;
}

Result<GroundStream> parse_ground_stream(const std::string& text, int position) {
  GroundStream g;
  const size_t eq = text.find('=');
  const size_t scheme = text.find("://");
  if (eq != std::string::npos && (scheme == std::string::npos || eq < scheme)) {
    g.id = text.substr(0, eq);
    g.url = text.substr(eq + 1);
  } else {
    char id[16];
    std::snprintf(id, sizeof(id), "uav%02d", position);
    g.id = id;
    g.url = text;
  }
  if (g.id.empty() || g.url.empty()) return Status::error("stream '" + text + "': expected ID=URL or URL");
  for (char c : g.id)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-' || c == '.'))
      return Status::error("stream '" + text + "': the id may hold letters, digits, '_', '-' and '.' only");
  return g;
}

Result<std::vector<GroundStream>> read_ground_config(const std::string& path) {
  std::ifstream in(path);
  if (!in) return Status::error(path + ": cannot read the stream list");
  std::vector<GroundStream> out;
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    const size_t hash = line.find('#');
    if (hash != std::string::npos) line.resize(hash);
    std::istringstream words(line);
    std::vector<std::string> w;
    for (std::string s; words >> s;) w.push_back(s);
    if (w.empty()) continue;
    if (w.size() > 2) return Status::error(path + ":" + std::to_string(number) + ": expected 'ID=URL' or 'ID URL'");
    auto g = parse_ground_stream(w.size() == 2 ? w[0] + "=" + w[1] : w[0], static_cast<int>(out.size()));
    if (!g.ok()) return Status::error(path + ":" + std::to_string(number) + ": " + g.status().message());
    out.push_back(*g);
  }
  if (out.empty()) return Status::error(path + ": no streams listed");
  return out;
}

namespace {

double proc_status_mb(const char* field) {
  std::ifstream in("/proc/self/status");
  std::string line;
  const std::string key = std::string(field) + ":";
  while (std::getline(in, line))
    if (line.rfind(key, 0) == 0) return std::atof(line.c_str() + key.size()) / 1024.0;  // kB
  return 0.0;
}

// A received frame waiting for its set.
struct Arrival {
  FramePacket packet;
  int64_t arrival_us = 0;       // wall clock
  uint64_t capture_wall_us = 0; // from the UAV, 0: unknown
  double features_share = 1.0;
};

// One UAV's stream: its receiver thread and what it has handed over.
struct Receiver {
  GroundStream spec;
  std::thread thread;
  std::mutex mutex;
  std::deque<Arrival> queue;
  std::deque<int64_t> recent;  // arrival times of the last second (fps in)
  LiveUavSummary counts;       // under mutex
  int64_t chunks_expected = 0, chunks_received = 0;
  int64_t last_arrival_us = 0; // under mutex; 0: never
  bool connected = false;      // under mutex: a stream is open and delivering
  std::string last_refusal;
  double link_ms = -1.0;       // under mutex: capture to arrival of the newest frame (-1: unknown)
  double features_share() const {  // under mutex
    return chunks_expected > 0 ? static_cast<double>(chunks_received) / chunks_expected : 0.0;
  }
};

// The per-UAV counters, as frames.jsonl's live.uavs[] and live_summary.json's uavs[] give them.
nlohmann::json counts_json(const LiveUavSummary& u) {
  return {{"id", u.id},
          {"frames_in", u.frames_in},
          {"used", u.used},
          {"refused", u.refused},
          {"before_key", u.before_key},
          {"undecodable", u.undecodable},
          {"concealed", u.concealed},
          {"late", u.late},
          {"queue_dropped", u.queue_dropped},
          {"reconnects", u.reconnects},
          {"missing_events", u.missing_events},
          {"features_share", u.features_share}};
}

std::string udp_url(const std::string& url) {
  if (url.rfind("udp://", 0) != 0) return url;
  std::string u = url;
  auto add = [&](const char* key, const char* value) {
    if (u.find(std::string(key) + "=") != std::string::npos) return;
    u += (u.find('?') == std::string::npos ? "?" : "&") + std::string(key) + "=" + value;
  };
  add("overrun_nonfatal", "1");   // a full receive buffer drops data, it does not end the stream
  add("buffer_size", "4194304");  // socket buffer, as far as the kernel allows
  return u;
}

void receive(Receiver* r, const LiveGroundOptions& o, double ground_alt_m, std::condition_variable* wake,
             const std::atomic<bool>* stop) {
  bool logged_wait = false;
  while (!stop->load()) {
    VideoReaderOptions ro;
    ro.timeout_s = o.stream_timeout_s;
    ro.open_timeout_s = std::max(5.0, o.stream_timeout_s);
    ro.cancel = stop;
    auto reader = VideoReader::open(udp_url(r->spec.url), ro);
    if (!reader.ok()) {
      if (stop->load()) break;
      if (!logged_wait) spdlog::info("{}: waiting for {} ({})", r->spec.id, r->spec.url, reader.status().message());
      logged_wait = true;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
      continue;
    }
    logged_wait = false;
    cv::Mat image;  // released into each frame's packet, so every read decodes into a fresh buffer
    bool damaged = false;
    std::vector<std::vector<uint8_t>> units;
    int refused_run = 0;
    bool any = false;
    int64_t undecodable_seen = 0;
    auto count_undecodable = [&] {
      // Refused packets, and packets that gave no picture (one frame per packet on a live link).
      const int64_t now_corrupt =
          std::max((*reader)->corrupt_packets(), (*reader)->video_packets() - (*reader)->frames_read());
      if (now_corrupt == undecodable_seen) return;
      std::lock_guard<std::mutex> lock(r->mutex);
      if (r->counts.undecodable == 0)
        spdlog::warn("{}: video data the decoder cannot use (a stream joined mid-GOP, or damaged): dropped and counted",
                     r->spec.id);
      r->counts.undecodable += now_corrupt - undecodable_seen;
      undecodable_seen = now_corrupt;
    };
    while (!stop->load() && (*reader)->read(&image, nullptr, &damaged, &units)) {
      count_undecodable();
      if (!(*reader)->seen_key_frame()) {
        std::lock_guard<std::mutex> lock(r->mutex);
        if (r->counts.before_key++ == 0)
          spdlog::info("{}: the stream started mid-GOP: pictures before its first key frame are dropped and counted",
                       r->spec.id);
        continue;
      }
      LinkReport report;
      auto packet = packet_from_link(image, units, ground_alt_m, &report);
      if (!packet.ok()) {
        std::lock_guard<std::mutex> lock(r->mutex);
        ++r->counts.refused;
        if (r->counts.refused == 1 || r->last_refusal != packet.status().message())
          spdlog::debug("{}: frame dropped: {}", r->spec.id, packet.status().message());
        if (r->counts.refused == 1)
          spdlog::warn("{}: a frame's metadata was missing or damaged ({}); such frames are dropped and counted",
                       r->spec.id, packet.status().message());
        r->last_refusal = packet.status().message();
        // A stream restarted within the timeout (a rebooted node) restarts its timestamps, which the
        // open demultiplexer cannot pair with their metadata: start over on a fresh open.
        if (++refused_run > 40) break;
        continue;
      }
      refused_run = 0;
      Arrival a;
      a.arrival_us = wall_clock_us();
      a.capture_wall_us = report.wall_us;
      const double link_ms = report.wall_us > 0 ? (a.arrival_us - static_cast<int64_t>(report.wall_us)) / 1000.0 : -1.0;
      a.features_share = report.chunks_expected > 0 ? static_cast<double>(report.chunks_received) / report.chunks_expected
                                                    : 0.0;
      a.packet = std::move(*packet);
      image.release();  // the packet holds the only reference: the next read allocates anew
      {
        std::lock_guard<std::mutex> lock(r->mutex);
        if (!r->connected) {
          spdlog::info("{}: receiving {} ({}x{}){}", r->spec.id, r->spec.url, a.packet.image.cols,
                       a.packet.image.rows,
                       r->counts.reconnects > 0 || r->counts.frames_in > 0 ? " again: re-admitted" : "");
        }
        r->connected = true;
        any = true;
        ++r->counts.frames_in;
        if (damaged) ++r->counts.concealed;
        if (report.chunks_expected > 0) {
          r->chunks_expected += report.chunks_expected;
          r->chunks_received += report.chunks_received;
        }
        r->last_arrival_us = a.arrival_us;
        if (link_ms >= 0) r->link_ms = link_ms;
        r->recent.push_back(a.arrival_us);
        while (!r->recent.empty() && r->recent.front() < a.arrival_us - 1'000'000) r->recent.pop_front();
        r->queue.push_back(std::move(a));
        while (static_cast<int>(r->queue.size()) > o.queue_frames) {
          r->queue.pop_front();
          if (r->counts.queue_dropped++ == 0)
            spdlog::warn("{}: the pipeline is behind: its queue of {} frames is full, the oldest are dropped and "
                         "counted",
                         r->spec.id, o.queue_frames);
        }
      }
      wake->notify_one();
    }
    std::lock_guard<std::mutex> lock(r->mutex);
    if (r->connected && !stop->load())
      spdlog::warn("{}: no data from {} for {:.1f} s: reopening the stream", r->spec.id, r->spec.url, o.stream_timeout_s);
    r->connected = false;
    if (any) ++r->counts.reconnects;
  }
}

// One capture instant's frames, as they arrive.
struct Bucket {
  std::vector<std::optional<Arrival>> frames;
  int64_t first_arrival_us = 0;
};

}  // namespace

double resident_mb() { return proc_status_mb("VmRSS"); }
double peak_resident_mb() { return proc_status_mb("VmHWM"); }

Result<LiveGroundSummary> run_ground(const LiveGroundOptions& o) {
  if (!o.check()) return Status::error("ground: invalid options");
  {
    std::set<std::string> ids, urls;
    for (const GroundStream& g : o.streams) {
      if (!ids.insert(g.id).second) return Status::error("ground: UAV id '" + g.id + "' is given twice");
      if (!urls.insert(g.url).second) return Status::error("ground: stream " + g.url + " is given twice");
    }
  }
  const size_t n = o.streams.size();
  std::vector<SourceSetup> setups(n);
  Geodetic reference;
  double fps = o.fps;
  std::optional<Canvas> canvas;
  if (!o.scene_dir.empty()) {
    auto scene = read_scene(o.scene_dir);
    if (!scene.ok()) return scene.status();
    reference = scene->reference;
    if (fps <= 0) fps = scene->fps;
    std::vector<std::vector<TelemetrySample>> rows(n);
    for (size_t s = 0; s < n; ++s) {
      const SceneUav* u = nullptr;
      for (const SceneUav& su : scene->uavs)
        if (su.id == o.streams[s].id) u = &su;
      if (u == nullptr) return Status::error(o.scene_dir + "/scene.json: no UAV '" + o.streams[s].id + "' (stream " + o.streams[s].url + ")");
      auto cal = read_calibration(SceneInfo::resolve(o.scene_dir, u->calibration));
      if (!cal.ok()) return cal.status();
      setups[s] = {u->id, *cal};
      auto tel = read_telemetry_csv(SceneInfo::resolve(o.scene_dir, u->telemetry));
      if (!tel.ok()) return tel.status();
      rows[s] = std::move(*tel);
    }
    auto c = telemetry_canvas(LocalEnu(reference), setups, rows, o.canvas);
    if (!c.ok()) return Status::error(o.scene_dir + ": " + c.status().message());
    canvas = *c;
  } else {
    if (o.calibration_path.empty())
      return Status::error("ground: give --scene (a recorded scene's calibrations and canvas) or --calibration");
    auto cal = read_calibration(o.calibration_path);
    if (!cal.ok()) return cal.status();
    for (size_t s = 0; s < n; ++s) setups[s] = {o.streams[s].id, *cal};
  }
  if (fps <= 0) fps = 20.0;

  std::error_code ec;
  fs::create_directories(o.out_dir, ec);
  if (ec) return Status::error(o.out_dir + ": cannot create the output directory: " + ec.message());

  // Receivers first: frames queue while the rest is set up.
  std::atomic<bool> stop{false};
  std::condition_variable wake;
  std::mutex wake_mutex;
  std::vector<std::unique_ptr<Receiver>> receivers;
  const double ground_alt = o.scene_dir.empty() ? o.ground_alt_m : reference.alt_m;
  for (const GroundStream& g : o.streams) {
    receivers.push_back(std::make_unique<Receiver>());
    receivers.back()->spec = g;
    receivers.back()->counts.id = g.id;
  }
  for (auto& r : receivers) r->thread = std::thread(receive, r.get(), std::cref(o), ground_alt, &wake, &stop);
  struct Joiner {
    std::atomic<bool>* stop;
    std::vector<std::unique_ptr<Receiver>>* receivers;
    ~Joiner() {
      stop->store(true);
      for (auto& r : *receivers)
        if (r->thread.joinable()) r->thread.join();
    }
  } joiner{&stop, &receivers};
  auto cancelled = [&] { return o.cancel != nullptr && o.cancel->load(); };

  std::unique_ptr<LiveView> view;
  if (o.http_port >= 0) {
    auto v = LiveView::start(o.http_bind, o.http_port);
    if (!v.ok()) return v.status();
    view = std::move(*v);
    spdlog::info("browser view: {}", view->url());
    std::ofstream(fs::path(o.out_dir) / "http_url.txt") << view->url() << '\n';
  }

  // Without a scene: the world origin and the canvas from the first frames.
  if (!canvas) {
    spdlog::info("waiting up to {:.0f} s for every UAV's first frame to place the canvas", o.first_frames_wait_s);
    const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(o.first_frames_wait_s);
    std::vector<std::vector<TelemetrySample>> rows(n);
    while (!cancelled()) {
      size_t have = 0;
      for (size_t s = 0; s < n; ++s) {
        std::lock_guard<std::mutex> lock(receivers[s]->mutex);
        if (rows[s].empty() && !receivers[s]->queue.empty()) rows[s].push_back(receivers[s]->queue.back().packet.telemetry);
        have += !rows[s].empty();
      }
      if (have == n || (have > 0 && std::chrono::steady_clock::now() > until)) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    if (cancelled()) {
      LiveGroundSummary none;
      none.cancelled = true;
      return none;
    }
    for (const auto& r : rows)
      if (!r.empty()) {
        reference = {r[0].lat_deg, r[0].lon_deg, o.ground_alt_m};
        break;
      }
    CanvasOptions co = o.canvas;
    co.margin_m = std::max(co.margin_m, o.live_margin_m);
    auto c = telemetry_canvas(LocalEnu(reference), setups, rows, co);
    if (!c.ok()) return Status::error("ground: cannot place the canvas from the first frames: " + c.status().message());
    canvas = *c;
  }
  const LocalEnu enu(reference);

  VideoWriterOptions vo;
  vo.fps = std::max(1, static_cast<int>(std::lround(fps)));
  vo.gop = vo.fps;
  vo.crf = o.crf;
  vo.preset = o.preset;
  vo.threads = 0;
  vo.fragmented = true;
  const std::string video_path = (fs::path(o.out_dir) / "panorama.mp4").string();
  auto recording = VideoWriter::open(video_path, canvas->width, canvas->height, vo);
  if (!recording.ok()) return recording.status();
  std::unique_ptr<VideoWriter> restream;
  if (!o.restream.empty()) {
    VideoWriterOptions ro = vo;
    ro.fragmented = false;
    ro.klv_stream = true;
    ro.zero_latency = true;
    auto w = VideoWriter::open(o.restream, canvas->width, canvas->height, ro);
    if (!w.ok()) return w.status();
    restream = std::move(*w);
    spdlog::info("re-streaming the panorama to {} (MPEG-TS, ST 0601 corners in its KLV)", o.restream);
  }
  const std::string jsonl_path = (fs::path(o.out_dir) / "frames.jsonl").string();
  std::ofstream jsonl(jsonl_path, std::ios::trunc);
  if (!jsonl) return Status::error(jsonl_path + ": cannot write");

  ThreadPool pool(o.threads > 0 ? static_cast<size_t>(o.threads) : 0);
  const GroundStation station(setups, reference, *canvas, o.station, &pool);
  TemporalState temporal;
  const TemporalMode mode = o.station.temporal.mode;
  spdlog::info("ground station: {} UAVs onto a {}x{} canvas at {:.2f} cm/px, {:.0f} frames/s; recording {}", n,
               canvas->width, canvas->height, canvas->gsd_m * 100, fps, video_path);

  // The panorama's corners (ST 0601 tags 82-89, clockwise from the top left) for the re-stream.
  std::array<double, 8> corners{};
  {
    const Eigen::Matrix3d g = canvas->ground_from_pano();
    const double w = canvas->width - 0.5, h = canvas->height - 0.5;
    const Eigen::Vector2d px[4] = {{-0.5, -0.5}, {w, -0.5}, {w, h}, {-0.5, h}};
    for (int k = 0; k < 4; ++k) {
      const Eigen::Vector2d en = apply_homography(g, px[k]);
      const Geodetic geo = enu.geodetic_from_enu({en.x(), en.y(), 0.0});
      corners[2 * k] = geo.lat_deg;
      corners[2 * k + 1] = geo.lon_deg;
    }
  }

  const int64_t period_us = static_cast<int64_t>(std::llround(1e6 / fps));
  const int64_t tolerance_us =
      o.sync_tolerance_ms > 0 ? static_cast<int64_t>(o.sync_tolerance_ms * 1000) : period_us / 2;
  const int64_t missing_us = static_cast<int64_t>(o.missing_after_s * 1e6);
  const int64_t wait_us = static_cast<int64_t>(o.max_wait_ms * 1000);
  std::optional<int64_t> t0;  // capture time of tick 0
  std::optional<int64_t> first_arrival_us;
  int64_t last_tick = INT64_MIN;
  std::map<int64_t, Bucket> buckets;
  std::vector<int64_t> newest_tick(n, INT64_MIN);  // per source, the newest tick it delivered
  std::vector<std::optional<FramePacket>> last_used(n);
  std::vector<int64_t> last_used_us(n, 0);
  std::vector<char> was_missing(n, 1), ever_seen(n, 0);
  std::vector<double> latencies;
  LiveGroundSummary summary;
  Stopwatch watch;
  std::optional<Stopwatch> since_first;
  double last_output_s = 0.0;
  std::set<std::string> logged;
  int64_t set_index = 0;
  int64_t last_progress_us = 0;
  std::deque<double> out_times;  // wall seconds of the recent outputs (fps out)

  while (true) {
    if (cancelled()) {
      summary.cancelled = true;
      break;
    }
    if (o.duration_s > 0 && watch.elapsed_s() >= o.duration_s) break;
    if (o.max_frames > 0 && summary.frames_out >= o.max_frames) break;
    {
      std::unique_lock<std::mutex> lock(wake_mutex);
      wake.wait_for(lock, std::chrono::milliseconds(10));
    }
    const int64_t now = wall_clock_us();
    // Collect what arrived.
    for (size_t s = 0; s < n; ++s) {
      std::deque<Arrival> got;
      {
        std::lock_guard<std::mutex> lock(receivers[s]->mutex);
        got.swap(receivers[s]->queue);
      }
      for (Arrival& a : got) {
        if (!t0) t0 = a.packet.t_us;
        const double rel = static_cast<double>(a.packet.t_us - *t0) / period_us;
        const int64_t tick = static_cast<int64_t>(std::llround(rel));
        if (tick <= last_tick || std::llabs(a.packet.t_us - (*t0 + tick * period_us)) > tolerance_us) {
          std::lock_guard<std::mutex> lock(receivers[s]->mutex);
          if (receivers[s]->counts.late++ == 0)
            spdlog::info("{}: frame {} (t={} us) arrived after its frame set went out, or off the {} ms grid: dropped "
                         "and counted (logged once)",
                         o.streams[s].id, a.packet.frame, a.packet.t_us, period_us / 1000);
          continue;
        }
        Bucket& b = buckets[tick];
        if (b.frames.empty()) {
          b.frames.resize(n);
          b.first_arrival_us = a.arrival_us;
        }
        newest_tick[s] = std::max(newest_tick[s], tick);
        b.frames[s] = std::move(a);
      }
    }
    // Bounded: at most two seconds of sets wait.
    while (!buckets.empty() && static_cast<int64_t>(buckets.size()) > 2 * static_cast<int64_t>(fps) + 2) {
      buckets.erase(buckets.begin());
      ++summary.sets_skipped;
    }
    // Who is sending: a frame within missing_after_s.
    std::vector<char> live(n, 0);
    for (size_t s = 0; s < n; ++s) {
      std::lock_guard<std::mutex> lock(receivers[s]->mutex);
      live[s] = receivers[s]->last_arrival_us > 0 && now - receivers[s]->last_arrival_us <= missing_us;
      if (!live[s] && ever_seen[s] && !was_missing[s]) {
        spdlog::warn("{}: no frame for {:.1f} s: marked missing; the panorama goes on without it", o.streams[s].id,
                     o.missing_after_s);
        ++receivers[s]->counts.missing_events;
      }
      if (live[s]) ever_seen[s] = 1;
      was_missing[s] = !live[s];
    }
    // The newest ready set. Waited for: the UAVs that are sending, and at the start (the first
    // missing_after_s after the first frame) those not heard from yet, whose streams may still be opening.
    if (!first_arrival_us && !buckets.empty()) first_arrival_us = buckets.begin()->second.first_arrival_us;
    const bool starting = first_arrival_us && now - *first_arrival_us < missing_us;
    std::optional<int64_t> ready;
    for (auto& [tick, b] : buckets) {
      bool complete = true;
      for (size_t s = 0; s < n; ++s)
        if ((live[s] || (starting && !ever_seen[s])) && !b.frames[s] && newest_tick[s] <= tick) complete = false;
      if (complete || now - b.first_arrival_us >= wait_us) ready = tick;
    }
    if (!ready) continue;
    Bucket bucket = std::move(buckets[*ready]);
    for (auto it = buckets.begin(); it != buckets.end() && it->first <= *ready;) {
      if (it->first < *ready) ++summary.sets_skipped;
      it = buckets.erase(it);
    }
    last_tick = *ready;

    // The frame set.
    FrameSet set;
    set.t_us = *t0 + *ready * period_us;
    set.index = set_index++;
    set.packets.assign(n, nullptr);
    set.held.assign(n, nullptr);
    std::vector<FramePacket> current(n);
    std::vector<uint64_t> capture_wall(n, 0);
    for (size_t s = 0; s < n; ++s) {
      if (bucket.frames[s]) {
        current[s] = std::move(bucket.frames[s]->packet);
        capture_wall[s] = bucket.frames[s]->capture_wall_us;
        set.packets[s] = &current[s];
      } else if (last_used[s] && live[s]) {
        set.held[s] = &*last_used[s];  // shown extrapolated from its last frame
      }
    }
    FrameAlignment alignment;
    const cv::Mat pano = stitch_frame_set(station, set, mode == TemporalMode::kStitching ? nullptr : &temporal, &logged,
                                          &alignment);
    double encode_ms = 0;
    {
      ScopedTimer timer(&encode_ms);
      if (Status st = (*recording)->write(pano); !st) return st;
      if (restream) {
        klv::Uas0601 m;
        m.precision_time_us = static_cast<uint64_t>(std::max<int64_t>(0, set.t_us));
        m.mission_id = "skystitch panorama";
        m.corners_deg = corners;
        m.version = 17;
        if (Status st = restream->write(pano, klv::encode_0601(m)); !st && logged.insert("restream").second)
          spdlog::warn("re-stream: {} (the recording goes on)", st.message());
      }
    }
    alignment.timings_ms["encode"] = encode_ms;
    double jpeg_ms = 0;
    if (view) {
      ScopedTimer timer(&jpeg_ms);
      std::vector<uint8_t> jpeg;
      cv::imencode(".jpg", pano, jpeg, {cv::IMWRITE_JPEG_QUALITY, o.jpeg_quality});
      view->publish_frame(std::move(jpeg));
    }
    alignment.timings_ms["jpeg"] = jpeg_ms;
    const int64_t out_us = wall_clock_us();
    if (!since_first) since_first.emplace();
    last_output_s = since_first->elapsed_s();
    ++summary.frames_out;
    out_times.push_back(out_us * 1e-6);
    // fps out over the last two seconds, and at least the last 5 frames (a slow playback's frames
    // are seconds apart).
    while (out_times.size() > 5 && out_times.front() < out_us * 1e-6 - 2.0) out_times.pop_front();

    // Live statistics: per UAV and per stage.
    nlohmann::json record = frame_record(alignment, station, enu);
    nlohmann::json uavs = nlohmann::json::array();
    std::vector<double> frame_latencies;
    int64_t queued = 0;
    for (size_t s = 0; s < n; ++s) {
      Receiver& r = *receivers[s];
      std::lock_guard<std::mutex> lock(r.mutex);
      const SourceResult& sr = alignment.sources[s];
      LiveUavSummary counts = r.counts;
      counts.features_share = r.features_share();
      nlohmann::json u = counts_json(counts);
      u["connected"] = live[s] != 0;
      u["link_open"] = r.connected;
      u["state"] = source_state_name(sr.state);
      u["fps_in"] = static_cast<double>(r.recent.size());
      u["queue"] = r.queue.size();
      u["link_latency_ms"] = r.link_ms >= 0 ? nlohmann::json(r.link_ms) : nlohmann::json(nullptr);
      u["dropped"] = r.counts.refused + r.counts.late + r.counts.queue_dropped + r.counts.before_key;
      int inliers = 0;
      for (const PairResult& p : alignment.pairs)
        if ((p.a == static_cast<int>(s) || p.b == static_cast<int>(s)) && p.accepted) inliers += p.inliers;
      u["inliers"] = inliers;
      queued += static_cast<int64_t>(r.queue.size());
      if (set.packets[s] != nullptr && capture_wall[s] > 0) {
        const double l = (out_us - static_cast<int64_t>(capture_wall[s])) / 1000.0;
        u["latency_ms"] = l;
        frame_latencies.push_back(l);
        latencies.push_back(l);
        ++r.counts.used;
      } else {
        u["latency_ms"] = nullptr;
      }
      uavs.push_back(u);
    }
    const double fps_out = out_times.size() > 1 ? (out_times.size() - 1) / std::max(1e-6, out_times.back() - out_times.front()) : 0.0;
    nlohmann::json stages = {{"fps_out", fps_out},
                             {"frames_out", summary.frames_out},
                             {"sets_skipped", summary.sets_skipped},
                             {"sets_waiting", buckets.size()},
                             {"frames_queued", queued},
                             {"latency_ms", frame_latencies.empty() ? nlohmann::json(nullptr) : nlohmann::json(median(frame_latencies))},
                             {"rss_mb", resident_mb()},
                             {"uptime_s", watch.elapsed_s()}};
    for (const auto& [k, v] : alignment.timings_ms) stages[k + "_ms"] = v;
    record["live"] = {{"output_wall_us", out_us}, {"uavs", uavs}, {"stages", stages}};
    jsonl << record.dump() << '\n';
    jsonl.flush();
    if (!jsonl) return Status::error(jsonl_path + ": write failed (disk full?)");
    if (view) view->publish_status(nlohmann::json({{"uavs", uavs}, {"stages", stages}, {"t_us", set.t_us}}).dump());
    for (size_t s = 0; s < n; ++s)
      if (set.packets[s] != nullptr) last_used[s] = std::move(current[s]);
      else if (!live[s]) last_used[s].reset();
    if (o.progress && out_us - last_progress_us > 5'000'000) {
      last_progress_us = out_us;
      std::string states;
      for (size_t s = 0; s < n; ++s)
        states += " " + o.streams[s].id + ":" + source_state_name(alignment.sources[s].state);
      spdlog::info("frame {}: {:.1f} fps out, latency {:.0f} ms, skipped {} sets;{}", summary.frames_out, fps_out,
                   frame_latencies.empty() ? 0.0 : median(frame_latencies), summary.sets_skipped, states);
    }
  }

  stop.store(true);
  for (auto& r : receivers)
    if (r->thread.joinable()) r->thread.join();
  if (Status st = (*recording)->close(); !st) return st;
  if (restream) (void)restream->close();
  if (view) {
    summary.http_url = view->url();
    view->stop();
  }
  summary.seconds = watch.elapsed_s();
  const double active = last_output_s;  // first to last output frame
  summary.fps_out = summary.frames_out > 1 && active > 0 ? (summary.frames_out - 1) / active : 0.0;
  if (!latencies.empty()) {
    std::vector<double> sorted = latencies;
    std::sort(sorted.begin(), sorted.end());
    summary.median_latency_ms = median(latencies);
    summary.p95_latency_ms = sorted[std::min(sorted.size() - 1, static_cast<size_t>(0.95 * sorted.size()))];
  }
  summary.latency_samples = static_cast<int64_t>(latencies.size());
  summary.peak_rss_mb = peak_resident_mb();
  nlohmann::json j = {{"frames_out", summary.frames_out},
                      {"sets_skipped", summary.sets_skipped},
                      {"seconds", summary.seconds},
                      {"fps_out", summary.fps_out},
                      {"median_latency_ms", summary.median_latency_ms},
                      {"p95_latency_ms", summary.p95_latency_ms},
                      {"latency_samples", summary.latency_samples},
                      {"peak_rss_mb", summary.peak_rss_mb},
                      {"cancelled", summary.cancelled}};
  nlohmann::json ju = nlohmann::json::array();
  for (auto& r : receivers) {
    LiveUavSummary u = r->counts;
    u.features_share = r->features_share();
    summary.uavs.push_back(u);
    ju.push_back(counts_json(u));
    spdlog::info("  {}: received {}, used {}, dropped: metadata {}, before key frame {}, late {}, queue {}, undecodable "
                 "video packets {}; concealed {}; went missing {}x; {:.1f}% of feature chunks arrived",
                 u.id, u.frames_in, u.used, u.refused, u.before_key, u.late, u.queue_dropped, u.undecodable,
                 u.concealed, u.missing_events, 100 * u.features_share);
  }
  j["uavs"] = ju;
  std::ofstream(fs::path(o.out_dir) / "live_summary.json") << j.dump(2) << '\n';
  spdlog::info("ground station: wrote {} frames in {:.1f} s ({:.2f} frames/s), median latency {:.0f} ms (p95 {:.0f}), "
               "{} ready sets skipped, peak memory {:.0f} MB",
               summary.frames_out, summary.seconds, summary.fps_out, summary.median_latency_ms, summary.p95_latency_ms,
               summary.sets_skipped, summary.peak_rss_mb);
  return summary;
}

}  // namespace skystitch
