#include "skystitch/net/http_view.h"

#include <arpa/inet.h>

#include <csignal>

#include <chrono>

#include <httplib.h>
#include <opencv2/imgcodecs.hpp>

namespace skystitch {

namespace embedded {
extern const unsigned char kIndexHtml[];
extern const std::size_t kIndexHtml_size;
}  // namespace embedded

namespace {

constexpr const char* kBoundary = "skystitchframe";

void no_store(httplib::Response& res) { res.set_header("Cache-Control", "no-store"); }

}  // namespace

OptionProblems HttpViewOptions::check() const {
  in_addr addr{};
  return OptionProblems()
      .require(inet_pton(AF_INET, bind.c_str(), &addr) == 1, "bind", bind, "must be an IPv4 address")
      .in_range("port", port, 0, 65535)
      .in_range("max_clients", max_clients, 2, 1024)
      .above("timeout_s", timeout_s, 0.0);
}

HttpView::HttpView() : server_(std::make_unique<httplib::Server>()) {}

HttpView::~HttpView() { stop(); }

Result<std::unique_ptr<HttpView>> HttpView::start(const HttpViewOptions& o) {
  if (Status s = o.check().status("http view"); !s) return s;
  // cpp-httplib sends without MSG_NOSIGNAL: a client that closes its end would raise SIGPIPE and
  // end the process. Writes to it then fail with EPIPE instead.
  std::signal(SIGPIPE, SIG_IGN);
  std::unique_ptr<HttpView> v(new HttpView());
  v->options_ = o;
  httplib::Server& server = *v->server_;
  const int threads = o.max_clients;
  server.new_task_queue = [threads] { return new httplib::ThreadPool(static_cast<size_t>(threads)); };
  const auto timeout = std::chrono::microseconds(static_cast<int64_t>(o.timeout_s * 1e6));
  server.set_read_timeout(timeout);
  server.set_write_timeout(timeout);
  server.set_keep_alive_max_count(1);  // one request per connection: no thread held by an idle client
  v->route();
  if (o.port == 0) {
    v->port_ = server.bind_to_any_port(o.bind);
  } else {
    v->port_ = server.bind_to_port(o.bind, o.port) ? o.port : -1;
  }
  if (v->port_ <= 0) return Status::error("http: cannot bind " + o.bind + ":" + std::to_string(o.port));
  v->listener_ = std::thread([p = v.get()] { p->server_->listen_after_bind(); });
  return v;
}

void HttpView::route() {
  httplib::Server& s = *server_;
  s.set_pre_routing_handler([this](const httplib::Request&, httplib::Response&) {
    ++requests_;
    return httplib::Server::HandlerResponse::Unhandled;
  });
  s.Get("/", [](const httplib::Request&, httplib::Response& res) {
    no_store(res);
    res.set_content(reinterpret_cast<const char*>(embedded::kIndexHtml), embedded::kIndexHtml_size,
                    "text/html; charset=utf-8");
  });
  s.Get("/index.html", [](const httplib::Request&, httplib::Response& res) { res.set_redirect("/"); });
  s.Get("/status.json", [this](const httplib::Request&, httplib::Response& res) {
    std::lock_guard<std::mutex> lock(mutex_);
    no_store(res);
    res.set_content(status_, "application/json");
  });
  for (const bool map : {false, true}) {
    s.Get(map ? "/map.jpg" : "/frame.jpg", [this, map](const httplib::Request&, httplib::Response& res) {
      std::shared_ptr<const std::vector<uint8_t>> jpeg;
      {
        std::lock_guard<std::mutex> lock(mutex_);
        jpeg = map ? map_jpeg_ : jpeg_;
      }
      no_store(res);
      if (!jpeg) {
        res.status = 503;
        res.set_content(map ? "no map yet\n" : "no panorama yet\n", "text/plain");
        return;
      }
      res.set_content(reinterpret_cast<const char*>(jpeg->data()), jpeg->size(), "image/jpeg");
    });
  }
  s.Get("/stream.mjpg", [this](const httplib::Request&, httplib::Response& res) {
    no_store(res);
    if (streams_.fetch_add(1) >= options_.max_clients / 2) {
      --streams_;
      res.status = 503;
      res.set_content("too many streams\n", "text/plain");
      return;
    }
    auto sent = std::make_shared<int64_t>(0);
    res.set_content_provider(
        std::string("multipart/x-mixed-replace; boundary=") + kBoundary,
        [this, sent](size_t, httplib::DataSink& sink) {
          std::string part;
          if (!stream_part(sent.get(), &part)) return false;
          return part.empty() || sink.write(part.data(), part.size());
        },
        [this](bool) { --streams_; });
  });
  s.set_error_handler([](const httplib::Request& req, httplib::Response& res) {
    if (res.status == 404) res.set_content("not found: " + req.path + "\n", "text/plain");
  });
}

// The next MJPEG part once a new frame is published (empty after half a second without one, so a
// closed connection is noticed); false when the view stops.
bool HttpView::stream_part(int64_t* sent, std::string* part) {
  std::shared_ptr<const std::vector<uint8_t>> jpeg;
  {
    std::unique_lock<std::mutex> lock(mutex_);
    changed_.wait_for(lock, std::chrono::milliseconds(500), [&] { return stopping_ || frame_number_ != *sent; });
    if (stopping_) return false;
    if (frame_number_ == *sent || !jpeg_) return true;
    *sent = frame_number_;
    jpeg = jpeg_;
  }
  *part = "--" + std::string(kBoundary) + "\r\nContent-Type: image/jpeg\r\nContent-Length: " +
          std::to_string(jpeg->size()) + "\r\n\r\n";
  part->append(reinterpret_cast<const char*>(jpeg->data()), jpeg->size());
  part->append("\r\n");
  return true;
}

std::string HttpView::url() const {
  return "http://" + (options_.bind == "0.0.0.0" ? std::string("127.0.0.1") : options_.bind) + ":" +
         std::to_string(port_) + "/";
}

void HttpView::publish_frame(std::vector<uint8_t> jpeg) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    jpeg_ = std::make_shared<const std::vector<uint8_t>>(std::move(jpeg));
    ++frame_number_;
  }
  changed_.notify_all();
}

