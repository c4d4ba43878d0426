// Writes a simulated clip: calibration, hand model, rendered frames and ground truth.
// Layout and formats: docs/sim.md.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>

#include "simulator/renderer.h"
#include "simulator/skin.h"

namespace YAML {
class Emitter;
}

namespace handscan::sim {

// The physical models (PhysicalModels, simulator/effects.h, docs/sim.md "Effects"): applyPreset
// and setEffect set them.
struct ClipOptions : PhysicalModels {
  std::filesystem::path out;
  int poses = 20;
  int width = 1600;
  int height = 1200;
  int cameras = 39;
  uint64_t seed = 1;
  std::string motion = "mixed";
  int detail = 2;
  double marker_radius_mm = 2.0;
  PixelFormat format = PixelFormat::kBayerRG8;
  RenderEffects effects;
  std::string preset = "ideal";
  bool surface_truth = true;  // truth/surface/pose_NNNN.ply
  bool unlit = false;         // also frames with the projector off (cam_NN_unlit.png)
  bool force = false;         // replace an existing clip at `out`
};

struct ClipProgress {
  std::string stage;  // "mesh", "render"
  int done = 0;
  int total = 0;
  double seconds = 0;
};

struct ClipSummary {
  std::filesystem::path dir;
  int poses = 0;
  int cameras = 0;
  int scanners = 0;
  int markers = 0;
  size_t triangles = 0;
  size_t files = 0;
  uint64_t rays = 0;
  double seconds = 0;
  double max_deform_mm = 0;
};

// Renders into a temporary folder beside `out` and renames it into place when complete, so
// an interrupted run never leaves a half clip under the requested name. Throws
// std::invalid_argument (naming the option) for bad options, std::runtime_error for I/O.
// `pose_NNNN`: the folder of one pose under frames/ and truth/{depth,lit}/ (docs/sim.md).
std::string poseDir(int pose);

// A frame as clips store it: PNG, fast compression. Throws std::runtime_error naming the file.
void writeFramePng(const std::filesystem::path& path, const cv::Mat& image);

// Throws std::invalid_argument naming --width, --height or --cameras when out of range.
void checkCameraOptions(int width, int height, int cameras);

// The presets: "ideal" (the simple effects only: constant blurs, Gaussian noise) and
// "realistic" (also the lens, the skin's scattering, the sensor, the projector, the room's
// light, the motion during the exposure, the skin's surface (highlights, melanin, hair,
// creases) and its deformation at a real hand's size, with
// effects.h's values).
// Throws std::invalid_argument naming --preset for another name.
void applyPreset(ClipOptions& o, const std::string& preset);
// Switches one effect on or off by its name: the simple ones (projector shadows
// foreshortening ambient markers albedo subsurface defocus noise) and the models (lens scatter
// sensor projection room motion_blur deformation surface; on: effects.h's values). Throws
// std::invalid_argument naming `option` for another.
void setEffect(ClipOptions& o, const std::string& name, bool on, const std::string& option);
// The names setEffect takes, space-separated.
std::string effectNames();
// clip.yaml's `models`: each physical model's values, ~ for one that was off.
void writePhysicalModels(YAML::Emitter& y, const PhysicalModels& models);
// Camera c's thin-prism direction (radians, LensModel::thin_prism_angle): a function of the
// seed and the camera, the same in a clip and a calibration clip of that seed.
double thinPrismAngle(uint64_t seed, size_t camera);

// How far the scene moves during one exposure (MotionBlur, SceneRenderer::setMotion): from
// `from` towards `to` (the next pose; the one before when `backwards`), scaled so that the
// vertices' RMS travel is speed_mm_s over exposure_ms; the markers by the same scale.
struct ExposureMotion {
  std::vector<Eigen::Vector3f> vertices;
  std::vector<Eigen::Vector3f> markers;
};
ExposureMotion exposureMotion(const MotionBlur& mb, const PosedSkin& from, const PosedSkin& to,
                              const std::vector<MarkerDisk>& disks_from,
                              const std::vector<MarkerDisk>& disks_to, bool backwards);

ClipSummary generateClip(const ClipOptions& options,
                         const std::function<void(const ClipProgress&)>& progress = {});

// One picture of all views of one pose, demosaicked and labelled, for people to look at.
// Returns the number of views placed.
int writeContactSheet(const std::filesystem::path& clip, int pose,
                      const std::filesystem::path& out_png, int tile_width = 400);

// Demosaics a BayerRG8 frame (R at (0,0)) to BGR; passes colour frames through.
cv::Mat toBgr(const cv::Mat& frame);

}  // namespace handscan::sim
