// `handscan process CLIP|SESSION --out DIR`: the marker pipeline over a clip or a session recorded
// with raw frames: markers.csv, segments.csv, markers.c3d, and for a clip the accuracy against
// its ground truth.
#include "clients/handscan/process_command.h"

#include <tbb/parallel_for.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <optional>
#include <sstream>

#include "drivers/sim/truth_surface.h"
#include "processing/core/npy.h"
#include "processing/core/rigid.h"
#include "processing/markers/c3d.h"
#include "processing/markers/marker_pipeline.h"
#include "processing/oneshot/cross_check.h"
#include "processing/oneshot/decode.h"
#include "processing/oneshot/range_mesh.h"

namespace handscan::cli {
namespace {

namespace fs = std::filesystem;

struct ProcessArgs {
  fs::path input;
  fs::path out;
  fs::path hand;  // default: the input's hand.yaml
  int poses = 0;  // 0: all
  bool json = false;
  bool truth = true;
  double rate_hz = 60;  // C3D frame rate for a clip, whose poses carry no time
  bool oneshot = true;  // also decode the scanner cameras into range images and meshes
  int mesh_step = 4;
};

std::string poseDir(int k) {
  char b[32];
  std::snprintf(b, sizeof b, "pose_%04d", k);
  return b;
}

std::vector<std::vector<std::string>> readCsv(const fs::path& p) {
  std::ifstream f(p);
  if (!f) throw std::runtime_error(p.string() + ": cannot read");
  std::vector<std::vector<std::string>> rows;
  std::string line;
  std::getline(f, line);  // header
  while (std::getline(f, line)) {
    std::vector<std::string> cells;
    std::stringstream s(line);
    std::string c;
    while (std::getline(s, c, ','))
      cells.push_back(c);
    rows.push_back(cells);
  }
  return rows;
}

double median(std::vector<double> v) {
  if (v.empty()) return NAN;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

// Ground truth of one clip, keyed by (pose, segment, marker).
struct Truth {
  std::map<std::tuple<int, std::string, std::string>, Eigen::Vector3d> markers;
  std::map<std::pair<int, std::string>, Eigen::Isometry3d> segments;
};

Truth loadTruth(const fs::path& clip) {
  Truth t;
  for (const auto& r : readCsv(clip / "truth" / "markers.csv"))
    if (r.size() >= 6)
      t.markers[{std::stoi(r[0]), r[1], r[2]}] =
          Eigen::Vector3d(std::stod(r[3]), std::stod(r[4]), std::stod(r[5]));
  for (const auto& r : readCsv(clip / "truth" / "segments.csv"))
    if (r.size() >= 9) {
      Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
      T.linear() =
          Eigen::Quaterniond(std::stod(r[2]), std::stod(r[3]), std::stod(r[4]), std::stod(r[5]))
              .normalized()
              .toRotationMatrix();
      T.translation() = Eigen::Vector3d(std::stod(r[6]), std::stod(r[7]), std::stod(r[8]));
      t.segments[{std::stoi(r[0]), r[1]}] = T;
    }
  return t;
}

// Whether camera `cam` shows the marker at `x`: it projects inside the image onto a green-dominant
// cell. Judged on the image itself, independently of the detector's filters.
bool shows(const CameraCalibration& cam, const cv::Mat& img, const Eigen::Vector3d& x,
           float threshold) {
  const auto p = cam.project(x);
  if (!p || p->x() < 1 || p->y() < 1 || p->x() > img.cols - 3 || p->y() > img.rows - 3)
    return false;
  if (img.channels() != 1) return false;
  const int cx = static_cast<int>(p->x()) / 2 * 2, cy = static_cast<int>(p->y()) / 2 * 2;
  const int g = img.at<uint8_t>(cy, cx + 1) + img.at<uint8_t>(cy + 1, cx);
  const int rb = std::max(img.at<uint8_t>(cy, cx), img.at<uint8_t>(cy + 1, cx + 1));
  return g / 2.0 - rb > threshold;
}

// The one-shot decoder over a clip's or session's scanner cameras, fed the images the marker
// pass loaded: range images (range/pose_NNNN/cam_NN.npy), meshes (meshes/pose_NNNN/cam_NN.ply
// and fused.ply) and, against a clip's truth depth maps, the RMS error over decoded pixels, the
// share of projector-lit, camera-visible pixels decoded, and the share of decoded pixels more
// than 2 mm off (wrong stripe labels).
class OneshotEvaluation {
 public:
  OneshotEvaluation(const ProcessArgs& a, const RigCalibration& rig) : a_(a), rig_(rig) {}

  // Decodes one camera's image of pose k; the pose's views are checked against each other and
  // written by finishPose.
  void add(size_t c, const cv::Mat& img) {
    const auto& cam = rig_.cameras[c];
    if (cam.role != CameraRole::kScanner || img.empty()) return;
    auto& decoder = decoders_[c];
    if (!decoder) {  // once per camera: its scan geometry and undistortion grids
      const auto s0 = std::chrono::steady_clock::now();
      DecodeOptions o;
      o.curve_map = true;
      // For the truth's stripe at each decoded pixel, when there is a truth to compare with.
      o.projector_map = a_.truth && fs::exists(a_.input / "truth" / "depth");
      decoder = std::make_unique<StripeDecoder>(cam, rig_.projector, pattern_, o);
      setup_ms_ +=
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - s0).count();
    }
    // The range images are reused from pose to pose, as the daemon's stage does.
    if (ranges_.size() <= cams_.size()) ranges_.emplace_back();
    RangeImage& range = ranges_[cams_.size()];
    const auto t0 = std::chrono::steady_clock::now();
    decoder->decode(img.data, img.cols, img.rows,
                    img.channels() == 3 ? PixelFormat::kRGB8 : PixelFormat::kBayerRG8, &range);
    ms_ += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    cams_.push_back(c);
    ++views_;
  }

  // After the pose's last camera: the cross-check between its views, then range images,
  // meshes, the fused mesh and the comparison with the truth.
  void finishPose(int k) {
    if (cams_.empty()) return;
    std::vector<const StripeDecoder*> decoders;
    std::vector<RangeImage*> ranges;
    for (size_t i = 0; i < cams_.size(); ++i) {
      decoders.push_back(decoders_[cams_[i]].get());
      ranges.push_back(&ranges_[i]);
    }
    const auto t0 = std::chrono::steady_clock::now();
    const CrossCheckStats x = crossCheck(decoders, ranges);
    check_ms_ +=
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    rejected_ += x.rejected;
    transferred_ += x.transferred;
    carved_ += x.pixels_removed;
    const fs::path mesh_dir = a_.out / "meshes" / poseDir(k);
    fs::create_directories(mesh_dir);
    fs::create_directories(a_.out / "range" / poseDir(k));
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
      writeNpy(a_.out / "range" / poseDir(k) / (cam.name + ".npy"), out);
      compare(k, cams_[i], cam, r);
    }
    const FusedMesh fused = fuseMeshes(meshes, const_ranges, rig_.cameras, mesh_options_);
    writePly(mesh_dir / "fused.ply", fused.mesh, {}, {{"camera", fused.camera}});
    fused_triangles_ += fused.mesh.triangles.size();
    ++sets_;
    cams_.clear();
  }

