// The daemon's results as handscan.v1 messages: frame set results for WatchResults, a camera's
// frame as a JPEG preview, a set's fused one-shot mesh as PLY bytes.
#pragma once

#include <string>
#include <vector>

#include "core/calibration.h"
#include "daemon/frame_set_result.h"
#include "daemon/session.h"
#include "drivers/camera/camera_device.h"
#include "handscan/v1/results.pb.h"

namespace handscan::service {

struct ResultComponents {
  bool markers = true, segments = true, oneshot = true, cameras = false;
};

// \context Pure functions; safe from any thread.
void encodeResult(const FrameSetResult& r, const std::vector<std::string>& cameras,
                  const ResultComponents& components, v1::FrameSetResult* out);
// Demosaicked (Bayer) or as is (mono, RGB), scaled to at most `max_width` (0: full size).
v1::Preview encodePreview(const Session::LatestFrame& frame, int quality, int max_width);
// The views' meshes fused (range_mesh.h) with the rig's cameras, binary PLY.
v1::Mesh encodeMesh(const FrameSetResult& r, const std::vector<CameraCalibration>& cameras);

}  // namespace handscan::service
