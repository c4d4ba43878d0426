#include "drivers/camera/camera_device.h"

namespace handscan {

const char* toString(CameraState s) {
  switch (s) {
    case CameraState::kClosed:
      return "closed";
    case CameraState::kOpen:
      return "open";
    case CameraState::kStreaming:
      return "streaming";
    case CameraState::kLost:
      return "lost";
  }
  return "?";
}

const char* toString(TriggerSource s) {
  switch (s) {
    case TriggerSource::kLine:
      return "line";
    case TriggerSource::kSoftware:
      return "software";
    case TriggerSource::kFreeRun:
      return "free-run";
  }
  return "?";
}

}  // namespace handscan