  // Against the clip's truth depth map and lit mask of this view, when there are. A decoded
  // pixel whose depth is more than 2 mm from the truth depth there is off when its point also
  // lies more than 2 mm from the truth surface (sim/truth_surface.h): at a grazing ray the two
  // differ by many times.
  void compare(int k, size_t camera, const CameraCalibration& cam, const RangeImage& r) {
    const fs::path tdepth = a_.input / "truth" / "depth" / poseDir(k) / (cam.name + ".npy");
    const fs::path tlit = a_.input / "truth" / "lit" / poseDir(k) / (cam.name + ".png");
    if (!a_.truth || !fs::exists(tdepth) || !fs::exists(tlit)) return;
    const FloatImage truth = readNpy(tdepth);
    const cv::Mat lit = cv::imread(tlit.string(), cv::IMREAD_GRAYSCALE);
    auto& rays = rays_[camera];
    if (!rays) rays = std::make_unique<sim::PixelRays>(cam);
    const sim::TruthSurface surface(*rays, truth);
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

  nlohmann::json summary() const {
    nlohmann::json j = {
        {"views", views_},
        {"cross_check_ms_per_set", sets_ ? check_ms_ / sets_ : 0},
        {"curves_rejected", rejected_},
        {"curves_labelled_by_other_views", transferred_},
        {"pixels_removed_by_cross_check", carved_},
        {"decode_ms_per_view", views_ ? ms_ / views_ : 0},
        {"decoder_setup_ms_per_camera", decoders_.empty() ? 0 : setup_ms_ / decoders_.size()},
        {"fused_triangles", fused_triangles_}};
    if (decoded_ > 0 && lit_visible_ > 0)
      j["truth"] = {{"depth_rms_mm", compared_ ? std::sqrt(sum2_ / compared_) : NAN},
                    {"lit_visible_decoded", static_cast<double>(decoded_in_) / lit_visible_},
                    {"decoded_off_surface_2mm", static_cast<double>(off_) / decoded_},
                    {"decoded_off_depth_2mm", static_cast<double>(depth_off_) / decoded_},
                    {"decoded_wrong_stripe",
                     with_truth_ ? static_cast<double>(wrong_label_) / with_truth_ : NAN}};
    return j;
  }

 private:
  const ProcessArgs& a_;
  const RigCalibration& rig_;
  const StripePattern pattern_;
  std::map<size_t, std::unique_ptr<StripeDecoder>> decoders_;  // per scanner camera
  RangeMeshOptions mesh_options_{.step = a_.mesh_step};
  std::vector<RangeImage> ranges_;  // this pose's, decoded (the first cams_.size())
  std::vector<size_t> cams_;        // their cameras
  size_t fused_triangles_ = 0;
  double check_ms_ = 0;
  int sets_ = 0, rejected_ = 0, transferred_ = 0;
  size_t carved_ = 0;
  static constexpr double kOffMm = 2;
  std::map<size_t, std::unique_ptr<sim::PixelRays>> rays_;  // per scanner camera, for the truth
  size_t lit_visible_ = 0, decoded_in_ = 0, decoded_ = 0, compared_ = 0;
  size_t off_ = 0;        // decoded points more than 2 mm from the truth surface
  size_t depth_off_ = 0;  // decoded pixels whose depth is more than 2 mm from the truth depth
  size_t with_truth_ = 0, wrong_label_ = 0;  // decoded where the truth sees the hand; of them,
                                             // in another stripe than the truth's point there
  double sum2_ = 0, ms_ = 0, setup_ms_ = 0;
  int views_ = 0;
};

void runProcess(const ProcessArgs& a) {
  const auto t0 = std::chrono::steady_clock::now();
  // A clip (frames/pose_NNNN) or a recorded session (frames/set_NNNNNN, recorded with raw
  // frames); both carry the calibration, a clip also the hand model and the truth.
  const bool clip = fs::exists(a.input / "clip.yaml");
  const bool session = !clip && fs::exists(a.input / "manifest.json");
  if (!clip && !session)
    throw std::runtime_error(a.input.string() +
                             ": neither a clip (clip.yaml) nor a session (manifest.json)");
  const fs::path rig_file = a.input / (clip ? "rig.yaml" : "calibration.yaml");
  if (!fs::exists(rig_file))
    throw std::runtime_error(rig_file.string() +
                             ": missing; the session was recorded without a calibration");
  fs::path hand_file = !a.hand.empty() ? a.hand : a.input / "hand.yaml";
  if (!fs::exists(hand_file))
    throw std::runtime_error("--hand: " + hand_file.string() +
                             " does not exist; give the hand model the session was taken with");
  const RigCalibration rig = loadRig(rig_file);
  HandModel model = HandModel::load(hand_file);
  MarkerPipeline pipeline(rig, model);
  std::vector<std::pair<int, fs::path>> sets;  // (pose or trigger seq, folder)
  if (clip) {
    for (int k = 0; fs::is_directory(a.input / "frames" / poseDir(k)); ++k)
      sets.emplace_back(k, a.input / "frames" / poseDir(k));
  } else if (fs::is_directory(a.input / "frames")) {
    for (const auto& e : fs::directory_iterator(a.input / "frames")) {
      const std::string n = e.path().filename().string();
      if (e.is_directory() && n.rfind("set_", 0) == 0)
        sets.emplace_back(std::stoi(n.substr(4)), e.path());
    }
    std::sort(sets.begin(), sets.end());
  }
  if (a.poses > 0 && static_cast<int>(sets.size()) > a.poses)
    sets.resize(static_cast<size_t>(a.poses));
  if (sets.empty())
    throw std::runtime_error(
        a.input.string() +
        (clip ? ": clip has no frames" : ": session has no raw frames (record it with --raw)"));
  const int poses = static_cast<int>(sets.size());
  const bool with_truth = clip && a.truth && fs::exists(a.input / "truth" / "markers.csv");
  const Truth truth = with_truth ? loadTruth(a.input) : Truth{};

  fs::create_directories(a.out);
  const fs::path mk_tmp = a.out / "markers.csv.partial", sg_tmp = a.out / "segments.csv.partial";
  std::ofstream mk(mk_tmp), sg(sg_tmp);
  if (!mk || !sg) throw std::runtime_error(a.out.string() + ": cannot write");
  mk << "pose,segment,marker,x,y,z,residual_px,n_views\n";
  sg << "pose,segment,qw,qx,qy,qz,tx,ty,tz,rms_mm,valid\n";
  mk.precision(6);
  sg.precision(9);
  const auto& segs = model.segments();
  C3dTrajectories c3d;
  c3d.frame_rate_hz = a.rate_hz;
  for (const auto& sg_ : segs)
    for (const auto& m : sg_.markers) {
      c3d.labels.push_back(m.name);
      c3d.descriptions.push_back(sg_.name);
    }

  std::optional<OneshotEvaluation> oneshot;
  if (a.oneshot) oneshot.emplace(a, rig);
  std::vector<double> err_mm, rot_deg, trans_mm;
  size_t labelled = 0, correct = 0, unlabelled = 0, seen2 = 0, seen2_found = 0, valid_segs = 0;
  double detect_ms = 0;
  for (int n = 0; n < poses; ++n) {
    const int k = sets[static_cast<size_t>(n)].first;
    const fs::path& dir = sets[static_cast<size_t>(n)].second;
    std::vector<cv::Mat> imgs(rig.cameras.size());
    tbb::parallel_for(size_t{0}, rig.cameras.size(), [&](size_t c) {
      const fs::path f = dir / (rig.cameras[c].name + ".png");
      imgs[c] = cv::imread(f.string(), cv::IMREAD_UNCHANGED);
    });
    std::vector<MarkerImage> in(rig.cameras.size());
    for (size_t c = 0; c < imgs.size(); ++c)
      if (!imgs[c].empty())
        in[c] = {imgs[c].data, imgs[c].cols, imgs[c].rows,
                 imgs[c].channels() == 3 ? PixelFormat::kRGB8 : PixelFormat::kBayerRG8};
    const auto p0 = std::chrono::steady_clock::now();
    const MarkerFrame r = pipeline.process(in);
    detect_ms +=
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - p0).count();
    if (oneshot) {
      for (size_t c = 0; c < imgs.size(); ++c)
        oneshot->add(c, imgs[c]);
      oneshot->finishPose(k);
    }
    // markers.csv: every model marker (missing ones with empty cells), then the unlabelled.
    std::vector<std::vector<int>> found(segs.size());
    for (size_t s = 0; s < segs.size(); ++s)
      found[s].assign(segs[s].markers.size(), -1);
    for (size_t i = 0; i < r.markers.size(); ++i)
      if (r.labels.segment[i] >= 0)
        found[static_cast<size_t>(r.labels.segment[i])][static_cast<size_t>(r.labels.marker[i])] =
            static_cast<int>(i);
    auto& frame = c3d.frames.emplace_back();
    for (size_t s = 0; s < segs.size(); ++s)
      for (size_t m = 0; m < segs[s].markers.size(); ++m) {
        mk << k << ',' << segs[s].name << ',' << segs[s].markers[m].name;
        const int i = found[s][m];
        auto& point = frame.emplace_back();
        if (i >= 0) {
          const Marker3D& x = r.markers[static_cast<size_t>(i)];
          point = {x.position.x(), x.position.y(),
                   x.position.z(), std::sqrt(x.covariance.trace() / 3),
                   true,           0};
          mk << ',' << x.position.x() << ',' << x.position.y() << ',' << x.position.z() << ','
             << x.residual_px << ',' << x.views.size() << '\n';
        } else {
          mk << ",,,,,0\n";
        }
      }
    for (size_t i = 0; i < r.markers.size(); ++i)
      if (r.labels.segment[i] < 0) {
        const Marker3D& x = r.markers[i];
        mk << k << ",-,-," << x.position.x() << ',' << x.position.y() << ',' << x.position.z()
           << ',' << x.residual_px << ',' << x.views.size() << '\n';
        ++unlabelled;
      }
    for (size_t s = 0; s < segs.size(); ++s) {
      const SegmentMotion& m = r.labels.segments[s];
      sg << k << ',' << segs[s].name;
      if (m.valid) {
        const Eigen::Quaterniond q = canonical(Eigen::Quaterniond(m.world_from_segment.linear()));
        const Eigen::Vector3d& t = m.world_from_segment.translation();
        sg << ',' << q.w() << ',' << q.x() << ',' << q.y() << ',' << q.z() << ',' << t.x() << ','
           << t.y() << ',' << t.z() << ',' << m.rms_mm << ",1\n";
      } else {
        sg << ",,,,,,,,,0\n";
      }
    }
    mk.flush();
    sg.flush();
    if (with_truth) {
      for (size_t i = 0; i < r.markers.size(); ++i) {
        const Eigen::Vector3d& x = r.markers[i].position;
        // The nearest truth marker of this pose names what the point really is.
        double best = 1e18;
        std::tuple<int, std::string, std::string> who;
        for (size_t s = 0; s < segs.size(); ++s)
          for (const auto& mm : segs[s].markers) {
            const auto key = std::make_tuple(k, segs[s].name, mm.name);
            const auto it = truth.markers.find(key);
            if (it == truth.markers.end()) continue;
            const double d = (it->second - x).norm();
            if (d < best) best = d, who = key;
          }
        if (r.labels.segment[i] < 0) continue;
        ++labelled;
        const auto& seg = segs[static_cast<size_t>(r.labels.segment[i])];
        const auto key =
            std::make_tuple(k, seg.name, seg.markers[static_cast<size_t>(r.labels.marker[i])].name);
        if (key == who) ++correct;
        const auto it = truth.markers.find(key);
        if (it != truth.markers.end()) err_mm.push_back((it->second - x).norm());
      }
      for (size_t s = 0; s < segs.size(); ++s)
        for (const auto& mm : segs[s].markers) {
          const auto it = truth.markers.find({k, segs[s].name, mm.name});
          if (it == truth.markers.end()) continue;
          int views = 0;
          for (size_t c = 0; c < rig.cameras.size(); ++c)
            views += !imgs[c].empty() &&
                     shows(rig.cameras[c], imgs[c], it->second, r.detections[c].threshold);
          if (views < 2) continue;
          ++seen2;
          for (const auto& x : r.markers)
            if ((x.position - it->second).norm() < 2.0) {
              ++seen2_found;
              break;
            }
        }
      for (size_t s = 0; s < segs.size(); ++s) {
        const SegmentMotion& m = r.labels.segments[s];
        const auto it = truth.segments.find({k, segs[s].name});
        if (!m.valid || it == truth.segments.end()) continue;
        ++valid_segs;
        rot_deg.push_back(rotationAngleDeg(it->second.linear(), m.world_from_segment.linear()));
        trans_mm.push_back((it->second.translation() - m.world_from_segment.translation()).norm());
      }
    }
    if (!a.json)
      std::fprintf(
          stderr, "\rprocess: %s %d/%d: %zu markers, %zu labelled", clip ? "pose" : "set", n + 1,
          poses, r.markers.size(),
          static_cast<size_t>(std::count_if(r.labels.segment.begin(), r.labels.segment.end(),
                                            [](int s) { return s >= 0; })));
  }
  if (!a.json) std::fprintf(stderr, "\n");
  mk.close();
  sg.close();
  if (!mk || !sg) throw std::runtime_error(a.out.string() + ": write failed");
  fs::rename(mk_tmp, a.out / "markers.csv");
  fs::rename(sg_tmp, a.out / "segments.csv");
  writeC3d(a.out / "markers.c3d", c3d);

