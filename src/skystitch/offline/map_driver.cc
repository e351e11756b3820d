#include "skystitch/offline/map_driver.h"

#include <spdlog/spdlog.h>

#include "skystitch/util/progress.h"
#include "skystitch/util/thread_pool.h"

namespace skystitch {

OptionProblems MapRunOptions::check() const {
  return MapSessionOptions::check().nested("frames", frames.check());
}

Result<MapSummary> map_scene(const std::string& scene_dir, const std::string& out_dir,
                             const MapRunOptions& o) {
  if (Status s = o.check().status("map"); !s) return s;
  auto scene = RecordedScene::open(scene_dir);
  if (!scene.ok()) return scene.status();
  ThreadPool pool(o.threads > 0 ? static_cast<size_t>(o.threads) : 0);
  SceneFramesOptions fo = o.frames;
  fo.uav.compute_flow = true;  // the search region between keyframes
  auto frames = SceneFrames::open(*scene, fo, &pool);
  if (!frames.ok()) return frames.status();
  auto session = MapSession::open(map_sources_of(*scene), out_dir, o);
  if (!session.ok()) return session.status();
  spdlog::info("mapping {} UAV{}, {} frames; positioning: {}", scene->uavs().size(),
               scene->uavs().size() == 1 ? "" : "s", (*frames)->instants(),
               enum_name(kPositioningNames, o.mapper.positioning));
  ProgressBar bar("map", (*frames)->instants(), "frames", o.progress);
  bool cancelled = false;
  while (true) {
    if (o.cancel != nullptr && o.cancel->load()) {
      cancelled = true;
      break;
    }
    FrameSet set;
    double work_ms = 0;
    if (!(*frames)->next(&set, &work_ms)) break;
    (*session)->add(set);
    bar.advance();
  }
  bar.finish();
  auto summary = (*session)->finish(&pool);
  if (summary.ok()) summary->cancelled = cancelled;
  return summary;
}

}  // namespace skystitch
