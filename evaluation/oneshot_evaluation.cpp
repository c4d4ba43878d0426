#include "evaluation/oneshot_evaluation.h"

#include <chrono>
#include <cmath>
#include <opencv2/imgcodecs.hpp>

#include "core/mesh.h"
#include "core/npy.h"
#include "evaluation/clip_truth.h"
#include "processing/oneshot/cross_check.h"

namespace handscan::sim {
namespace fs = std::filesystem;
namespace {

double msSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

std::string setDir(uint64_t seq) {
  char b[40];
  std::snprintf(b, sizeof b, "set_%06llu", static_cast<unsigned long long>(seq));
  return b;
}

}  // namespace

OneshotEvaluation::OneshotEvaluation(const RigCalibration& rig, fs::path out, fs::path truth_clip,
                                     int mesh_step)
    : rig_(rig), out_(std::move(out)), truth_clip_(std::move(truth_clip)) {
  mesh_options_.step = mesh_step;
  if (!truth_clip_.empty() && !fs::exists(truth_clip_ / "truth" / "depth")) truth_clip_.clear();
}

void OneshotEvaluation::add(size_t c, const cv::Mat& img) {
  const auto& cam = rig_.cameras[c];
  if (cam.role != CameraRole::kScanner || img.empty()) return;
  auto& decoder = decoders_[c];
  if (!decoder) {  // once per camera: its scan geometry and undistortion grids
    const auto s0 = std::chrono::steady_clock::now();
    DecodeOptions o;
    o.curve_map = true;
    // For the truth's stripe at each decoded pixel, when there is a truth to compare with.
    o.projector_map = !truth_clip_.empty();
    decoder = std::make_unique<StripeDecoder>(cam, rig_.projector, pattern_, o);
    setup_ms_ += msSince(s0);
  }
  // The range images are reused from set to set, as the daemon's stage does.
  if (ranges_.size() <= cams_.size()) ranges_.emplace_back();
  RangeImage& range = ranges_[cams_.size()];
  const auto t0 = std::chrono::steady_clock::now();
  decoder->decode(img.data, img.cols, img.rows,
                  img.channels() == 3 ? PixelFormat::kRGB8 : PixelFormat::kBayerRG8, &range);
  ms_ += msSince(t0);
  cams_.push_back(c);
  ++views_;
}

void OneshotEvaluation::finishSet(uint64_t seq, int truth_pose) {
  if (cams_.empty()) return;
  std::vector<const StripeDecoder*> decoders;
  std::vector<RangeImage*> ranges;
  for (size_t i = 0; i < cams_.size(); ++i) {
    decoders.push_back(decoders_[cams_[i]].get());
    ranges.push_back(&ranges_[i]);
  }
  const auto t0 = std::chrono::steady_clock::now();
  const CrossCheckStats x = crossCheck(decoders, ranges);
  check_ms_ += msSince(t0);
  rejected_ += x.rejected;
  transferred_ += x.transferred;
  carved_ += x.pixels_removed;
  const fs::path mesh_dir = out_ / "meshes" / setDir(seq);
  const fs::path range_dir = out_ / "range" / setDir(seq);
  fs::create_directories(mesh_dir);
  fs::create_directories(range_dir);
  std::vector<CameraMesh> meshes;
  std::vector<const RangeImage*> const_ranges;
  for (size_t i = 0; i < cams_.size(); ++i) {
    const auto& cam = rig_.cameras[cams_[i]];
    const RangeImage& r = ranges_[i];
    const_ranges.push_back(&r);
    meshes.push_back(meshRangeImage(r, cam, static_cast<int>(cams_[i]), mesh_options_));
    writePly(mesh_dir / (cam.name + ".ply"), meshes.back().mesh,
             {{"confidence", meshes.back().confidence}});
    FloatImage out{r.depth.rows, r.depth.cols, {}};
    out.data.assign(r.depth.begin<float>(), r.depth.end<float>());
    writeNpy(range_dir / (cam.name + ".npy"), out);
    if (!truth_clip_.empty()) compare(truth_pose, cams_[i], cam, r);
  }
  const FusedMesh fused = fuseMeshes(meshes, const_ranges, rig_.cameras, mesh_options_);
  writePly(mesh_dir / "fused.ply", fused.mesh, {}, {{"camera", fused.camera}});
  fused_triangles_ += fused.mesh.triangles.size();
  ++sets_;
  cams_.clear();
}

// Against the clip's truth depth map and lit mask of this view, when there are. A decoded
// pixel whose depth is more than 2 mm from the truth depth there is off when its point also
// lies more than 2 mm from the truth surface (truth_surface.h): at a grazing ray the two differ
// by many times.
void OneshotEvaluation::compare(int k, size_t camera, const CameraCalibration& cam,
                                const RangeImage& r) {
  const fs::path tdepth = truthDepthPath(truth_clip_, k, cam.name);
  const fs::path tlit = truthLitPath(truth_clip_, k, cam.name);
  if (!fs::exists(tdepth) || !fs::exists(tlit)) return;
  const FloatImage truth = readNpy(tdepth);
  const cv::Mat lit = cv::imread(tlit.string(), cv::IMREAD_GRAYSCALE);
  auto& rays = rays_[camera];
  if (!rays) rays = std::make_unique<PixelRays>(cam);
  const TruthSurface surface(*rays, truth);
  for (int y = 0; y < r.depth.rows; ++y)
    for (int x = 0; x < r.depth.cols; ++x) {
      const float t = truth.at(y, x);
      const bool lv = lit.at<uint8_t>(y, x) && std::isfinite(t);
      lit_visible_ += lv;
      const float d = r.depth.at<float>(y, x);
      if (!std::isfinite(d)) continue;
      ++decoded_;
      decoded_in_ += lv;
      const Eigen::Vector2d n = rays->at(x, y);
      if (std::isfinite(t) && !r.projector.empty()) {
        // The stripe the truth's point there lies in, against the decoded column.
        const auto p = rig_.projector.project(cam.R.transpose() *
                                              (Eigen::Vector3d(n.x() * t, n.y() * t, t) - cam.t));
        ++with_truth_;
        if (p && std::abs(r.projector.at<float>(y, x) - p->x()) > 0.5 * pattern_.spec().period)
          ++wrong_label_;
      }
      const double e = std::isfinite(t) ? d - t : 1e9;
      if (std::abs(e) <= kOffMm) {
        ++compared_;
        sum2_ += e * e;
        continue;
      }
      ++depth_off_;
      if (surface.distance(Eigen::Vector3d(n.x() * d, n.y() * d, d), kOffMm) > kOffMm) ++off_;
    }
}

OneshotSummary OneshotEvaluation::summary() const {
  OneshotSummary s;
  s.views = views_;
  s.sets = sets_;
  s.cross_check_ms_per_set = sets_ ? check_ms_ / sets_ : 0;
  s.curves_rejected = rejected_;
  s.curves_labelled_by_other_views = transferred_;
  s.pixels_removed_by_cross_check = carved_;
  s.decode_ms_per_view = views_ ? ms_ / views_ : 0;
  s.decoder_setup_ms_per_camera = decoders_.empty() ? 0 : setup_ms_ / decoders_.size();
  s.fused_triangles = fused_triangles_;
  s.with_truth = decoded_ > 0 && lit_visible_ > 0;
  if (s.with_truth)
    s.truth = {compared_ ? std::sqrt(sum2_ / compared_) : NAN,
               static_cast<double>(decoded_in_) / lit_visible_,
               static_cast<double>(off_) / decoded_, static_cast<double>(depth_off_) / decoded_,
               with_truth_ ? static_cast<double>(wrong_label_) / with_truth_ : NAN};
  return s;
}

}  // namespace handscan::sim