  nlohmann::json j;
  j["poses"] = poses;
  j["output"] = a.out.string();
  j["marker_stage_ms_per_set"] = detect_ms / poses;
  j["seconds"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (with_truth) {
    double sum2 = 0;
    for (double e : err_mm)
      sum2 += e * e;
    j["truth"] = {
        {"marker_rms_mm", err_mm.empty() ? NAN : std::sqrt(sum2 / err_mm.size())},
        {"marker_max_mm", err_mm.empty() ? NAN : *std::max_element(err_mm.begin(), err_mm.end())},
        {"labelled", labelled},
        {"labels_correct", correct},
        {"unlabelled", unlabelled},
        {"seen_by_2_cameras", seen2},
        {"seen_by_2_reconstructed", seen2_found},
        {"valid_segments", valid_segs},
        {"segments_expected", segs.size() * static_cast<size_t>(poses)},
        {"rotation_median_deg", median(rot_deg)},
        {"translation_median_mm", median(trans_mm)},
        {"rotation_max_deg",
         rot_deg.empty() ? NAN : *std::max_element(rot_deg.begin(), rot_deg.end())},
    };
  }
  if (oneshot) j["oneshot"] = oneshot->summary();
  std::ofstream(a.out / "accuracy.json") << j.dump(2) << "\n";
  if (a.json) {
    std::printf("%s\n", j.dump(2).c_str());
    return;
  }
  std::printf(
      "process: %d poses -> %s (markers.csv, segments.csv, markers.c3d); marker stage %.1f ms "
      "per set\n",
      poses, a.out.c_str(), detect_ms / poses);
  if (with_truth) {
    const auto& t = j["truth"];
    std::printf("  3-D markers: RMS error %.3f mm (max %.3f) over %zu labelled\n",
                t["marker_rms_mm"].get<double>(), t["marker_max_mm"].get<double>(), labelled);
    std::printf("  labels: %zu of %zu correct (%.2f%%), %zu points unlabelled\n", correct, labelled,
                labelled ? 100.0 * correct / labelled : 0.0, unlabelled);
    std::printf("  reconstructed: %zu of %zu markers seen by >= 2 cameras (%.2f%%)\n", seen2_found,
                seen2, seen2 ? 100.0 * seen2_found / seen2 : 0.0);
    std::printf(
        "  segments: %zu of %zu valid; rotation error median %.3f deg (max %.3f), "
        "translation error median %.3f mm\n",
        valid_segs, segs.size() * static_cast<size_t>(poses),
        t["rotation_median_deg"].get<double>(), t["rotation_max_deg"].get<double>(),
        t["translation_median_mm"].get<double>());
  }
  if (j.contains("oneshot")) {
    const auto& o = j["oneshot"];
    std::printf(
        "  one-shot: %d scanner views, decode %.1f ms each (setup %.0f ms per camera), "
        "cross-check %.1f ms per set (%d curves rejected, %d labelled from the other views, "
        "%zu pixels removed) -> range/, meshes/ (%zu fused triangles)\n",
        o["views"].get<int>(), o["decode_ms_per_view"].get<double>(),
        o["decoder_setup_ms_per_camera"].get<double>(), o["cross_check_ms_per_set"].get<double>(),
        o["curves_rejected"].get<int>(), o["curves_labelled_by_other_views"].get<int>(),
        o["pixels_removed_by_cross_check"].get<size_t>(), o["fused_triangles"].get<size_t>());
    if (o.contains("truth"))
      std::printf(
          "  one-shot depth: RMS %.3f mm, %.1f%% of lit+visible pixels decoded, %.3f%% of decoded "
          "points > 2 mm from the truth surface (%.3f%% with depth > 2 mm from the truth depth "
          "at their pixel, %.3f%% in another stripe than the truth there)\n",
          o["truth"]["depth_rms_mm"].get<double>(),
          100 * o["truth"]["lit_visible_decoded"].get<double>(),
          100 * o["truth"]["decoded_off_surface_2mm"].get<double>(),
          100 * o["truth"]["decoded_off_depth_2mm"].get<double>(),
          100 * o["truth"]["decoded_wrong_stripe"].get<double>());
  }
}

}  // namespace

void addProcessCommand(CLI::App& app) {
  auto a = std::make_shared<ProcessArgs>();
  CLI::App* cmd = app.add_subcommand(
      "process",
      "Run the marker pipeline over a clip or a recorded session: labelled 3-D markers and "
      "segment motions");
  cmd->add_option("input", a->input,
                  "Clip folder (handscan sim generate) or session folder (recorded with --raw)")
      ->required()
      ->check(CLI::ExistingDirectory);
  cmd->add_option("--out", a->out, "Output folder")->required();
  cmd->add_option("--hand", a->hand,
                  "Hand model (hand.yaml with the reference pose); default: the input's")
      ->check(CLI::ExistingFile);
  cmd->add_option("--poses", a->poses, "Process only the first N poses or sets (0: all)")
      ->capture_default_str();
  cmd->add_flag("!--no-truth", a->truth, "Do not compare with the clip's ground truth");
  cmd->add_flag("--json", a->json, "Print the summary as JSON");
  cmd->add_flag("!--no-oneshot", a->oneshot,
                "Skip the scanner cameras' one-shot decoding (range/, meshes/)");
  cmd->add_option("--mesh-step", a->mesh_step, "Pixels between mesh vertices")
      ->capture_default_str()
      ->check(CLI::Range(1, 64));
  cmd->add_option("--rate", a->rate_hz,
                  "Frame rate written to markers.c3d (a clip's poses carry no time)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->callback([a] { runProcess(*a); });
}

}  // namespace handscan::cli
