// handscand's configuration (YAML). Every error names the key and the value.
#pragma once

#include <filesystem>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/calibration.h"
#include "daemon/trigger_scheduler.h"
#include "drivers/camera/camera_device.h"
#include "drivers/camera/sim/sim_camera.h"
#include "drivers/trigger/gpiod/gpiod_options.h"
#include "store/record.h"

namespace handscan {

class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct CameraEntry {
  CameraConfig config;
  std::string driver = "sim";  // sim | aravis
  CameraRole role = CameraRole::kMarker;
  SimFaults faults;  // sim driver only
};

// The gRPC service (docs/service.md): where it listens and who may call it.
struct ServiceConfig {
  // unix:PATH (mode 0660, group socket_group) or HOST:PORT (TLS and tokens required).
  std::string listen = "unix:/run/handscan/handscand.sock";
  std::string socket_group = "handscan";  // a group that does not exist: left as it is, warned
  std::filesystem::path tls_cert, tls_key;
  std::filesystem::path tls_client_ca;  // set: clients must present a certificate it signed
  std::filesystem::path tokens;         // hashed bearer tokens (deploy/make-credentials.sh)
  std::string metrics;                  // HOST:PORT of the Prometheus page, empty: off
  std::string
      web;  // HOST:PORT of the web page (docs/web.md), empty: off; not loopback: TLS + tokens
  int max_streams = 16;  // WatchStatus + WatchResults at once
};

struct DaemonConfig {
  std::filesystem::path source;  // the file it came from
  std::filesystem::path storage_root = "/var/lib/handscan";
  std::filesystem::path calibration;  // rig.yaml copied into each session (optional)
  // The session store (docs/session-format.md): where frames go and how.
  std::vector<std::filesystem::path> store_roots;  // further roots beside storage.root
  store::Codec store_codec = store::Codec::kRaw;
  uint64_t store_segment_mb = 1024;
  uint64_t store_budget_mb = 2048;  // frames held waiting for the disks
  int store_compress_threads = 0;   // lz4: 0 = one per core
  bool store_direct_io = true;
  int store_sync_ms = 1000;
  // Trigger: sim (in-process to the sim cameras), wire (Unix datagram socket to a simrig),
  // gpiod (real GPIO lines), software (TriggerSoftware to each camera over the network).
  std::string trigger_driver = "sim";
  std::string wire_socket = "/run/handscan/trigger.sock";
  int64_t sim_trigger_cut_from = -1, sim_trigger_cut_until = -1;  // SimTriggerLine's fault
  GpiodOptions gpiod;
  ProjectorMode projector = ProjectorMode::kStrobed;
  int projector_every = 1;
  // The simulated rig (sim cameras).
  std::filesystem::path sim_clip;  // empty: synthetic frames
  int sim_poses = 4;
  bool sim_poses_set = false;  // sim.poses given: a clip with fewer is warned of
  SimLink sim_link = SimLink::kGigE;
  double sim_readout_us = 1000;
  int sim_width = 640, sim_height = 480;  // synthetic frames only
  // Pipeline.
  size_t threads = 2;
  size_t max_in_flight = 16;
  int set_timeout_ms = 200;
  size_t ring_capacity = 64;
  bool realtime = true;
  int arm_ms = 200;  // streaming cameras settle this long before the first pulse
  // Processing stages, in order: frame-stats, markers.
  std::vector<std::string> stages = {"frame-stats"};
  // The marker stage's hand model (hand.yaml with the reference pose); empty: the sim clip's.
  std::filesystem::path hand_model;
  ServiceConfig service;
  std::vector<CameraEntry> cameras;
  bool cameras_from_clip = false;  // one sim camera per camera of the clip's rig.yaml
  CameraEntry camera_prototype;    // their settings
};

// The calibration and the hand model the processing stages use: configured, or the sim clip's;
// empty when neither is known.
std::filesystem::path calibrationPath(const DaemonConfig& config);
std::filesystem::path handModelPath(const DaemonConfig& config);

// One camera's link (bits/s; 0: none): the simulated link for sim cameras, 1 Gb/s GigE Vision.
double cameraLinkBitsPerSecond(const DaemonConfig& config, const CameraEntry& camera);

// Throws ConfigError("FILE: key: what (got VALUE)").
DaemonConfig loadDaemonConfig(const std::filesystem::path& path);
// Fills `cameras` from the clip's rig.yaml when the config says `cameras: {from_clip: true}`.
void camerasFromClip(DaemonConfig& config);

}  // namespace handscan
