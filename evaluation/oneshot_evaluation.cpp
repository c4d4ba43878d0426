#include "evaluation/oneshot_evaluation.h"

#include <chrono>
#include <cmath>
#include <opencv2/imgcodecs.hpp>

#include "core/mesh.h"
#include "core/npy.h"
#include "evaluation/clip_truth.h"
#include "processing/analysis/deformation.h"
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
  if (!set_truth_.empty()) completeness(truth_pose, fused.mesh);
  set_truth_.clear();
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
  set_truth_.push_back({camera, readNpy(tdepth), cv::imread(tlit.string(), cv::IMREAD_GRAYSCALE)});
  const FloatImage& truth = set_truth_.back().depth;
  const cv::Mat& lit = set_truth_.back().lit;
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

void OneshotEvaluation::completeness(int pose, const TriangleMesh& fused) {
  const fs::path ply = truthSurfacePath(truth_clip_, pose);
  if (!fs::exists(ply)) return;
  const TriangleMesh skin = readPly(ply);
  // Each skin vertex's distance to the fused mesh, where within kCoveredMm (NaN beyond).
  std::vector<float> distance(skin.vertices.size(), std::nanf(""));
  if (!fused.triangles.empty())
    measureDeformation(ObservedSurface(fused), skin.vertices, static_cast<float>(kCoveredMm),
                       distance.data(), nullptr);
  // A vertex is seen lit by a view when its depth there is the truth's (within 0.5 mm: not
  // hidden) and the truth's lit mask says the projector reaches it.
  auto seenLit = [&](const Eigen::Vector3d& p) {
    for (const ViewTruth& v : set_truth_) {
      const auto& cam = rig_.cameras[v.camera];
      const Eigen::Vector3d pc = cam.toCamera(p);
      const auto px = cam.project(p);
      if (!px || pc.z() <= 0) continue;
      const int u = static_cast<int>(std::lround(px->x())),
                w = static_cast<int>(std::lround(px->y()));
      if (u < 0 || w < 0 || u >= v.depth.cols || w >= v.depth.rows) continue;
      const float t = v.depth.at(w, u);
      if (std::isfinite(t) && std::abs(t - pc.z()) < 0.5 && v.lit.at<uint8_t>(w, u)) return true;
    }
    return false;
  };
  for (size_t i = 0; i < skin.vertices.size(); ++i) {
    const bool c = std::isfinite(distance[i]);
    ++skin_vertices_;
    covered_ += c;
    if (seenLit(skin.vertices[i].cast<double>())) {
      ++seen_;
      seen_covered_ += c;
    }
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
  if (s.with_truth && seen_ > 0) {
    s.truth.fused_complete = static_cast<double>(seen_covered_) / seen_;
    s.truth.fused_skin_share = static_cast<double>(covered_) / skin_vertices_;
    s.truth.fused_seen_vertices = seen_;
  }
  return s;
}

}  // namespace handscan::sim
