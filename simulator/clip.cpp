#include "simulator/clip.h"

#include <tbb/task_group.h>
#include <yaml-cpp/yaml.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <stdexcept>
#include <type_traits>
#include <utility>
#include <vector>

#include "core/npy.h"
#include "core/partial_folder.h"
#include "core/rigid.h"
#include "simulator/hand_geometry.h"
#include "simulator/motion.h"
#include "simulator/rig_layout.h"
#include "simulator/skin.h"
#include "simulator/skin_detail.h"

namespace handscan::sim {
namespace fs = std::filesystem;
namespace {

void writeImage(const fs::path& path, const cv::Mat& image) {
  writeFramePng(path, image);
}

}  // namespace

void writeFramePng(const fs::path& path, const cv::Mat& image) {
  if (!cv::imwrite(path.string(), image, {cv::IMWRITE_PNG_COMPRESSION, 1}))
    throw std::runtime_error(path.string() + ": cannot write image");
}

void checkCameraOptions(int width, int height, int cameras) {
  auto bad = [](const std::string& what) { throw std::invalid_argument(what); };
  if (width < 64 || width > 8192 || width % 2)
    bad("--width: must be even, 64..8192, got " + std::to_string(width));
  if (height < 48 || height > 8192 || height % 2)
    bad("--height: must be even, 48..8192, got " + std::to_string(height));
  if (cameras < 2 || cameras > 200)
    bad("--cameras: must be 2..200, got " + std::to_string(cameras));
}

namespace {

using Switch = bool RenderEffects::*;
const std::map<std::string, Switch>& simpleEffects() {
  static const std::map<std::string, Switch> m = {
      {"projector", &RenderEffects::projector},
      {"shadows", &RenderEffects::shadows},
      {"foreshortening", &RenderEffects::foreshortening},
      {"ambient", &RenderEffects::ambient},
      {"markers", &RenderEffects::markers},
      {"albedo", &RenderEffects::albedo_variation},
      {"subsurface", &RenderEffects::subsurface},
      {"defocus", &RenderEffects::defocus},
      {"noise", &RenderEffects::noise}};
  return m;
}

// Switches the physical model `Member` on (effects.h's values) or off.
template <auto Member>
void toggleModel(PhysicalModels& m, bool on) {
  using Model = typename std::remove_reference_t<decltype(m.*Member)>::value_type;
  m.*Member = on ? std::optional<Model>(Model{}) : std::nullopt;
}

// The physical models by the names --effects and --disable take, in the order listed.
using ModelSwitch = void (*)(PhysicalModels&, bool);
const std::vector<std::pair<std::string, ModelSwitch>>& physicalModels() {
  static const std::vector<std::pair<std::string, ModelSwitch>> m = {
      {"lens", &toggleModel<&PhysicalModels::lens>},
      {"scatter", &toggleModel<&PhysicalModels::skin_scatter>},
      {"sensor", &toggleModel<&PhysicalModels::sensor>},
      {"projection", &toggleModel<&PhysicalModels::projection>},
      {"room", &toggleModel<&PhysicalModels::room>},
      {"motion_blur", &toggleModel<&PhysicalModels::motion_blur>},
      {"deformation", &toggleModel<&PhysicalModels::deformation>},
      {"surface", &toggleModel<&PhysicalModels::skin_surface>}};
  return m;
}

}  // namespace

std::string effectNames() {
  std::string all;
  for (const auto& [name, member] : simpleEffects())
    all += (all.empty() ? "" : " ") + name;
  for (const auto& [name, toggle] : physicalModels())
    all += " " + name;
  return all;
}

void setEffect(ClipOptions& o, const std::string& name, bool on, const std::string& option) {
  if (auto it = simpleEffects().find(name); it != simpleEffects().end()) {
    o.effects.*(it->second) = on;
    return;
  }
  for (const auto& [model, toggle] : physicalModels())
    if (model == name) return toggle(o, on);
  throw std::invalid_argument(option + ": unknown effect '" + name + "' (one of: " + effectNames() +
                              ")");
}

void applyPreset(ClipOptions& o, const std::string& preset) {
  if (preset != "ideal" && preset != "realistic")
    throw std::invalid_argument("--preset: expected ideal or realistic, got '" + preset + "'");
  o.preset = preset;
  o.effects = RenderEffects{};
  for (const auto& [model, toggle] : physicalModels())
    toggle(o, preset == "realistic");
}

namespace {

// One entry of clip.yaml's `models`: `values` writes the model's (key, value) pairs through
// `kv`; ~ when the model was off.
template <class Model, class Values>
void writeModel(YAML::Emitter& y, const char* name, const std::optional<Model>& m, Values values) {
  y << YAML::Key << name << YAML::Value;
  if (!m) {
    y << YAML::Null;
    return;
  }
  auto kv = [&y](const char* key, const auto& value) {
    y << YAML::Key << key << YAML::Value << value;
  };
  y << YAML::BeginMap;
  values(*m, kv);
  y << YAML::EndMap;
}

template <class T, size_t N>
std::vector<T> seq(const std::array<T, N>& a) {
  return {a.begin(), a.end()};
}

}  // namespace

void writePhysicalModels(YAML::Emitter& y, const PhysicalModels& o) {
  y << YAML::Key << "models" << YAML::Value << YAML::BeginMap;
  writeModel(y, "lens", o.lens, [](const LensModel& l, auto kv) {
    kv("focal_mm", l.focal_mm), kv("pixel_mm", l.pixel_mm), kv("f_number", l.f_number);
    kv("focus_mm", l.focus_mm), kv("vignetting", l.vignetting);
    kv("lateral_ca_px", l.lateral_ca_px), kv("diffraction", l.diffraction);
    kv("thin_prism", l.thin_prism), kv("thin_prism_angle", "per camera, from the seed");
  });
  writeModel(y, "scatter", o.skin_scatter, [&y](const SkinScatter& k, auto kv) {
    y << YAML::Key << "scatter_mm_bgr" << YAML::Value << YAML::Flow << seq(k.scatter_mm);
    kv("surface_mm", k.surface_mm), kv("diffuse", k.diffuse);
  });
  writeModel(y, "sensor", o.sensor, [](const SensorModel& n, auto kv) {
    kv("full_well_e", n.full_well_e), kv("gain", n.gain), kv("read_noise_e", n.read_noise_e);
    kv("prnu", n.prnu), kv("dsnu_e", n.dsnu_e), kv("dark_e", n.dark_e);
    kv("hot_fraction", n.hot_fraction), kv("crosstalk", n.crosstalk);
  });
  writeModel(y, "projection", o.projection, [](const ProjectorModel& p, auto kv) {
    kv("focal_mm", p.focal_mm), kv("pixel_mm", p.pixel_mm), kv("f_number", p.f_number);
    kv("focus_mm", p.focus_mm), kv("edge_sigma_px", p.edge_sigma_px), kv("fill", p.fill);
    kv("gamma", p.gamma), kv("black", p.black);
  });
  writeModel(y, "room", o.room, [&y](const RoomLight& r, auto kv) {
    kv("level", r.level);
    y << YAML::Key << "bgr" << YAML::Value << YAML::Flow << seq(r.bgr);
  });
  writeModel(y, "motion_blur", o.motion_blur, [](const MotionBlur& m, auto kv) {
    kv("speed_mm_s", m.speed_mm_s), kv("exposure_ms", m.exposure_ms);
    kv("jitter_us", m.jitter_us);
  });
  writeModel(y, "deformation", o.deformation, [](const SkinDeformation& d, auto kv) {
    kv("scale", d.scale), kv("limit_mm", d.limit_mm);
  });
  writeModel(y, "surface", o.skin_surface, [&y](const SkinSurface& k, auto kv) {
    kv("sebum_index", k.sebum_index), kv("roughness", k.roughness), kv("sebum", k.sebum);
    kv("film_index", k.film_index), kv("film_roughness", k.film_roughness);
    kv("melanin", k.melanin);
    y << YAML::Key << "melanin_absorption_bgr" << YAML::Value << YAML::Flow
      << seq(k.melanin_absorption);
    kv("hair_per_cm2", k.hair_per_cm2), kv("hair_length_mm", k.hair_length_mm);
    kv("hair_width_mm", k.hair_width_mm), kv("hair_opacity", k.hair_opacity);
    y << YAML::Key << "hair_rgb" << YAML::Value << YAML::Flow << seq(k.hair_rgb);
    kv("crease_depth", k.crease_depth), kv("crease_width_mm", k.crease_width_mm);
    kv("wrinkle_spacing_mm", k.wrinkle_spacing_mm), kv("wrinkle_depth", k.wrinkle_depth);
  });
  y << YAML::EndMap;
}

double thinPrismAngle(uint64_t seed, size_t c) {
  std::mt19937_64 rng(seed * 7919 + c);
  return std::uniform_real_distribution<double>(0, 2 * M_PI)(rng);
}

namespace {

// clip.yaml's record of the preset and the physical models that were on, with their values.
void writeModels(YAML::Emitter& y, const ClipOptions& o) {
  y << YAML::Key << "preset" << YAML::Value << o.preset;
  writePhysicalModels(y, o);
}

// Camera c's exposure start in pose k, late by its trigger jitter: a fraction of the exposure.
double exposureOffset(const MotionBlur& mb, uint64_t seed, int pose, size_t c) {
  std::mt19937_64 rng((seed * 1000003ull + static_cast<uint64_t>(pose)) * 263 + c);
  const double late_us = std::normal_distribution<double>(0, mb.jitter_us)(rng);
  return late_us * 1e-3 / mb.exposure_ms;
}

void validate(const ClipOptions& o) {
  auto bad = [](const std::string& what) { throw std::invalid_argument(what); };
  if (o.out.empty()) bad("--out: an output folder is required");
  if (o.poses < 1 || o.poses > 100000)
    bad("--poses: must be 1..100000, got " + std::to_string(o.poses));
  checkCameraOptions(o.width, o.height, o.cameras);
  if (!isMotionName(o.motion))
    bad("--motion: unknown '" + o.motion + "' (known: " + motionNameList() + ")");
  if (o.detail < 1 || o.detail > 4) bad("--detail: must be 1..4, got " + std::to_string(o.detail));
  if (!(o.marker_radius_mm >= 0.5 && o.marker_radius_mm <= 5))
    bad("--marker-radius: must be 0.5..5 mm, got " + std::to_string(o.marker_radius_mm));
}

void writeClipYaml(const fs::path& path, const ClipOptions& o, const StripePatternSpec& ps,
                   int scanners) {
  YAML::Emitter y;
  y.SetDoublePrecision(10);  // 5.6, not 5.5999999999999996
  y << YAML::BeginMap;
  y << YAML::Key << "format" << YAML::Value << "handscan-clip/1";
  y << YAML::Key << "generator" << YAML::Value << "handscan sim generate";
  y << YAML::Key << "poses" << YAML::Value << o.poses;
  y << YAML::Key << "cameras" << YAML::Value << o.cameras;
  y << YAML::Key << "scanners" << YAML::Value << scanners;
  y << YAML::Key << "width" << YAML::Value << o.width;
  y << YAML::Key << "height" << YAML::Value << o.height;
  y << YAML::Key << "seed" << YAML::Value << o.seed;
  y << YAML::Key << "motion" << YAML::Value << o.motion;
  y << YAML::Key << "detail" << YAML::Value << o.detail;
  y << YAML::Key << "marker_radius_mm" << YAML::Value << o.marker_radius_mm;
  y << YAML::Key << "pixel_format" << YAML::Value
    << (o.format == PixelFormat::kBayerRG8 ? "BayerRG8" : "RGB8");
  y << YAML::Key << "unlit_frames" << YAML::Value << o.unlit;
  const auto& e = o.effects;
  y << YAML::Key << "effects" << YAML::Value << YAML::BeginMap;
  y << YAML::Key << "projector" << YAML::Value << e.projector << YAML::Key << "shadows"
    << YAML::Value << e.shadows << YAML::Key << "foreshortening" << YAML::Value << e.foreshortening
    << YAML::Key << "ambient" << YAML::Value << e.ambient << YAML::Key << "markers" << YAML::Value
    << e.markers << YAML::Key << "albedo_variation" << YAML::Value << e.albedo_variation
    << YAML::Key << "subsurface" << YAML::Value << e.subsurface << YAML::Key << "defocus"
    << YAML::Value << e.defocus << YAML::Key << "noise" << YAML::Value << e.noise;
  y << YAML::EndMap;
  writeModels(y, o);
  y << YAML::Key << "pattern" << YAML::Value << YAML::BeginMap;
  y << YAML::Key << "type" << YAML::Value << "de Bruijn stripes" << YAML::Key << "alphabet"
    << YAML::Value << ps.alphabet << YAML::Key << "window" << YAML::Value << ps.window << YAML::Key
    << "period_px" << YAML::Value << ps.period << YAML::Key << "duty" << YAML::Value << ps.duty
    << YAML::EndMap;
  y << YAML::Key << "depth_maps" << YAML::Value
    << "truth/depth/pose_NNNN/<camera>.npy: float32 HxW, z in the camera frame (mm), NaN = no "
       "surface";
  y << YAML::EndMap;
  std::ofstream f(path);
  f << y.c_str() << "\n";
  if (!f) throw std::runtime_error(path.string() + ": cannot write");
}

}  // namespace

cv::Mat toBgr(const cv::Mat& frame) {
  if (frame.channels() == 3) return frame;
  cv::Mat bgr;
  // OpenCV names Bayer layouts by the second row: RGGB (R at (0,0)) is its "BayerBG".
  cv::cvtColor(frame, bgr, cv::COLOR_BayerBG2BGR);
  return bgr;
}

std::string poseDir(int pose) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "pose_%04d", pose);
  return buf;
}

