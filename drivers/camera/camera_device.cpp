#include "drivers/camera/camera_device.h"

#include "core/enum_names.h"

namespace handscan {

constexpr EnumName<CameraState> kCameraStateNames[] = {{CameraState::kClosed, "closed"},
                                                       {CameraState::kOpen, "open"},
                                                       {CameraState::kStreaming, "streaming"},
                                                       {CameraState::kLost, "lost"}};

const char* toString(CameraState s) {
  return nameIn(kCameraStateNames, s);
}

constexpr EnumName<TriggerSource> kTriggerSourceNames[] = {{TriggerSource::kLine, "line"},
                                                           {TriggerSource::kSoftware, "software"},
                                                           {TriggerSource::kFreeRun, "free-run"}};

const char* toString(TriggerSource s) {
  return nameIn(kTriggerSourceNames, s);
}

}  // namespace handscan
