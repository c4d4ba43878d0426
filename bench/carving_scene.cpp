#include "bench/carving_scene.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>

#include "simulator/hand_geometry.h"
#include "simulator/motion.h"
#include "simulator/renderer.h"
#include "simulator/skin.h"

namespace handscan::bench {

using sim::HandGeometry;
using sim::HandPose;
using sim::makeRig;
using sim::PosedSkin;
using sim::RenderedView;
using sim::RenderOptions;
using sim::SceneRenderer;
using sim::scriptedPose;
using sim::SkinModel;
using sim::voxelForDetail;

CarvingScene::CarvingScene(const CarvingSceneOptions& options) : options_(options) {
  if (options.bank_poses < 2)
    throw std::invalid_argument("bank_poses: must be at least 2, got " +
                                std::to_string(options.bank_poses));
  const auto t0 = std::chrono::steady_clock::now();
  const HandGeometry hand = HandGeometry::load(HandGeometry::defaultPath());
  const SkinModel skin(hand, {voxelForDetail(options.detail)});
  model_ = skin.handModel();
  skin_triangles_ = skin.reference().triangles.size();
  rig_ = makeRig(options.rig);
  for (size_t c = 0; c < rig_.cameras.size(); ++c)
    if (rig_.cameras[c].role == CameraRole::kScanner) scanners_.push_back(static_cast<int>(c));

  SceneRenderer renderer;
  renderer.setProjector(rig_.projector, nullptr);  // where it lights and shadows; no pattern
  // Depth and the lit mask only: the lit mask needs the projector's shadows, nothing else.
  RenderOptions ro;
  ro.effects = {.projector = false,
                .shadows = true,
                .foreshortening = false,
                .ambient = false,
                .markers = false,
                .albedo_variation = false,
                .subsurface = false,
                .defocus = false,
                .noise = false};
  ro.projector_on = false;
  double pixels = 0;
  for (int k = 0; k < options.bank_poses; ++k) {
    const HandPose pose = scriptedPose(hand, options.motion, k, options.bank_poses, options.seed);
    motions_.emplace_back(pose.world_from_segment.begin(), pose.world_from_segment.end());
    const PosedSkin posed = skin.pose(pose);
    renderer.setScene(posed.mesh, posed.normals, skin.reference().vertices, {});
    std::vector<Crop>& crops = depth_.emplace_back();
    for (size_t i = 0; i < scanners_.size(); ++i) {
      const RenderedView view = renderer.render(rig_.cameras[scanners_[i]], ro, true);
      std::mt19937_64 rng((options.seed * 1000003ULL + static_cast<uint64_t>(k)) * 257 + i);
      std::normal_distribution<float> noise(0.f, static_cast<float>(options.range_noise_mm));
      Crop c{view.depth.cols, view.depth.rows, 0, 0, {}};
      auto valid = [&](int y, int x) {
        return view.lit.at<uint8_t>(y, x) >= 128 && std::isfinite(view.depth.at<float>(y, x));
      };
      for (int y = 0; y < view.depth.rows; ++y)
        for (int x = 0; x < view.depth.cols; ++x)
          if (valid(y, x)) {
            c.x0 = std::min(c.x0, x), c.x1 = std::max(c.x1, x + 1);
            c.y0 = std::min(c.y0, y), c.y1 = std::max(c.y1, y + 1);
          }
      if (c.x1 > c.x0) {
        c.z.assign(static_cast<size_t>(c.x1 - c.x0) * (c.y1 - c.y0),
                   std::numeric_limits<float>::quiet_NaN());
        for (int y = c.y0; y < c.y1; ++y)
          for (int x = c.x0; x < c.x1; ++x)
            if (valid(y, x)) {
              c.z[static_cast<size_t>(y - c.y0) * (c.x1 - c.x0) + (x - c.x0)] =
                  view.depth.at<float>(y, x) + noise(rng);
              ++pixels;
            }
      } else {
        c = {};
      }
      crops.push_back(std::move(c));
    }
  }
  depth_pixels_per_view_ = pixels / (static_cast<double>(options.bank_poses) * scanners_.size());
  render_seconds_ = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

const std::vector<std::optional<Eigen::Isometry3d>>& CarvingScene::motions(int pose) const {
  return motions_.at(static_cast<size_t>(pose % bankPoses()));
}

void CarvingScene::load(int pose, CarvingViews& out) const {
  const std::vector<Crop>& crops = depth_.at(static_cast<size_t>(pose % bankPoses()));
  const float nan = std::numeric_limits<float>::quiet_NaN();
  if (out.views.size() != scanners_.size()) {
    out.views.assign(scanners_.size(), {});
    out.written.assign(scanners_.size(), {0, 0, 0, 0});
    for (size_t i = 0; i < scanners_.size(); ++i) {
      const CameraCalibration& cam = rig_.cameras[scanners_[i]];
      out.views[i].camera = scanners_[i];
      out.views[i].depth.rows = cam.height;
      out.views[i].depth.cols = cam.width;
      out.views[i].depth.data.assign(static_cast<size_t>(cam.width) * cam.height, nan);
    }
  }
  for (size_t i = 0; i < scanners_.size(); ++i) {
    FloatImage& d = out.views[i].depth;
    const auto [wx0, wy0, wx1, wy1] = out.written[i];
    for (int y = wy0; y < wy1; ++y)
      std::fill_n(d.data.begin() + static_cast<std::ptrdiff_t>(y) * d.cols + wx0, wx1 - wx0, nan);
    const Crop& c = crops[i];
    for (int y = c.y0; y < c.y1; ++y)
      std::copy_n(c.z.begin() + static_cast<std::ptrdiff_t>(y - c.y0) * (c.x1 - c.x0), c.x1 - c.x0,
                  d.data.begin() + static_cast<std::ptrdiff_t>(y) * d.cols + c.x0);
    out.written[i] = {c.x0, c.y0, c.x1, c.y1};
  }
}

}  // namespace handscan::bench
