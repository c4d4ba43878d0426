// Marker detection on one rendered 1600×1200 BayerRG8 view of the hand (one thread), beside the
// OpenCV baseline (threshold + connectedComponentsWithStats) and a plain streaming read of the
// same frame, measured in the same run; and the whole marker stage on a 39-camera frame set.
// The one-shot decoder on the same rendered frame set: one scanner view on one thread (beside
// the streaming read of that view), and the 10 scanner views of a set in parallel.
#include <benchmark/benchmark.h>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>

#include <chrono>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#ifdef __SSE2__
#include <emmintrin.h>
#endif

#include "daemon/service/result_encoding.h"
#include "processing/markers/marker_pipeline.h"
#include "processing/oneshot/cross_check.h"
#include "processing/oneshot/decode.h"
#include "tests/bench/hand_scene.h"

namespace handscan::sim {
namespace {

struct MarkerScene : HandScene {
  MarkerScene() : HandScene(0) {}
  std::vector<cv::Mat> views;  // rendered on first use

  const std::vector<cv::Mat>& allViews() {
    if (!views.empty()) return views;
    SceneRenderer r;
    setUp(r, skin.pose(pose));
    views.resize(rig.cameras.size());
    for (size_t c = 0; c < rig.cameras.size(); ++c) {
      RenderOptions o;
      o.noise_seed = c;
      views[c] = r.render(rig.cameras[c], o, false).image;
    }
    return views;
  }
  // The marker camera whose view holds the most markers.
  const cv::Mat& busiest() {
    const auto& v = allViews();
    size_t best = 0, most = 0;
    for (size_t c = 0; c < v.size(); ++c) {
      const size_t n =
          detectMarkers(v[c].data, v[c].cols, v[c].rows, PixelFormat::kBayerRG8, {}).blobs.size();
      if (n > most) most = n, best = c;
    }
    return v[best];
  }
};

MarkerScene& scene() {
  static MarkerScene s;
  return s;
}

uint64_t streamingRead(const cv::Mat& img) {
  const auto* p = img.data;
  const size_t n = img.total();
  uint64_t sum = 0;
  size_t i = 0;
#ifdef __SSE2__
  __m128i acc = _mm_setzero_si128();
  for (; i + 16 <= n; i += 16)
    acc = _mm_add_epi64(acc, _mm_sad_epu8(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p + i)),
                                          _mm_setzero_si128()));
  sum = static_cast<uint64_t>(_mm_cvtsi128_si64(acc)) +
        static_cast<uint64_t>(_mm_cvtsi128_si64(_mm_unpackhi_epi64(acc, acc)));
#endif
  for (; i < n; ++i)
    sum += p[i];
  return sum;
}

int openCvBaseline(const cv::Mat& img, cv::Mat& bin, cv::Mat& labels, cv::Mat& stats,
                   cv::Mat& centroids) {
  cv::threshold(img, bin, 128, 255, cv::THRESH_BINARY);
  return cv::connectedComponentsWithStats(bin, labels, stats, centroids, 8, CV_32S);
}

// The detector; its counters give the ratios to the two anchors, timed in the same run.
void BM_MarkerDetect1600x1200(benchmark::State& state) {
  const cv::Mat& img = scene().busiest();
  DetectScratch scratch;
  size_t blobs = 0;
  for (auto _ : state) {
    const Detections d =
        detectMarkers(img.data, img.cols, img.rows, PixelFormat::kBayerRG8, {}, &scratch);
    blobs = d.blobs.size();
    benchmark::DoNotOptimize(d.blobs.data());
  }
  const double ours = secondsPerCall(
      [&] {
        benchmark::DoNotOptimize(
            detectMarkers(img.data, img.cols, img.rows, PixelFormat::kBayerRG8, {}, &scratch));
      },
      50);
  cv::Mat bin, labels, stats, centroids;
  const double cvs = secondsPerCall(
      [&] { benchmark::DoNotOptimize(openCvBaseline(img, bin, labels, stats, centroids)); }, 20);
  const double read = secondsPerCall([&] { benchmark::DoNotOptimize(streamingRead(img)); }, 200);
  state.counters["markers"] = static_cast<double>(blobs);
  state.counters["x_faster_than_opencv"] = cvs / ours;
  state.counters["x_of_streaming_read"] = ours / read;
  state.counters["opencv_ms"] = cvs * 1e3;
  state.counters["read_ms"] = read * 1e3;
}
BENCHMARK(BM_MarkerDetect1600x1200)->Unit(benchmark::kMicrosecond)->UseRealTime();

