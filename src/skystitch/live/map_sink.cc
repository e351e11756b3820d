#include "skystitch/live/map_sink.h"

#include <filesystem>
#include <fstream>
#include <optional>
#include <thread>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <spdlog/spdlog.h>

#include "skystitch/util/bounded_queue.h"

namespace skystitch {

namespace fs = std::filesystem;

OptionProblems LiveMapOptions::check() const {
  return OptionProblems()
      .nested("map", map.check())
      .in_range("queue_sets", queue_sets, 1, 100000)
      .in_range("preview_every", preview_every, 1, 100000)
      .in_range("preview_max_px", preview_max_px, 16, 16384);
}

namespace {

// One frame set's packets, owned (the station reuses its own once the sink returns).
struct QueuedSet {
  int64_t t_us = 0, index = 0;
  std::vector<std::optional<FramePacket>> packets;
};

class MapSink : public FrameSink {
 public:
  MapSink(std::unique_ptr<MapSession> session, const LiveMapOptions& o, HttpView* view, LiveMapReport* report)
      : session_(std::move(session)),
        o_(o),
        view_(view),
        report_(report),
        queue_(static_cast<size_t>(o.queue_sets), DropPolicy::kDropNewest),
        worker_([this] { work(); }) {}
  ~MapSink() override {
    if (Status s = close(); !s) spdlog::error("{}", s.message());
  }
  Status write_picture(const FrameSet& set, const cv::Mat&) override {
    QueuedSet q{set.t_us, set.index, {}};
    for (const FramePacket* p : set.packets) {
      if (p == nullptr) {
        q.packets.emplace_back();
        continue;
      }
      FramePacket copy = *p;
      copy.image = p->image.clone();
      q.packets.emplace_back(std::move(copy));
    }
    if (queue_.push(std::move(q)) == PushResult::kRefused && !warned_full_) {
      spdlog::warn(
          "map: the mapper is {} frame sets behind: later sets are dropped from the map while it catches "
          "up (counted in live_summary.json's map)",
          o_.queue_sets);
      warned_full_ = true;
    }
    return Status();
  }
  Status close() override {
    if (closed_) return Status();
    closed_ = true;
    queue_.close();
    worker_.join();
    const QueueStats qs = queue_.stats();
    LiveMapReport r;
    r.sets_queued = qs.pushed;
    r.sets_dropped = qs.dropped + failed_sets_;
    r.keyframes = session_->keyframes();
    r.previews = previews_;
    Status status;
    if (r.keyframes == 0) {
      spdlog::warn("map: no keyframe: nothing to write to {}", o_.dir);
    } else {
      spdlog::info(
          "map: {} keyframes from {} frame sets ({} dropped while the mapper was behind); final solve and "
          "files into {}",
          r.keyframes, r.sets_queued, r.sets_dropped, o_.dir);
      ThreadPool pool(o_.map.threads > 0 ? static_cast<size_t>(o_.map.threads) : 0);
      auto summary = session_->finish(&pool);
      if (summary.ok()) {
        r.summary = *summary;
        r.written = true;
      } else {
        status = Status::error("map: " + summary.status().message());
      }
    }
    if (report_) *report_ = r;
    return status;
  }

 private:
  void work() {
    while (std::optional<QueuedSet> q = queue_.pop()) {
      FrameSet set;
      set.t_us = q->t_us;
      set.index = q->index;
      for (const auto& p : q->packets) set.packets.push_back(p ? &*p : nullptr);
      set.held.assign(set.packets.size(), nullptr);
      int added = 0;
      try {
        added = session_->add(set);
      } catch (const std::exception& e) {  // a frame the mapper's libraries throw on: dropped, never fatal
        ++failed_sets_;
        if (failed_sets_ == 1)
          spdlog::error("map: frame set {} dropped: {} (later ones counted)", set.index, e.what());
        continue;
      }
      since_preview_ += added;
      if (added > 0 && since_preview_ >= o_.preview_every) {
        since_preview_ = 0;
        publish_preview();
      }
    }
    if (since_preview_ > 0) publish_preview();
  }
  void publish_preview() {
    try {
      publish_preview_once();
    } catch (const std::exception& e) {
      spdlog::warn("map: preview not written: {}", e.what());
    }
  }
  void publish_preview_once() {
    const cv::Mat preview = session_->preview(o_.preview_max_px);
    if (preview.empty()) return;
    std::vector<uint8_t> jpeg;
    if (!cv::imencode(".jpg", preview, jpeg, {cv::IMWRITE_JPEG_QUALITY, 85})) return;
    // Written beside and renamed: a reader never sees half a picture.
    const fs::path path = fs::path(o_.dir) / "map_live.jpg", part = fs::path(o_.dir) / "map_live.jpg.part";
    {
      std::ofstream out(part, std::ios::binary);
      out.write(reinterpret_cast<const char*>(jpeg.data()), static_cast<std::streamsize>(jpeg.size()));
    }
    std::error_code ec;
    fs::rename(part, path, ec);
    if (view_) view_->publish_map(std::move(jpeg));
    ++previews_;
  }

  std::unique_ptr<MapSession> session_;
  LiveMapOptions o_;
  HttpView* view_;
  LiveMapReport* report_;
  BoundedQueue<QueuedSet> queue_;
  int since_preview_ = 0;
  int64_t previews_ = 0, failed_sets_ = 0;
  bool warned_full_ = false, closed_ = false;
  std::thread worker_;  // last: starts once the rest is made
};

}  // namespace

Result<std::unique_ptr<FrameSink>> open_map_sink(MapSources sources, const LiveMapOptions& o, HttpView* view,
                                                 LiveMapReport* report) {
  if (Status s = o.check().status("ground --map"); !s) return s;
  MapSessionOptions map = o.map;
  map.preview = true;
  auto session = MapSession::open(std::move(sources), o.dir, map);
  if (!session.ok()) return session.status();
  return std::unique_ptr<FrameSink>(new MapSink(std::move(*session), o, view, report));
}

}  // namespace skystitch
