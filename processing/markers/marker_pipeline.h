// The marker stage for one frame set: detection on every camera (in parallel), triangulation,
// labelling and segment motions. Stateful across frame sets (tracking and labelling follow the
// previous set), so one pipeline serves one stream of frame sets, in order.
#pragma once

#include <vector>

#include "core/calibration.h"
#include "core/hand_model.h"
#include "processing/markers/detect.h"
#include "processing/markers/labeller.h"
#include "processing/markers/triangulate.h"

namespace handscan {

struct MarkerImage {
  const uint8_t* data = nullptr;  // nullptr: the camera delivered nothing for this set
  int width = 0, height = 0;
  PixelFormat format = PixelFormat::kBayerRG8;
};

struct MarkerOptions {
  DetectOptions detect;
  TriangulateOptions triangulate;
  LabelOptions label;
  bool scanners_too = true;  // scanner cameras also see the markers
};

struct MarkerFrame {
  std::vector<Detections> detections;  // per camera
  std::vector<Marker3D> markers;
  Labelling labels;
};

// Detection on every camera of `rig` in parallel (`images[c]` for camera c; those without data,
// and scanners unless options.scanners_too, give no detections).
std::vector<Detections> detectAll(const RigCalibration& rig, const std::vector<MarkerImage>& images,
                                  const MarkerOptions& options);

class MarkerPipeline {
 public:
  // Throws HandModelError when the model has no reference pose.
  MarkerPipeline(const RigCalibration& rig, HandModel model, MarkerOptions options = {});
  // `images[c]` for camera c of the rig.
  MarkerFrame process(const std::vector<MarkerImage>& images);
  const RigCalibration& rig() const { return triangulator_.rig(); }
  const HandModel& model() const { return labeller_.model(); }

 private:
  MarkerOptions options_;
  Triangulator triangulator_;
  Labeller labeller_;
};

}  // namespace handscan
