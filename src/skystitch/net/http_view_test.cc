// The browser view on its own: every route, the MJPEG stream, the stream limit, and stop() with a
// stream open.
#include "skystitch/net/http_view.h"

#include <atomic>
#include <thread>

#include <gtest/gtest.h>
#include <httplib.h>

namespace skystitch {
namespace {

std::unique_ptr<HttpView> start_view(int max_clients = 16) {
  HttpViewOptions o;
  o.port = 0;
  o.max_clients = max_clients;
  auto v = HttpView::start(o);
  EXPECT_TRUE(v.ok()) << v.status().message();
  return v.ok() ? std::move(*v) : nullptr;
}

TEST(HttpView, ServesThePageTheLatestFrameAndTheStatus) {
  auto view = start_view();
  ASSERT_TRUE(view);
  EXPECT_GT(view->port(), 0);
  EXPECT_EQ(view->url(), "http://127.0.0.1:" + std::to_string(view->port()) + "/");
  httplib::Client c("127.0.0.1", view->port());
  auto page = c.Get("/");
  ASSERT_TRUE(page);
  EXPECT_EQ(page->status, 200);
  EXPECT_NE(page->body.find("skystitch live panorama"), std::string::npos);
  EXPECT_NE(page->body.find("/status.json"), std::string::npos);
  EXPECT_EQ(page->get_header_value("Content-Type"), "text/html; charset=utf-8");
  auto none = c.Get("/frame.jpg");
  ASSERT_TRUE(none);
  EXPECT_EQ(none->status, 503);
  const std::vector<uint8_t> jpeg = {0xff, 0xd8, 1, 2, 3, 0, 4, 0xff, 0xd9};
  view->publish_frame(jpeg);
  auto frame = c.Get("/frame.jpg");
  ASSERT_TRUE(frame);
  EXPECT_EQ(frame->status, 200);
  EXPECT_EQ(std::vector<uint8_t>(frame->body.begin(), frame->body.end()), jpeg);
  EXPECT_EQ(frame->get_header_value("Cache-Control"), "no-store");
  view->publish_status(R"({"uavs":[{"id":"uav00"}]})");
  auto status = c.Get("/status.json");
  ASSERT_TRUE(status);
  EXPECT_EQ(status->body, R"({"uavs":[{"id":"uav00"}]})");
  auto missing = c.Get("/nothing");
  ASSERT_TRUE(missing);
  EXPECT_EQ(missing->status, 404);
  EXPECT_NE(missing->body.find("/nothing"), std::string::npos);
  // The map (ground --map): 503 until its first picture, then the latest; the page shows it.
  auto no_map = c.Get("/map.jpg");
  ASSERT_TRUE(no_map);
  EXPECT_EQ(no_map->status, 503);
  const std::vector<uint8_t> map_jpeg = {0xff, 0xd8, 9, 8, 7, 0xff, 0xd9};
  view->publish_map(map_jpeg);
  auto map = c.Get("/map.jpg");
  ASSERT_TRUE(map);
  EXPECT_EQ(map->status, 200);
  EXPECT_EQ(std::vector<uint8_t>(map->body.begin(), map->body.end()), map_jpeg);
  auto frame_again = c.Get("/frame.jpg");  // the panorama is not the map
  ASSERT_TRUE(frame_again);
  EXPECT_EQ(std::vector<uint8_t>(frame_again->body.begin(), frame_again->body.end()), jpeg);
  EXPECT_NE(page->body.find("/map.jpg"), std::string::npos);
  EXPECT_EQ(view->requests(), 8);
}

// Waits (up to 20 s: a loaded machine is slow, never wrong) until `done` holds.
template <class F>
bool eventually(F done) {
  // `done` is asked once per try: a predicate with side effects (a request that takes a stream
  // slot) asked again after it held could fail the second time.
  for (int k = 0; k < 2000; ++k) {
    if (done()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return false;
}

int count_parts(const std::string& s) {
  int count = 0;
  for (size_t at = s.find("--skystitchframe"); at != std::string::npos; at = s.find("--skystitchframe", at + 1)) ++count;
  return count;
}

TEST(HttpView, StreamsEachNewFrameAsAnMjpegPartAndLimitsStreams) {
  auto view = start_view(4);  // at most 2 streams
  ASSERT_TRUE(view);
  view->publish_frame({0xff, 0xd8, 'a', 0xff, 0xd9});
  std::atomic<bool> release{false};
  std::atomic<int> parts[2] = {0, 0};
  std::string seen[2];
  std::vector<std::thread> clients;
  for (int k = 0; k < 2; ++k)
    clients.emplace_back([&, k] {
      httplib::Client c("127.0.0.1", view->port());
      c.set_read_timeout(30, 0);
      c.Get("/stream.mjpg", [&, k](const char* data, size_t n) {
        seen[k].append(data, n);
        parts[k] = count_parts(seen[k]);
        return !release.load();
      });
    });
  ASSERT_TRUE(eventually([&] { return parts[0].load() >= 1 && parts[1].load() >= 1; }));
  // Both streams hold their slots: a third stream is refused, the page still answers.
  httplib::Client c("127.0.0.1", view->port());
  auto third = c.Get("/stream.mjpg");
  ASSERT_TRUE(third);
  EXPECT_EQ(third->status, 503);
  EXPECT_EQ(third->body, "too many streams\n");
  auto page = c.Get("/status.json");
  ASSERT_TRUE(page);
  EXPECT_EQ(page->status, 200);
  // Each new frame is one more part on every stream.
  view->publish_frame({0xff, 0xd8, 'b', 'b', 0xff, 0xd9});
  ASSERT_TRUE(eventually([&] { return parts[0].load() >= 2 && parts[1].load() >= 2; }));
  EXPECT_NE(seen[0].find("Content-Type: image/jpeg\r\nContent-Length: 6\r\n\r\n"), std::string::npos);
  release = true;
  view->publish_frame({0xff, 0xd8, 'c', 0xff, 0xd9});
  for (std::thread& t : clients) t.join();
  // Their slots are free again.
  view->publish_frame({0xff, 0xd8, 'd', 0xff, 0xd9});
  ASSERT_TRUE(eventually([&] {
    std::string got;
    c.Get("/stream.mjpg", [&](const char* data, size_t n) {
      got.append(data, n);
      return count_parts(got) < 1;
    });
    return count_parts(got) >= 1;
  }));
}

TEST(HttpView, StopEndsAnOpenStreamAndRefusesBadOptions) {
  auto view = start_view();
  ASSERT_TRUE(view);
  std::atomic<bool> ended{false};
  std::thread client([&] {
    httplib::Client c("127.0.0.1", view->port());
    c.set_read_timeout(30, 0);
    c.Get("/stream.mjpg", [&](const char*, size_t) { return true; });
    ended = true;
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  view->stop();  // returns once the stream has ended, well before the client's 30 s timeout
  client.join();
  EXPECT_TRUE(ended.load());
  HttpViewOptions bad;
  bad.bind = "not-an-address";
  auto r = HttpView::start(bad);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("bind = not-an-address"), std::string::npos) << r.status().message();
}

}  // namespace
}  // namespace skystitch
