#include "daemon/rig_factory.h"

#include <spdlog/spdlog.h>

#include "drivers/trigger/software_trigger_line.h"
#include "drivers/trigger/wire_trigger_line.h"
#ifdef HANDSCAN_HAVE_GPIOD
#include "drivers/trigger/gpiod/gpiod_trigger_line.h"
#endif
#ifdef HANDSCAN_HAVE_ARAVIS
#include "drivers/camera/aravis/aravis_camera.h"
#endif

namespace handscan {

std::unique_ptr<RigDevices> buildRig(DaemonConfig& cfg) {
  auto rig = std::make_unique<RigDevices>();
  const std::string file = cfg.source.string();
  if (cfg.cameras_from_clip) {
    if (cfg.sim_clip.empty())
      throw ConfigError(file + ": sim.clip: required when cameras come from_clip");
    camerasFromClip(cfg);
  }
  if (cfg.cameras.empty()) throw ConfigError(file + ": cameras: none configured");
  bool any_sim = false;
  for (const auto& e : cfg.cameras)
    any_sim = any_sim || e.driver == "sim";
  if (any_sim) {
    std::vector<std::string> names;
    for (const auto& e : cfg.cameras)
      names.push_back(e.config.name);
    try {
      if (cfg.sim_clip.empty())
        rig->sim_source =
            std::make_shared<SimFrameSource>(static_cast<int>(cfg.cameras.size()), cfg.sim_width,
                                             cfg.sim_height, PixelFormat::kBayerRG8);
      else
        rig->sim_source = std::make_shared<SimFrameSource>(cfg.sim_clip, names, cfg.sim_poses);
    } catch (const std::runtime_error& e) {
      throw ConfigError(file + ": sim.clip: " + e.what());
    }
    // sim.poses is the most served (deploy/sim-rig.yaml says 4 for any clip): fewer is said.
    if (cfg.sim_poses_set && !cfg.sim_clip.empty() && rig->sim_source->poses() < cfg.sim_poses)
      spdlog::warn("{}: sim.poses: {} but the clip {} has {} poses: the cameras serve {}", file,
                   cfg.sim_poses, cfg.sim_clip.string(), rig->sim_source->poses(),
                   rig->sim_source->poses());
    const bool dark_triggers =
        cfg.projector == ProjectorMode::kOff ||
        (cfg.projector == ProjectorMode::kEveryNth && cfg.projector_every > 1);
    if (!cfg.sim_clip.empty() && !rig->sim_source->hasUnlit() && dark_triggers)
      spdlog::warn(
          "{}: sim.clip {} has no unlit frames (handscan sim generate --unlit): the sim "
          "cameras show the pattern even when the projector was not lit",
          file, cfg.sim_clip.string());
    rig->sim_host =
        std::make_unique<SimCameraHost>(rig->sim_source, cfg.sim_link, cfg.sim_readout_us);
  }
  for (size_t i = 0; i < cfg.cameras.size(); ++i) {
    const CameraEntry& e = cfg.cameras[i];
    if (e.driver == "sim") {
      auto cam = std::make_unique<SimCamera>(rig->sim_host.get(), static_cast<int>(i), e.config.id,
                                             e.faults);
      rig->sim_host->add(cam.get());
      rig->cameras.push_back(std::move(cam));
    } else {
#ifdef HANDSCAN_HAVE_ARAVIS
      rig->cameras.push_back(std::make_unique<AravisCamera>(e.config.id));
#else
      throw ConfigError(file + ": cameras[" + std::to_string(i) +
                        "].driver: aravis is not built in");
#endif
    }
  }
  if (cfg.trigger_driver == "sim") {
    if (!rig->sim_host) throw ConfigError(file + ": trigger.driver: sim needs sim cameras");
    rig->trigger = std::make_unique<SimTriggerLine>(rig->sim_host.get(), cfg.sim_trigger_cut_from,
                                                    cfg.sim_trigger_cut_until);
  } else if (cfg.trigger_driver == "wire") {
    rig->trigger = std::make_unique<WireTriggerLine>(cfg.wire_socket);
  } else if (cfg.trigger_driver == "software") {
    std::vector<CameraDevice*> cams;
    for (auto& c : rig->cameras)
      cams.push_back(c.get());
    rig->trigger = std::make_unique<SoftwareTriggerLine>(cams);
  } else {
#ifdef HANDSCAN_HAVE_GPIOD
    try {
      rig->trigger = std::make_unique<GpiodTriggerLine>(cfg.gpiod);
    } catch (const std::runtime_error& e) {
      throw ConfigError(file + ": trigger: " + e.what());
    }
#else
    throw ConfigError(file + ": trigger.driver: gpiod is not built in");
#endif
  }
  return rig;
}

}  // namespace handscan
