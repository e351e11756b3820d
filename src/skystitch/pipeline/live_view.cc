#include "skystitch/pipeline/live_view.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstring>

#include <spdlog/spdlog.h>

namespace skystitch {
namespace {

constexpr const char* kPage = R"HTML(<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>skystitch live panorama</title>
<style>
body { font-family: sans-serif; margin: 1em; background: #111; color: #ddd; }
#pano { max-width: 100%; max-height: 75vh; border: 1px solid #444; background: #000; }
table { border-collapse: collapse; margin-top: 1em; }
td, th { border: 1px solid #444; padding: 0.2em 0.6em; text-align: right; }
th { background: #222; } td.id { text-align: left; }
.missing { color: #f66; } .stitched { color: #6f6; } .predicted, .extrapolated { color: #fd6; } .prior { color: #aaa; }
#info { margin: 0.5em 0; }
</style></head>
<body>
<h1>skystitch live panorama</h1>
<div id="info">waiting for the first frame...</div>
<img id="pano" alt="live panorama">
<p><a href="/stream.mjpg">MJPEG stream</a> &middot; <a href="/status.json">status.json</a></p>
<table id="uavs"><thead><tr><th>UAV</th><th>link</th><th>state</th><th>fps in</th><th>inliers</th>
<th>latency ms</th><th>frames</th><th>dropped</th><th>features %</th></tr></thead><tbody></tbody></table>
<table id="stages"><thead><tr><th>stage</th><th>value</th></tr></thead><tbody></tbody></table>
<script>
const img = document.getElementById('pano');
let frames = 0;
img.onload = () => {
  frames += 1;
  img.dataset.frames = String(frames);
  document.getElementById('info').textContent =
      'frame ' + frames + ' shown, ' + img.naturalWidth + 'x' + img.naturalHeight + ' px';
  setTimeout(next, 100);
};
img.onerror = () => setTimeout(next, 500);
function next() { img.src = '/frame.jpg?n=' + Date.now(); }
function cell(row, text, cls) {
  const td = row.insertCell(); td.textContent = text; if (cls) td.className = cls; return td;
}
async function status() {
  try {
    const s = await (await fetch('/status.json', {cache: 'no-store'})).json();
    const body = document.querySelector('#uavs tbody'); body.innerHTML = '';
    for (const u of (s.uavs || [])) {
      const r = body.insertRow();
      cell(r, u.id, 'id'); cell(r, u.connected ? 'connected' : 'missing', u.connected ? '' : 'missing');
      cell(r, u.state, u.state); cell(r, (u.fps_in || 0).toFixed(1)); cell(r, u.inliers);
      cell(r, u.latency_ms == null ? '-' : u.latency_ms.toFixed(0)); cell(r, u.frames_in);
      cell(r, u.dropped); cell(r, (100 * (u.features_share || 0)).toFixed(0));
    }
    const st = document.querySelector('#stages tbody'); st.innerHTML = '';
    for (const [k, v] of Object.entries(s.stages || {})) {
      const r = st.insertRow(); cell(r, k, 'id'); cell(r, typeof v === 'number' ? +v.toFixed(2) : v);
    }
  } catch (e) {}
  setTimeout(status, 500);
}
next(); status();
</script>
</body></html>
)HTML";

bool send_all(int fd, const void* data, size_t size) {
  const char* p = static_cast<const char*>(data);
  while (size > 0) {
    const ssize_t n = ::send(fd, p, size, MSG_NOSIGNAL);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return false;
    p += n;
    size -= static_cast<size_t>(n);
  }
  return true;
}

bool send_response(int fd, const std::string& status, const std::string& type, const void* body, size_t size) {
  const std::string head = "HTTP/1.1 " + status + "\r\nContent-Type: " + type +
                           "\r\nContent-Length: " + std::to_string(size) +
                           "\r\nCache-Control: no-store\r\nConnection: close\r\n\r\n";
  return send_all(fd, head.data(), head.size()) && (size == 0 || send_all(fd, body, size));
}

}  // namespace

Result<std::unique_ptr<LiveView>> LiveView::start(const std::string& bind_address, int port, int max_clients) {
  if (port < 0 || port > 65535) return Status::error("http port " + std::to_string(port) + " is out of range");
  std::unique_ptr<LiveView> v(new LiveView());
  v->bind_ = bind_address;
  v->max_clients_ = std::max(1, max_clients);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  if (inet_pton(AF_INET, bind_address.c_str(), &addr.sin_addr) != 1)
    return Status::error("http bind address '" + bind_address + "' is not an IPv4 address");
  v->listen_fd_ = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (v->listen_fd_ < 0) return Status::error(std::string("http: socket: ") + std::strerror(errno));
  const int one = 1;
  ::setsockopt(v->listen_fd_, SOL_SOCKET, SO_REUSEADDR, &one, sizeof(one));
  if (::bind(v->listen_fd_, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) < 0)
    return Status::error("http: cannot bind " + bind_address + ":" + std::to_string(port) + ": " + std::strerror(errno));
  if (::listen(v->listen_fd_, 16) < 0) return Status::error(std::string("http: listen: ") + std::strerror(errno));
  socklen_t len = sizeof(addr);
  ::getsockname(v->listen_fd_, reinterpret_cast<sockaddr*>(&addr), &len);
  v->port_ = ntohs(addr.sin_port);
  v->acceptor_ = std::thread([p = v.get()] { p->accept_loop(); });
  return v;
}

LiveView::~LiveView() { stop(); }

std::string LiveView::url() const {
  return "http://" + (bind_ == "0.0.0.0" ? std::string("127.0.0.1") : bind_) + ":" + std::to_string(port_) + "/";
}

void LiveView::publish_frame(std::vector<uint8_t> jpeg) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    jpeg_ = std::make_shared<const std::vector<uint8_t>>(std::move(jpeg));
    ++frame_number_;
  }
  changed_.notify_all();
}

void LiveView::publish_status(std::string json) {
  std::lock_guard<std::mutex> lock(mutex_);
  status_ = std::move(json);
}

void LiveView::stop() {
  if (stopping_.exchange(true)) return;
  if (listen_fd_ >= 0) ::shutdown(listen_fd_, SHUT_RDWR);
  if (acceptor_.joinable()) acceptor_.join();
  {
    std::lock_guard<std::mutex> lock(mutex_);
    for (int fd : client_fds_) ::shutdown(fd, SHUT_RDWR);
  }
  changed_.notify_all();
  for (Worker& w : workers_)
    if (w.thread.joinable()) w.thread.join();
  if (listen_fd_ >= 0) ::close(listen_fd_);
  listen_fd_ = -1;
}

void LiveView::accept_loop() {
  while (!stopping_) {
    pollfd p{listen_fd_, POLLIN, 0};
    const int r = ::poll(&p, 1, 200);
    if (r <= 0) continue;
    const int fd = ::accept4(listen_fd_, nullptr, nullptr, SOCK_CLOEXEC);
    if (fd < 0) continue;
    if (clients_.load() >= max_clients_) {
      const std::string busy = "too many clients\n";
      send_response(fd, "503 Service Unavailable", "text/plain", busy.data(), busy.size());
      ::close(fd);
      continue;
    }
    ++clients_;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      client_fds_.push_back(fd);
    }
    // Finished workers are joined here, so the list stays as long as the clients connected now.
    for (Worker& w : workers_)
      if (w.done->load() && w.thread.joinable()) w.thread.join();
    workers_.erase(std::remove_if(workers_.begin(), workers_.end(), [](const Worker& w) { return !w.thread.joinable(); }),
                   workers_.end());
    auto done = std::make_shared<std::atomic<bool>>(false);
    workers_.push_back({std::thread([this, fd, done] {
                          serve(fd);
                          done->store(true);
                        }),
                        done});
  }
}

void LiveView::serve(int fd) {
  // Read the request head (up to 8 kB, 5 s).
  std::string request;
  char buf[2048];
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  while (request.find("\r\n\r\n") == std::string::npos && request.size() < 8192 && !stopping_ &&
         std::chrono::steady_clock::now() < deadline) {
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, 200) <= 0) continue;
    const ssize_t n = ::recv(fd, buf, sizeof(buf), 0);
    if (n <= 0) break;
    request.append(buf, static_cast<size_t>(n));
  }
  ++requests_;
  std::string path;
  if (request.rfind("GET ", 0) == 0) {
    const size_t end = request.find(' ', 4);
    path = request.substr(4, end == std::string::npos ? std::string::npos : end - 4);
    path = path.substr(0, path.find('?'));
  }
  if (request.rfind("GET ", 0) != 0) {
    const std::string msg = "only GET is served\n";
    send_response(fd, "405 Method Not Allowed", "text/plain", msg.data(), msg.size());
  } else if (path == "/" || path == "/index.html") {
    send_response(fd, "200 OK", "text/html; charset=utf-8", kPage, std::strlen(kPage));
  } else if (path == "/status.json") {
    std::string s;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      s = status_;
    }
    send_response(fd, "200 OK", "application/json", s.data(), s.size());
  } else if (path == "/frame.jpg") {
    std::shared_ptr<const std::vector<uint8_t>> jpeg;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      jpeg = jpeg_;
    }
    if (jpeg) {
      send_response(fd, "200 OK", "image/jpeg", jpeg->data(), jpeg->size());
    } else {
      const std::string msg = "no panorama yet\n";
      send_response(fd, "503 Service Unavailable", "text/plain", msg.data(), msg.size());
    }
  } else if (path == "/stream.mjpg") {
    const std::string head =
        "HTTP/1.1 200 OK\r\nContent-Type: multipart/x-mixed-replace; boundary=skystitchframe\r\n"
        "Cache-Control: no-store\r\nConnection: close\r\n\r\n";
    bool ok = send_all(fd, head.data(), head.size());
    int64_t sent = 0;
    while (ok && !stopping_) {
      std::shared_ptr<const std::vector<uint8_t>> jpeg;
      {
        std::unique_lock<std::mutex> lock(mutex_);
        changed_.wait_for(lock, std::chrono::milliseconds(500), [&] { return stopping_ || frame_number_ != sent; });
        if (stopping_) break;
        if (frame_number_ == sent || !jpeg_) continue;
        sent = frame_number_;
        jpeg = jpeg_;
      }
      const std::string part = "--skystitchframe\r\nContent-Type: image/jpeg\r\nContent-Length: " +
                               std::to_string(jpeg->size()) + "\r\n\r\n";
      ok = send_all(fd, part.data(), part.size()) && send_all(fd, jpeg->data(), jpeg->size()) && send_all(fd, "\r\n", 2);
    }
  } else {
    const std::string msg = "not found: " + path + "\n";
    send_response(fd, "404 Not Found", "text/plain", msg.data(), msg.size());
  }
  {
    std::lock_guard<std::mutex> lock(mutex_);
    client_fds_.erase(std::remove(client_fds_.begin(), client_fds_.end(), fd), client_fds_.end());
  }
  ::close(fd);
  --clients_;
}

}  // namespace skystitch