void BM_OpenCvThresholdConnectedComponents1600x1200(benchmark::State& state) {
  const cv::Mat& img = scene().busiest();
  cv::Mat bin, labels, stats, centroids;
  for (auto _ : state)
    benchmark::DoNotOptimize(openCvBaseline(img, bin, labels, stats, centroids));
}
BENCHMARK(BM_OpenCvThresholdConnectedComponents1600x1200)
    ->Unit(benchmark::kMicrosecond)
    ->UseRealTime();

void BM_StreamingRead1600x1200(benchmark::State& state) {
  const cv::Mat& img = scene().busiest();
  for (auto _ : state)
    benchmark::DoNotOptimize(streamingRead(img));
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations() * img.total()));
}
BENCHMARK(BM_StreamingRead1600x1200)->Unit(benchmark::kMicrosecond)->UseRealTime();

// The whole marker stage (detection on 39 cameras in parallel, triangulation, labelling, fits)
// per frame set; Arg: worker threads.
void BM_MarkerStage39Cameras(benchmark::State& state) {
  MarkerScene& s = scene();
  const auto& views = s.allViews();
  tbb::global_control threads(tbb::global_control::max_allowed_parallelism,
                              static_cast<size_t>(state.range(0)));
  MarkerPipeline pipeline(s.rig, s.skin.handModel());
  std::vector<MarkerImage> in;
  for (const auto& v : views)
    in.push_back({v.data, v.cols, v.rows, PixelFormat::kBayerRG8});
  size_t labelled = 0;
  for (auto _ : state) {
    const MarkerFrame f = pipeline.process(in);
    labelled = static_cast<size_t>(std::count_if(f.labels.segment.begin(), f.labels.segment.end(),
                                                 [](int x) { return x >= 0; }));
  }
  state.counters["labelled"] = static_cast<double>(labelled);
}
BENCHMARK(BM_MarkerStage39Cameras)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();

std::vector<size_t> scanners(const RigCalibration& rig) {
  std::vector<size_t> s;
  for (size_t c = 0; c < rig.cameras.size(); ++c)
    if (rig.cameras[c].role == CameraRole::kScanner) s.push_back(c);
  return s;
}

void BM_OneshotDecode1600x1200(benchmark::State& state) {
  MarkerScene& s = scene();
  const auto& views = s.allViews();
  // The scanner view with the most decoded pixels.
  size_t cam = 0, most = 0;
  for (size_t c : scanners(s.rig)) {
    const RangeImage r =
        decodeStripes(views[c].data, views[c].cols, views[c].rows, PixelFormat::kBayerRG8,
                      s.rig.cameras[c], s.rig.projector, s.pattern);
    const auto n = static_cast<size_t>(cv::countNonZero(r.confidence));
    if (n > most) most = n, cam = c;
  }
  const cv::Mat& img = views[cam];
  const StripeDecoder decoder(s.rig.cameras[cam], s.rig.projector, s.pattern);
  RangeImage out;
  for (auto _ : state) {
    decoder.decode(img.data, img.cols, img.rows, PixelFormat::kBayerRG8, &out);
    benchmark::DoNotOptimize(out.depth.data);
  }
  const double ours = secondsPerCall(
      [&] { decoder.decode(img.data, img.cols, img.rows, PixelFormat::kBayerRG8, &out); }, 20);
  const double read = secondsPerCall([&] { benchmark::DoNotOptimize(streamingRead(img)); }, 200);
  state.counters["decoded_px"] = static_cast<double>(most);
  state.counters["x_of_streaming_read"] = ours / read;
  state.counters["read_ms"] = read * 1e3;
}
BENCHMARK(BM_OneshotDecode1600x1200)->Unit(benchmark::kMillisecond)->UseRealTime();