void HttpView::publish_map(std::vector<uint8_t> jpeg) {
  std::lock_guard<std::mutex> lock(mutex_);
  map_jpeg_ = std::make_shared<const std::vector<uint8_t>>(std::move(jpeg));
}

void HttpView::publish_status(std::string json) {
  std::lock_guard<std::mutex> lock(mutex_);
  status_ = std::move(json);
}

void HttpView::stop() {
  if (stopping_.exchange(true)) return;
  {
    std::lock_guard<std::mutex> lock(mutex_);  // a stream between its check and its wait sees the flag
  }
  changed_.notify_all();
  server_->stop();
  if (listener_.joinable()) listener_.join();
}

namespace {

class ViewSink : public FrameSink {
 public:
  ViewSink(HttpView* view, int quality) : view_(view), quality_(quality) {}
  std::string timing_key() const override { return "jpeg"; }
  Status write_picture(const FrameSet&, const cv::Mat& pano) override {
    std::vector<uint8_t> jpeg;
    if (cv::imencode(".jpg", pano, jpeg, {cv::IMWRITE_JPEG_QUALITY, quality_})) view_->publish_frame(std::move(jpeg));
    return Status();
  }
  Status write_record(const nlohmann::json& record) override {
    const nlohmann::json& live = record.contains("live") ? record["live"] : nlohmann::json::object();
    view_->publish_status(nlohmann::json({{"uavs", live.value("uavs", nlohmann::json::array())},
                                          {"stages", live.value("stages", nlohmann::json::object())},
                                          {"t_us", record.value("t_us", int64_t{0})}})
                              .dump(-1, ' ', false, nlohmann::json::error_handler_t::replace));
    return Status();
  }

 private:
  HttpView* view_;
  int quality_;
};

}  // namespace

std::unique_ptr<FrameSink> make_view_sink(HttpView* view, int jpeg_quality) {
  return std::make_unique<ViewSink>(view, jpeg_quality);
}

}  // namespace skystitch
