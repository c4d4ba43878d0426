// Builds the devices a configuration names: cameras, the trigger line, the simulated rig.
#pragma once

#include <memory>
#include <vector>

#include "daemon/daemon_config.h"
#include "drivers/camera/camera_device.h"
#include "drivers/camera/sim/sim_camera.h"
#include "drivers/trigger/trigger_line.h"

namespace handscan {

struct RigDevices {
  std::shared_ptr<const SimFrameSource> sim_source;
  std::unique_ptr<SimCameraHost> sim_host;
  std::vector<std::unique_ptr<CameraDevice>> cameras;  // in config order
  std::unique_ptr<TriggerLine> trigger;
  // Destroy cameras before the host that delivers their frames.
  ~RigDevices() {
    trigger.reset();
    cameras.clear();
    sim_host.reset();
  }
};

// Throws ConfigError naming the key when a device cannot be made.
std::unique_ptr<RigDevices> buildRig(DaemonConfig& config);

}  // namespace handscan