// The 10 scanner views of a frame set, decoded in parallel; Arg: worker threads. With
// `cross_check`, then the cross-check between them (curve rejection, labels from the other
// views, free-space carving), as the daemon's oneshot stage and `handscan process` run it.
void oneshotSet(benchmark::State& state, bool cross_check) {
  MarkerScene& s = scene();
  const auto& views = s.allViews();
  tbb::global_control threads(tbb::global_control::max_allowed_parallelism,
                              static_cast<size_t>(state.range(0)));
  const std::vector<size_t> cams = scanners(s.rig);
  DecodeOptions o;
  o.curve_map = cross_check;
  std::vector<std::unique_ptr<StripeDecoder>> decoders;
  std::vector<const StripeDecoder*> const_decoders;
  for (size_t c : cams) {
    decoders.push_back(
        std::make_unique<StripeDecoder>(s.rig.cameras[c], s.rig.projector, s.pattern, o));
    const_decoders.push_back(decoders.back().get());
  }
  std::vector<RangeImage> out(cams.size());
  std::vector<RangeImage*> ranges;
  for (auto& r : out)
    ranges.push_back(&r);
  double check_s = 0;
  for (auto _ : state) {
    tbb::parallel_for(size_t{0}, cams.size(), [&](size_t k) {
      const cv::Mat& img = views[cams[k]];
      decoders[k]->decode(img.data, img.cols, img.rows, PixelFormat::kBayerRG8, &out[k]);
    });
    if (!cross_check) continue;
    const auto t0 = std::chrono::steady_clock::now();
    benchmark::DoNotOptimize(crossCheck(const_decoders, ranges));
    check_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }
  state.counters["views"] = static_cast<double>(cams.size());
  if (cross_check)
    state.counters["cross_check_ms"] = 1e3 * check_s / static_cast<double>(state.iterations());
}

void BM_OneshotDecode10Scanners(benchmark::State& state) {
  oneshotSet(state, false);
}
BENCHMARK(BM_OneshotDecode10Scanners)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_OneshotSetWithCrossCheck(benchmark::State& state) {
  oneshotSet(state, true);
}
BENCHMARK(BM_OneshotSetWithCrossCheck)
    ->Arg(1)
    ->Arg(2)
    ->Iterations(4)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// The web page's camera grid (docs/web.md) for one refresh of the 39 rendered views: the
// page's way, one JPEG per camera 160 px wide at quality 70 (the service's encodePreview, with
// its demosaic and resize), beside one composite JPEG of the same 39 thumbnails in an 8 × 5
// grid. Counters: the bytes a viewer fetches per refresh, each way.
void BM_CameraGridPerCameraJpegs(benchmark::State& state) {
  const auto& views = scene().allViews();
  size_t bytes = 0;
  for (auto _ : state) {
    bytes = 0;
    for (const cv::Mat& v : views) {
      Session::LatestFrame f;
      f.pixels.assign(v.data, v.data + v.total());
      f.width = v.cols;
      f.height = v.rows;
      bytes += service::encodePreview(f, 70, 160).jpeg().size();
    }
  }
  state.counters["bytes_per_refresh"] = static_cast<double>(bytes);
  state.counters["bytes_per_camera"] =
      static_cast<double>(bytes) / static_cast<double>(views.size());
}
BENCHMARK(BM_CameraGridPerCameraJpegs)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_CameraGridCompositeJpeg(benchmark::State& state) {
  const auto& views = scene().allViews();
  constexpr int kColumns = 8, kWidth = 160;
  const int h = views.front().rows * kWidth / views.front().cols;
  const int rows = static_cast<int>((views.size() + kColumns - 1) / kColumns);
  size_t bytes = 0;
  for (auto _ : state) {
    cv::Mat grid(rows * h, kColumns * kWidth, CV_8UC3, cv::Scalar::all(0)), bgr;
    for (size_t c = 0; c < views.size(); ++c) {
      cv::cvtColor(views[c], bgr, cv::COLOR_BayerBG2BGR);
      const int i = static_cast<int>(c);
      cv::resize(bgr, grid(cv::Rect(i % kColumns * kWidth, i / kColumns * h, kWidth, h)),
                 cv::Size(kWidth, h), 0, 0, cv::INTER_AREA);
    }
    std::vector<uchar> jpeg;
    cv::imencode(".jpg", grid, jpeg, {cv::IMWRITE_JPEG_QUALITY, 70});
    bytes = jpeg.size();
  }
  state.counters["bytes_per_refresh"] = static_cast<double>(bytes);
  state.counters["bytes_per_camera"] =
      static_cast<double>(bytes) / static_cast<double>(views.size());
}
BENCHMARK(BM_CameraGridCompositeJpeg)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace handscan::sim
