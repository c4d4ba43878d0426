#include "processing/markers/marker_pipeline.h"

#include <tbb/parallel_for.h>

namespace handscan {

MarkerPipeline::MarkerPipeline(const RigCalibration& rig, HandModel model, MarkerOptions options)
    : options_(options),
      triangulator_(rig, options.triangulate),
      labeller_(std::move(model), options.label) {}

MarkerFrame MarkerPipeline::process(const std::vector<MarkerImage>& images) {
  MarkerFrame out;
  const size_t n = triangulator_.rig().cameras.size();
  out.detections.resize(n);
  tbb::parallel_for(size_t{0}, std::min(n, images.size()), [&](size_t c) {
    const MarkerImage& im = images[c];
    if (!im.data) return;
    if (!options_.scanners_too && triangulator_.rig().cameras[c].role == CameraRole::kScanner)
      return;
    thread_local DetectScratch scratch;
    out.detections[c] =
        detectMarkers(im.data, im.width, im.height, im.format, options_.detect, &scratch);
  });
  std::vector<std::vector<Blob2D>> blobs(n);
  for (size_t c = 0; c < n; ++c)
    blobs[c] = out.detections[c].blobs;
  out.markers = triangulator_.solve(blobs, labeller_.predictedMarkers());
  out.labels = labeller_.label(out.markers);
  return out;
}

}  // namespace handscan
