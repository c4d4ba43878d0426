// Render throughput of the simulated rig: one 1600×1200 view of the hand with every effect on,
// and the `realistic` preset's cost against `ideal`.
#include <benchmark/benchmark.h>
#include <tbb/global_control.h>

#include <chrono>

#include "simulator/clip.h"
#include "simulator/skin_detail.h"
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

// The `realistic` preset's cost (docs/sim.md, "Effects") against `ideal`, the anchor, on the
// same view in the same iteration, the cameras in turn as a clip renders them, two threads:
// counters ideal_ms, realistic_ms and their ratio. Every model of the preset is on, the hand
// moving towards the script's next frame as a clip's would.
void BM_RealisticAgainstIdeal1600x1200(benchmark::State& state) {
  Scene& s = scene();
  SceneRenderer renderer;
  s.setUp(renderer, s.posed);
  ClipOptions preset;
  applyPreset(preset, "realistic");
  const HandPose next_pose = scriptedPose(s.hand, "mixed", 6, 20, 1);
  const ExposureMotion moved =
      exposureMotion(*preset.motion_blur, s.posed, s.skin.pose(next_pose),
                     s.skin.markerDisks(s.pose), s.skin.markerDisks(next_pose), false);
  renderer.setMotion(moved.vertices, moved.markers);
  // The skin's surface detail, as a clip sets it up (once, not in the figure).
  renderer.setSkinDetail(std::make_shared<const SkinDetail>(s.skin, *preset.skin_surface));
  size_t next = 0;  // a clip's order: each camera in turn
  const RenderOptions ideal;
  RenderOptions real;
  static_cast<PhysicalModels&>(real) = preset;
  // The projector model's profiles, made once a clip: not in the figure.
  benchmark::DoNotOptimize(renderer.render(s.rig.cameras[0], real, false).image.data);
  double ideal_s = 0, real_s = 0;
  using Clock = std::chrono::steady_clock;
  for (auto _ : state) {
    const auto& cam = s.rig.cameras[next++ % s.rig.cameras.size()];
    real.sensor->pattern_seed = next;
    real.lens->thin_prism_angle = 0.1 * static_cast<double>(next);
    real.exposure_offset = 0.002 * (static_cast<double>(next % 5) - 2);
    const auto t0 = Clock::now();
    RenderedView a = renderer.render(cam, ideal, false);
    const auto t1 = Clock::now();
    RenderedView b = renderer.render(cam, real, false);
    const auto t2 = Clock::now();
    benchmark::DoNotOptimize(a.image.data);
    benchmark::DoNotOptimize(b.image.data);
    ideal_s += std::chrono::duration<double>(t1 - t0).count();
    real_s += std::chrono::duration<double>(t2 - t1).count();
  }
  const double n = static_cast<double>(state.iterations());
  state.counters["ideal_ms"] = 1e3 * ideal_s / n;
  state.counters["realistic_ms"] = 1e3 * real_s / n;
  state.counters["ratio"] = real_s / ideal_s;
}
BENCHMARK(BM_RealisticAgainstIdeal1600x1200)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(8);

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
