// Micro-benchmarks of the simulator's hot paths: sampling a scenario and rendering a frame.
// Run: build/bench/sim_bench (configure with -DSKYSTITCH_ENABLE_BENCHMARKS=ON).
#include <benchmark/benchmark.h>

#include "skystitch/sim/renderer.h"
#include "skystitch/sim/scenario.h"

namespace skystitch {
namespace {

SimulatorOptions bench_options() {
  SimulatorOptions o;
  o.ground.texture_path = SKYSTITCH_SOURCE_DIR "/data/brighton_DJI_0018.jpg";
  return o;
}

void BM_ScenarioSample(benchmark::State& state) {
  const Scenario s(bench_options());
  int64_t frame = 0;
  for (auto _ : state) {
    const int uav = static_cast<int>(frame % 12);
    benchmark::DoNotOptimize(s.sample(uav, frame++));
  }
}
BENCHMARK(BM_ScenarioSample);

// One 1280x1024 frame of the default scene; the argument is the supersampling factor.
void BM_RenderFrame(benchmark::State& state) {
  SimulatorOptions o = bench_options();
  o.camera.supersample = static_cast<int>(state.range(0));
  auto ground = GroundTexture::load(o.ground);
  if (!ground.ok()) {
    state.SkipWithError(ground.status().message().c_str());
    return;
  }
  const Scenario s(o);
  RenderedFrame out;
  int64_t frame = 0;
  for (auto _ : state) {
    render_frame(s, *ground, {}, 0, s.sample(0, frame++), &out);
    benchmark::DoNotOptimize(out.bgr.data);
  }
}
BENCHMARK(BM_RenderFrame)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace skystitch

BENCHMARK_MAIN();