ExposureMotion exposureMotion(const MotionBlur& mb, const PosedSkin& from, const PosedSkin& to,
                              const std::vector<MarkerDisk>& disks_from,
                              const std::vector<MarkerDisk>& disks_to, bool backwards) {
  std::vector<Eigen::Vector3f> v(from.mesh.vertices.size()), d(disks_from.size());
  double sum2 = 0;
  for (size_t i = 0; i < v.size(); ++i) {
    v[i] = to.mesh.vertices[i] - from.mesh.vertices[i];
    sum2 += v[i].squaredNorm();
  }
  for (size_t i = 0; i < d.size(); ++i)
    d[i] = disks_to[i].center - disks_from[i].center;
  const double rms = v.empty() ? 0 : std::sqrt(sum2 / static_cast<double>(v.size()));
  const double travel = mb.speed_mm_s * mb.exposure_ms * 1e-3;  // mm in one exposure
  const float scale = static_cast<float>(rms > 1e-9 ? (backwards ? -1 : 1) * travel / rms : 0);
  for (auto& x : v)
    x *= scale;
  for (auto& x : d)
    x *= scale;
  return {std::move(v), std::move(d)};
}

ClipSummary generateClip(const ClipOptions& o,
                         const std::function<void(const ClipProgress&)>& progress) {
  validate(o);
  const auto t0 = std::chrono::steady_clock::now();
  auto elapsed = [&] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  };
  PartialFolder folder(o.out, o.force);  // refuses an existing --out unless forced
  const fs::path& tmp = folder.path();
  fs::create_directories(tmp / "frames");
  fs::create_directories(tmp / "truth" / "surface");
  fs::create_directories(tmp / "truth" / "depth");
  fs::create_directories(tmp / "truth" / "lit");

  ClipSummary sum;
  {
    if (progress) progress({"mesh", 0, 1, elapsed()});
    const HandGeometry hand = HandGeometry::load(HandGeometry::defaultPath());
    SkinOptions skin_options{voxelForDetail(o.detail), o.marker_radius_mm};
    if (o.deformation) {
      skin_options.deformation_scale = o.deformation->scale;
      skin_options.deformation_limit_mm = o.deformation->limit_mm;
    }
    const SkinModel skin(hand, skin_options);
    if (progress) progress({"mesh", 1, 1, elapsed()});

    RigOptions ro;
    ro.cameras = o.cameras;
    ro.width = o.width;
    ro.height = o.height;
    ro.seed = o.seed;
    const RigCalibration rig = makeRig(ro);
    const StripePattern pattern;
    saveRig(rig, tmp / "rig.yaml");
    writeImage(tmp / "pattern.png", pattern.render());
    skin.handModel().save(tmp / "hand.yaml");
    int scanners = 0;
    for (const auto& c : rig.cameras)
      scanners += c.role == CameraRole::kScanner;
    writeClipYaml(tmp / "clip.yaml", o, pattern.spec(), scanners);

    std::ofstream seg_csv(tmp / "truth" / "segments.csv");
    std::ofstream mk_csv(tmp / "truth" / "markers.csv");
    std::ofstream jt_csv(tmp / "truth" / "joints.csv");
    seg_csv << "pose,segment,qw,qx,qy,qz,tx,ty,tz\n";
    mk_csv << "pose,segment,marker,x,y,z\n";
    jt_csv << "pose,segment,flex_deg,abd_deg,twist_deg\n";
    seg_csv.precision(9);
    mk_csv.precision(9);
    jt_csv.precision(6);

    SceneRenderer renderer;
    renderer.setProjector(rig.projector, &pattern);
    if (o.skin_surface) {  // its hairs where the clip's seed grows them
      SkinSurface surface = *o.skin_surface;
      surface.seed = o.seed;
      renderer.setSkinDetail(std::make_shared<const SkinDetail>(skin, surface));
    }
    RenderOptions ropt;
    ropt.effects = o.effects;
    ropt.format = o.format;
    static_cast<PhysicalModels&>(ropt) = o;
    std::optional<PosedSkin> next_posed;  // with motion blur: pose k + 1, posed for pose k
    tbb::task_group writers;
    for (int k = 0; k < o.poses; ++k) {
      const HandPose pose = scriptedPose(hand, o.motion, k, o.poses, o.seed);
      const PosedSkin posed = next_posed ? std::move(*next_posed) : skin.pose(pose);
      next_posed.reset();
      for (float d : posed.deform_mm)
        sum.max_deform_mm = std::max(sum.max_deform_mm, std::abs(double(d)));
      const auto& segs = hand.segments();
      for (size_t s = 0; s < segs.size(); ++s) {
        const Eigen::Isometry3d& T = pose.world_from_segment[s];
        const Eigen::Quaterniond q = canonical(Eigen::Quaterniond(T.linear()));
        seg_csv << k << ',' << segs[s].name << ',' << q.w() << ',' << q.x() << ',' << q.y() << ','
                << q.z() << ',' << T.translation().x() << ',' << T.translation().y() << ','
                << T.translation().z() << '\n';
        const double r2d = 180.0 / M_PI;
        jt_csv << k << ',' << segs[s].name << ',' << pose.angles[s][0] * r2d << ','
               << pose.angles[s][1] * r2d << ',' << pose.angles[s][2] * r2d << '\n';
      }
      for (const auto& m : skin.markers()) {
        const Eigen::Vector3d p = pose.world_from_segment[m.segment] * m.local_position;
        mk_csv << k << ',' << segs[m.segment].name << ',' << m.name << ',' << p.x() << ',' << p.y()
               << ',' << p.z() << '\n';
      }
      const std::vector<MarkerDisk> disks =
          o.effects.markers ? skin.markerDisks(pose) : std::vector<MarkerDisk>{};
      renderer.setScene(posed.mesh, posed.normals, skin.reference().vertices, disks);
      if (o.motion_blur && o.poses > 1) {
        // The path towards the next pose (from the one before, for the last).
        const bool backwards = k + 1 == o.poses;
        const HandPose other =
            scriptedPose(hand, o.motion, backwards ? k - 1 : k + 1, o.poses, o.seed);
        PosedSkin other_posed = skin.pose(other);
        const ExposureMotion moved = exposureMotion(
            *o.motion_blur, posed, other_posed, disks,
            o.effects.markers ? skin.markerDisks(other) : std::vector<MarkerDisk>{}, backwards);
        renderer.setMotion(moved.vertices, moved.markers);
        if (!backwards) next_posed = std::move(other_posed);
      }
      const fs::path frames = tmp / "frames" / poseDir(k);
      fs::create_directories(frames);
      if (o.surface_truth) {
        std::vector<int> seg_ids(skin.vertexSegment().begin(), skin.vertexSegment().end());
        writePly(tmp / "truth" / "surface" / (poseDir(k) + ".ply"), posed.mesh,
                 {{"deform_mm", posed.deform_mm}, {"nonrigid_mm", posed.nonrigid_mm}},
                 {{"segment", seg_ids}});
        ++sum.files;
      }
      for (size_t c = 0; c < rig.cameras.size(); ++c) {
        const auto& cam = rig.cameras[c];
        const bool truth = cam.role == CameraRole::kScanner;
        ropt.noise_seed = (o.seed * 1000003ull + static_cast<uint64_t>(k)) * 257 + c;
        if (ropt.sensor)  // each camera's own fixed pattern, the same in every pose
          ropt.sensor->pattern_seed = o.seed * 1009 + c;
        if (ropt.lens)  // each camera's prism its own way
          ropt.lens->thin_prism_angle = thinPrismAngle(o.seed, c);
        if (o.motion_blur) ropt.exposure_offset = exposureOffset(*o.motion_blur, o.seed, k, c);
        auto view = std::make_shared<RenderedView>(renderer.render(cam, ropt, truth));
        sum.rays += view->rays;
        const fs::path depth_dir = tmp / "truth" / "depth" / poseDir(k);
        const fs::path lit_dir = tmp / "truth" / "lit" / poseDir(k);
        writers.run([view, frames, depth_dir, lit_dir, truth, name = cam.name] {
          writeImage(frames / (name + ".png"), view->image);
          if (truth) {
            fs::create_directories(depth_dir);
            fs::create_directories(lit_dir);
            FloatImage d{view->depth.rows, view->depth.cols, {}};
            d.data.assign(view->depth.begin<float>(), view->depth.end<float>());
            writeNpy(depth_dir / (name + ".npy"), d);
            writeImage(lit_dir / (name + ".png"), view->lit);
          }
        });
        sum.files += truth ? 3 : 1;
        if (o.unlit) {
          // The same exposure with the projector dark: ambient light and the markers only.
          RenderOptions dark = ropt;
          dark.projector_on = false;
          auto unlit = std::make_shared<RenderedView>(renderer.render(cam, dark, false));
          sum.rays += unlit->rays;
          writers.run([unlit, frames, name = cam.name] {
            writeImage(frames / (name + "_unlit.png"), unlit->image);
          });
          ++sum.files;
        }
      }
      writers.wait();
      if (progress) progress({"render", k + 1, o.poses, elapsed()});
    }
    writers.wait();
    seg_csv.close();
    mk_csv.close();
    jt_csv.close();
    if (!seg_csv || !mk_csv || !jt_csv) throw std::runtime_error("cannot write truth CSV files");
    sum.cameras = static_cast<int>(rig.cameras.size());
    sum.scanners = scanners;
    sum.markers = static_cast<int>(skin.markers().size());
    sum.triangles = skin.reference().triangles.size();
    sum.files += 8;
  }
  folder.commit();
  sum.dir = folder.out();
  sum.poses = o.poses;
  sum.seconds = elapsed();
  return sum;
}

