// Ray-cast rendering (Embree, rows in parallel with oneTBB) of what each camera of the rig
// records: projector pattern with shadows, green marker dots, dim ambient light, skin albedo,
// subsurface and defocus blur, sensor noise, Bayer mosaic, and the physical models of
// effects.h. Each effect can be switched off.
#pragma once

#include <memory>
#include <opencv2/core.hpp>
#include <vector>

#include "core/calibration.h"
#include "core/frame.h"
#include "core/mesh.h"
#include "processing/oneshot/pattern/stripe_pattern.h"
#include "simulator/effects.h"

namespace handscan::sim {

class SkinDetail;

struct RenderEffects {
  bool projector = true;         // the stripe pattern
  bool shadows = true;           // projector shadows (a ray to the projector per lit point)
  bool foreshortening = true;    // Lambert falloff of projector light with incidence angle
  bool ambient = true;           // dim black-light ambient term
  bool markers = true;           // green fluorescent marker disks
  bool albedo_variation = true;  // skin albedo varies smoothly over the surface
  bool subsurface = true;        // stripe blur from light travelling under the skin
  bool defocus = true;           // lens blur of the whole image
  bool noise = true;             // shot and read noise
};

// The physical models (simulator/effects.h, PhysicalModels) each stand in for the constant
// below that they model when set: the lens for defocus_sigma_px, the scattering for
// subsurface_sigma_px, the sensor for shot_noise and read_noise_dn. The projector model changes
// how the pattern is cast (RenderEffects::projector still switches it), the room's light adds to
// the ambient term, the motion blur needs the scene's displacements (SceneRenderer::setMotion).
// The `ideal` preset sets none.
struct RenderOptions : PhysicalModels {
  RenderEffects effects;
  PixelFormat format = PixelFormat::kBayerRG8;
  bool projector_on = true;  // whether the projector was lit for this exposure
  double exposure = 1.0;     // gain from linear radiance to DN/255
  double subsurface_sigma_px = 0.9;
  double defocus_sigma_px = 0.5;
  double read_noise_dn = 1.5;
  double shot_noise = 0.1;  // DN variance per DN of signal
  uint64_t noise_seed = 0;
  // With motion_blur, this camera's trigger jitter: its exposure starts late by this fraction.
  double exposure_offset = 0;
};

// A marker: a flat fluorescent disk (world coordinates, mm) that glows green.
struct MarkerDisk {
  Eigen::Vector3f center;
  Eigen::Vector3f normal;  // unit, outwards
  float radius = 2.f;
};

struct RenderedView {
  cv::Mat image;      // CV_8UC1 BayerRG8 (R at (0,0)), or CV_8UC3 in BGR order for RGB8
  cv::Mat depth;      // CV_32F: z in the camera frame (mm), NaN where no surface; when asked
  cv::Mat lit;        // CV_8U: 255 where the visible surface is inside the projector's light
                      // and not in its shadow; when asked
  uint64_t rays = 0;  // primary + shadow rays cast
};

// The sensor: lens defocus, linear radiance (CV_32FC3, BGR, 1 = full scale at exposure 1) to
// DN with shot and read noise, 8 bits, then the colour filter array of `o.format`. Uses
// o.effects.defocus (the constant blur, unless o.lens stands for it: the lens needs the depth,
// render() applies it), o.effects.noise, and o.sensor when set.
cv::Mat exposeSensor(cv::Mat radiance, const RenderOptions& o);

// Owns an Embree device and one scene. setScene() is not thread-safe; render() and visible()
// are thread-safe between setScene() calls (render() itself uses all cores through oneTBB).
class SceneRenderer {
 public:
  SceneRenderer();
  ~SceneRenderer();
  SceneRenderer(const SceneRenderer&) = delete;
  SceneRenderer& operator=(const SceneRenderer&) = delete;

  // `reference_positions` (per vertex, where the albedo texture is looked up, so that it moves
  // with the skin) may equal mesh.vertices. Marker disks are added as geometry of their own.
  void setScene(const TriangleMesh& mesh, const std::vector<Eigen::Vector3f>& normals,
                const std::vector<Eigen::Vector3f>& reference_positions,
                const std::vector<MarkerDisk>& markers);
  // How far each vertex of the scene's mesh and each marker disk moves during an exposure
  // (world, mm; in the order setScene took them), for RenderOptions::motion_blur. setScene
  // clears it. Throws std::invalid_argument when a count differs from the scene's.
  void setMotion(const std::vector<Eigen::Vector3f>& vertex_displacement,
                 const std::vector<Eigen::Vector3f>& marker_displacement);
  // The skin's surface detail (hair, creases, melanin, sebum) that RenderOptions::skin_surface
  // draws, looked up by the reference positions setScene took: built from the same skin's
  // reference mesh. Without it, skin_surface adds the specular reflection only, at its
  // `sebum`. setScene keeps it.
  void setSkinDetail(std::shared_ptr<const SkinDetail> detail);
  // The projector and its pattern (borrowed: must outlive the renderer's use of it).
  void setProjector(const PinholeModel& projector, const StripePattern* pattern);

  RenderedView render(const PinholeModel& camera, const RenderOptions& options,
                      bool with_truth) const;
  // True when the segment from `from` to `to` (world, mm) crosses no surface.
  bool visible(const Eigen::Vector3d& from, const Eigen::Vector3d& to) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace handscan::sim
