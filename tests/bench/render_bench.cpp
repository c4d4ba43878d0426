// Render throughput of the simulated rig: one 1600×1200 view of the hand with every effect on.
#include <benchmark/benchmark.h>
#include <tbb/global_control.h>

#include "tests/bench/hand_scene.h"

namespace handscan::sim {
namespace {

struct Scene : HandScene {
  Scene() : HandScene(5) {}
  PosedSkin posed = skin.pose(pose);
};

Scene& scene() {
  static Scene s;
  return s;
}

int scannerCamera(const RigCalibration& rig) {
  for (size_t i = 0; i < rig.cameras.size(); ++i)
    if (rig.cameras[i].role == CameraRole::kScanner) return static_cast<int>(i);
  return 0;
}

// Arg: worker threads (oneTBB), 1 or 2.
void BM_RenderView1600x1200(benchmark::State& state) {
  Scene& s = scene();
  tbb::global_control threads(tbb::global_control::max_allowed_parallelism,
                              static_cast<size_t>(state.range(0)));
  SceneRenderer renderer;
  s.setUp(renderer, s.posed);
  const auto& cam = s.rig.cameras[scannerCamera(s.rig)];
  RenderOptions opt;
  uint64_t rays = 0;
  for (auto _ : state) {
    RenderedView v = renderer.render(cam, opt, true);
    rays += v.rays;
    benchmark::DoNotOptimize(v.image.data);
  }
  state.counters["Mrays"] =
      benchmark::Counter(static_cast<double>(rays) / 1e6, benchmark::Counter::kIsRate);
  state.counters["rays/view"] = static_cast<double>(rays) / static_cast<double>(state.iterations());
}
BENCHMARK(BM_RenderView1600x1200)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_PoseSkinAndBuildScene(benchmark::State& state) {
  Scene& s = scene();
  SceneRenderer renderer;
  for (auto _ : state) {
    const PosedSkin p = s.skin.pose(s.pose);
    renderer.setScene(p.mesh, p.normals, s.skin.reference().vertices, s.skin.markerDisks(s.pose));
  }
  state.counters["triangles"] = static_cast<double>(s.skin.reference().triangles.size());
}
BENCHMARK(BM_PoseSkinAndBuildScene)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace handscan::sim

BENCHMARK_MAIN();
