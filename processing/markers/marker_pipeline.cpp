#include "processing/markers/marker_pipeline.h"

#include <tbb/parallel_for.h>

namespace handscan {

MarkerPipeline::MarkerPipeline(const RigCalibration& rig, HandModel model, MarkerOptions options)
    : options_(options),
      triangulator_(rig, options.triangulate),
      labeller_(std::move(model), options.label) {}

std::vector<Detections> detectAll(const RigCalibration& rig, const std::vector<MarkerImage>& images,
                                  const MarkerOptions& options) {
  const size_t n = rig.cameras.size();
  std::vector<Detections> out(n);
  tbb::parallel_for(size_t{0}, std::min(n, images.size()), [&](size_t c) {
    const MarkerImage& im = images[c];
    if (!im.data) return;
    if (!options.scanners_too && rig.cameras[c].role == CameraRole::kScanner) return;
    thread_local DetectScratch scratch;
    out[c] = detectMarkers(im.data, im.width, im.height, im.format, options.detect, &scratch);
  });
  return out;
}

MarkerFrame MarkerPipeline::process(const std::vector<MarkerImage>& images) {
  MarkerFrame out;
  out.detections = detectAll(triangulator_.rig(), images, options_);
  std::vector<std::vector<Blob2D>> blobs;
  for (const auto& d : out.detections)
    blobs.push_back(d.blobs);
  out.markers = triangulator_.solve(blobs, labeller_.predictedMarkers());
  out.labels = labeller_.label(out.markers);
  return out;
}

}  // namespace handscan