int writeContactSheet(const fs::path& clip, int pose, const fs::path& out_png, int tile_width) {
  const RigCalibration rig = loadRig(clip / "rig.yaml");
  const fs::path frames = clip / "frames" / poseDir(pose);
  if (!fs::is_directory(frames))
    throw std::invalid_argument("--pose: " + std::to_string(pose) + " is not in " + clip.string() +
                                " (no " + frames.string() + ")");
  const int n = static_cast<int>(rig.cameras.size());
  const int cols = static_cast<int>(std::ceil(std::sqrt(n * 1.5)));
  const int rows = (n + cols - 1) / cols;
  const auto& c0 = rig.cameras[0];
  const int tw = tile_width, th = tile_width * c0.height / c0.width;
  cv::Mat sheet(rows * th, cols * tw, CV_8UC3, cv::Scalar(24, 24, 24));
  int placed = 0;
  for (int i = 0; i < n; ++i) {
    const auto& cam = rig.cameras[i];
    const fs::path f = frames / (cam.name + ".png");
    cv::Mat img = cv::imread(f.string(), cv::IMREAD_UNCHANGED);
    if (img.empty()) continue;
    cv::Mat tile;
    cv::resize(toBgr(img), tile, cv::Size(tw, th), 0, 0, cv::INTER_AREA);
    const std::string label = cam.name + (cam.role == CameraRole::kScanner ? " scanner" : "");
    cv::putText(tile, label, {6, 18}, cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(255, 255, 255), 1,
                cv::LINE_AA);
    tile.copyTo(sheet(cv::Rect((i % cols) * tw, (i / cols) * th, tw, th)));
    ++placed;
  }
  if (placed == 0) throw std::runtime_error(frames.string() + ": no frames found");
  if (!cv::imwrite(out_png.string(), sheet))
    throw std::runtime_error(out_png.string() + ": cannot write");
  return placed;
}

}  // namespace handscan::sim
