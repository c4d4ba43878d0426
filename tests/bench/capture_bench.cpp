// The capture edge and the FrameSetAssembler, per frame: a driver thread's onFrame (try_enqueue
// into the camera's ring) plus the assembler's matching and set emission, for 39 cameras.
#include <benchmark/benchmark.h>

#include <vector>

#include "daemon/frame_set_assembler.h"

namespace handscan {
namespace {

void BM_CaptureEdgeAndAssembler(benchmark::State& state) {
  constexpr int kCameras = 39;
  std::vector<CameraCounters> counters(kCameras);
  std::vector<CameraCounters*> ptrs;
  for (auto& c : counters)
    ptrs.push_back(&c);
  std::vector<std::unique_ptr<BufferPool>> pools;
  static std::vector<uint8_t> pixels(1600 * 1200, 7);
  for (int c = 0; c < kCameras; ++c)
    pools.push_back(std::make_unique<BufferPool>(32, 0));
  AssemblerOptions o;
  o.cameras = kCameras;
  o.expected_latency_ns.assign(kCameras, 20'000'000);
  uint64_t emitted = 0;
  FrameSetAssembler a(
      o, [&](FrameSet&& s) { emitted += s.complete(); }, ptrs.data());
  const int64_t period = 16'666'667;
  int64_t t = 1'000'000'000;
  uint64_t seq = 0, id = 65400;
  for (auto _ : state) {
    a.onTrigger({seq, t, t, true});
    for (int c = 0; c < kCameras; ++c) {
      FrameRef f;
      f.camera = c;
      f.frame_id = id;
      f.camera_timestamp_ns = t + 123456789;
      f.host_timestamp_ns = t + 20'000'000;
      f.buffer = pools[static_cast<size_t>(c)]->acquire();
      f.buffer.get()->data = pixels.data();
      a.onFrame(std::move(f));
    }
    a.poll();
    ++seq;
    id = id >= 65535 ? 1 : id + 1;
    t += period;
  }
  if (emitted != seq) state.SkipWithError("sets were not all complete");
  state.SetItemsProcessed(static_cast<int64_t>(state.iterations()) * kCameras);
  state.counters["per_frame"] =
      benchmark::Counter(static_cast<double>(state.iterations()) * kCameras,
                         benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_CaptureEdgeAndAssembler);

}  // namespace
}  // namespace handscan
