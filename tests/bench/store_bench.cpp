// The session store's per-frame work on one rendered 1600×1200 BayerRG8 view (one thread):
// CRC32C of the frame, lz4 encoding (the four colour planes, store::encodePayload) and decoding,
// each beside a memcpy of the same frame timed in the same run (x_of_memcpy), with the codec
// ratio as a counter. Arg: 0 a scanner view (the stripe pattern), 1 a marker view. The frames
// are the simulator's, noise included: synthetic noise or gradients compress nothing like them,
// and real sensor noise may compress less still.
#include <benchmark/benchmark.h>

#include <chrono>
#include <cstring>
#include <vector>

#include "store/record.h"
#include "tests/bench/hand_scene.h"

namespace handscan::sim {
namespace {

struct StoreScene {
  cv::Mat views[2];  // scanner, marker

  StoreScene() {
    const HandScene scene(0);
    SceneRenderer r;
    scene.setUp(r, scene.skin.pose(scene.pose));
    const RigCalibration& rig = scene.rig;
    int found = 0;
    for (size_t c = 0; c < rig.cameras.size() && found < 2; ++c) {
      const int k = rig.cameras[c].role == CameraRole::kScanner ? 0 : 1;
      if (!views[k].empty()) continue;
      RenderOptions o;
      o.noise_seed = c;
      views[k] = r.render(rig.cameras[c], o, false).image;
      ++found;
    }
  }
};

const cv::Mat& view(int64_t which) {
  static StoreScene s;
  return s.views[which];
}

const char* viewName(int64_t which) {
  return which == 0 ? "scanner view" : "marker view";
}

size_t bytesOf(const cv::Mat& m) {
  return m.total() * m.elemSize();
}

// The anchor: one memcpy of the frame, timed in the same run as the work beside it.
double memcpySeconds(const cv::Mat& img) {
  std::vector<uint8_t> dst(bytesOf(img));
  return secondsPerCall(
      [&] {
        std::memcpy(dst.data(), img.data, dst.size());
        benchmark::DoNotOptimize(dst.data());
        benchmark::ClobberMemory();
      },
      100);
}

// A codec benchmark's counters: `ours` seconds a call on the frame `img` against a memcpy of it
// timed now, and the codec ratio of its bytes to `coded_bytes`.
void countBesideMemcpy(benchmark::State& state, const cv::Mat& img, double ours,
                       size_t coded_bytes) {
  const size_t n = bytesOf(img);
  const double copy = memcpySeconds(img);
  state.SetLabel(viewName(state.range(0)));
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations() * n));
  state.counters["ratio"] = static_cast<double>(n) / static_cast<double>(coded_bytes);
  state.counters["x_of_memcpy"] = ours / copy;
  state.counters["memcpy_us"] = copy * 1e6;
}

void BM_StoreMemcpy1600x1200(benchmark::State& state) {
  const cv::Mat& img = view(0);
  std::vector<uint8_t> dst(bytesOf(img));
  for (auto _ : state) {
    std::memcpy(dst.data(), img.data, dst.size());
    benchmark::DoNotOptimize(dst.data());
    benchmark::ClobberMemory();
  }
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations() * dst.size()));
}
BENCHMARK(BM_StoreMemcpy1600x1200)->Unit(benchmark::kMicrosecond)->UseRealTime();

void BM_StoreCrc32c1600x1200(benchmark::State& state) {
  const cv::Mat& img = view(0);
  const size_t n = bytesOf(img);
  for (auto _ : state)
    benchmark::DoNotOptimize(store::crc32c(img.data, n));
  const double ours =
      secondsPerCall([&] { benchmark::DoNotOptimize(store::crc32c(img.data, n)); }, 20);
  const double copy = memcpySeconds(img);
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations() * n));
  state.counters["x_of_memcpy"] = ours / copy;
  state.counters["memcpy_us"] = copy * 1e6;
}
BENCHMARK(BM_StoreCrc32c1600x1200)->Unit(benchmark::kMicrosecond)->UseRealTime();

void BM_StoreLz4Encode1600x1200(benchmark::State& state) {
  const cv::Mat& img = view(state.range(0));
  const size_t n = bytesOf(img);
  std::vector<uint8_t> out;
  auto encode = [&] {
    out.clear();
    store::encodePayload(store::Codec::kLz4, PixelFormat::kBayerRG8, img.cols, img.rows, img.data,
                         n, &out);
    benchmark::DoNotOptimize(out.data());
  };
  for (auto _ : state)
    encode();
  countBesideMemcpy(state, img, secondsPerCall(encode, 10), out.size());
}
BENCHMARK(BM_StoreLz4Encode1600x1200)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond)->UseRealTime();

void BM_StoreLz4Decode1600x1200(benchmark::State& state) {
  const cv::Mat& img = view(state.range(0));
  const size_t n = bytesOf(img);
  std::vector<uint8_t> payload;
  store::encodePayload(store::Codec::kLz4, PixelFormat::kBayerRG8, img.cols, img.rows, img.data, n,
                       &payload);
  store::RecordHeader h;
  h.format = PixelFormat::kBayerRG8;
  h.width = static_cast<uint32_t>(img.cols);
  h.height = static_cast<uint32_t>(img.rows);
  h.codec = store::Codec::kLz4;
  h.payload_bytes = payload.size();
  h.raw_bytes = n;
  h.record_bytes = store::recordBytes(payload.size());
  std::vector<uint8_t> pixels(n);
  auto decode = [&] {
    store::decodePayload(h, payload.data(), pixels.data());
    benchmark::DoNotOptimize(pixels.data());
  };
  decode();
  if (std::memcmp(pixels.data(), img.data, n) != 0) {
    state.SkipWithError("lz4 round trip differs from the frame");
    return;
  }
  for (auto _ : state)
    decode();
  countBesideMemcpy(state, img, secondsPerCall(decode, 20), payload.size());
}
BENCHMARK(BM_StoreLz4Decode1600x1200)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond)->UseRealTime();

}  // namespace
}  // namespace handscan::sim
