#include "daemon/marker_stage.h"

#include <tbb/parallel_for.h>

namespace handscan {

MarkerStage::MarkerStage(RigCalibration rig, HandModel model, MarkerOptions options)
    : rig_(std::move(rig)),
      model_(std::move(model)),
      options_(options),
      triangulator_(rig_, options.triangulate) {
  Labeller check(model_, options_.label);  // fails now, not per set, without a reference pose
  auto names = std::make_shared<std::vector<std::string>>();
  for (const auto& seg : model_.segments())
    names->push_back(seg.name);
  names_ = std::move(names);
}

void MarkerStage::process(const FrameSet& set, FrameSetResult& result) {
  const int64_t t0 = monotonicNowNs();
  const size_t n = std::min(set.frames.size(), rig_.cameras.size());
  std::vector<std::vector<Blob2D>> blobs(rig_.cameras.size());
  tbb::parallel_for(size_t{0}, n, [&](size_t c) {
    const auto& f = set.frames[c];
    if (!f.buffer || f.status != FrameStatus::kOk) return;
    const PooledBuffer& b = *f.buffer.get();
    thread_local DetectScratch scratch;
    blobs[c] = detectMarkers(b.data, b.width, b.height, b.format, options_.detect, &scratch).blobs;
  });
  const std::vector<Marker3D> markers = triangulator_.solve(blobs);
  Labeller labeller(model_, options_.label);
  const Labelling labels = labeller.label(markers);
  auto out = std::make_shared<MarkerSetResult>();
  for (size_t i = 0; i < markers.size(); ++i)
    out->points.push_back({labels.segment[i], labels.marker[i], markers[i].position.cast<float>(),
                           static_cast<float>(markers[i].residual_px),
                           static_cast<int>(markers[i].views.size())});
  out->segments = labels.segments;
  out->segment_names = names_;
  out->ms = static_cast<float>((monotonicNowNs() - t0) / 1e6);
  result.markers = std::move(out);
}

}  // namespace handscan
