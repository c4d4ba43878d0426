#include "daemon/oneshot_stage.h"

#include <tbb/parallel_for.h>

#include <stdexcept>

#include "processing/oneshot/cross_check.h"

namespace handscan {

OneshotStage::OneshotStage(RigCalibration rig, RangeMeshOptions mesh)
    : rig_(std::move(rig)), mesh_(mesh) {
  for (size_t c = 0; c < rig_.cameras.size(); ++c)
    if (rig_.cameras[c].role == CameraRole::kScanner) {
      scanners_.push_back(c);
      DecodeOptions o;
      o.curve_map = true;  // for the cross-check
      decoders_.push_back(
          std::make_unique<StripeDecoder>(rig_.cameras[c], rig_.projector, pattern_, o));
    }
  if (scanners_.empty())
    throw std::runtime_error("the calibration has no camera with role: scanner");
}

std::shared_ptr<OneshotSetResult> OneshotStage::reuse() {
  MutexLock lock(pool_mutex_);
  // Only the pool holds it: no consumer can reach it again, so it is free to fill.
  for (auto& r : pool_)
    if (r.use_count() == 1) return r;
  if (pool_.size() < 8) return pool_.emplace_back(std::make_shared<OneshotSetResult>());
  return std::make_shared<OneshotSetResult>();  // all in use: a fresh one, not kept
}

void OneshotStage::process(const FrameSet& set, FrameSetResult& result) {
  const int64_t t0 = monotonicNowNs();
  std::shared_ptr<OneshotSetResult> out = reuse();
  out->views.resize(scanners_.size());
  for (auto& v : out->views) {
    v.camera = -1;
    v.decoded = false;
    v.decoded_px = 0;
    v.mesh = {};
  }
  tbb::parallel_for(size_t{0}, scanners_.size(), [&](size_t k) {
    const size_t c = scanners_[k];
    auto& v = out->views[k];
    v.camera = static_cast<int>(c);
    if (c >= set.frames.size()) return;
    const auto& f = set.frames[c];
    if (!f.buffer || f.status != FrameStatus::kOk) return;
    const PooledBuffer& b = *f.buffer.get();
    if (b.width != rig_.cameras[c].width || b.height != rig_.cameras[c].height) return;
    decoders_[k]->decode(b.data, b.width, b.height, b.format, &v.range);
    v.decoded = true;
  });
  // The views check each other's labels, then each is meshed.
  std::vector<const StripeDecoder*> decoders;
  std::vector<RangeImage*> ranges;
  for (size_t k = 0; k < scanners_.size(); ++k)
    if (out->views[k].decoded) {
      decoders.push_back(decoders_[k].get());
      ranges.push_back(&out->views[k].range);
    }
  crossCheck(decoders, ranges);
  tbb::parallel_for(size_t{0}, scanners_.size(), [&](size_t k) {
    auto& v = out->views[k];
    if (!v.decoded) return;
    v.decoded_px = cv::countNonZero(v.range.confidence);
    v.mesh = meshRangeImage(v.range, rig_.cameras[scanners_[k]], v.camera, mesh_);
  });
  out->ms = static_cast<float>((monotonicNowNs() - t0) / 1e6);
  result.oneshot = out;
}

}  // namespace handscan
