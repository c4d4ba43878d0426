#include "daemon/marker_stage.h"

namespace handscan {

MarkerStage::MarkerStage(RigCalibration rig, HandModel model, MarkerOptions options)
    : rig_(std::move(rig)),
      options_(options),
      triangulator_(rig_, options.triangulate),
      prototype_(std::move(model), options.label) {
  auto names = std::make_shared<std::vector<std::string>>();
  for (const auto& seg : prototype_.model().segments())
    names->push_back(seg.name);
  names_ = std::move(names);
}

void MarkerStage::process(const FrameSet& set, FrameSetResult& result) {
  const int64_t t0 = monotonicNowNs();
  std::vector<MarkerImage> images(set.frames.size());
  for (size_t c = 0; c < set.frames.size(); ++c) {
    const auto& f = set.frames[c];
    if (!f.buffer || f.status != FrameStatus::kOk) continue;
    const PooledBuffer& b = *f.buffer.get();
    images[c] = {b.data, b.width, b.height, b.format};
  }
  std::vector<std::vector<Blob2D>> blobs;
  for (auto& d : detectAll(rig_, images, options_))
    blobs.push_back(std::move(d.blobs));
  const std::vector<Marker3D> markers = triangulator_.solve(blobs);
  Labeller labeller = prototype_;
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
