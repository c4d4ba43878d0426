#include "clients/handscan/sim_command.h"

#include <unistd.h>

#include <cstdio>
#include <functional>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>

#include "simulator/calibration_clip.h"
#include "simulator/clip.h"
#include "simulator/motion.h"

namespace handscan::cli {
namespace {

using nlohmann::json;

struct GenerateArgs {
  sim::ClipOptions clip;
  std::string format = "bayer";
  std::string preset;  // default: realistic, and ideal for --target charuco (below)
  std::vector<std::string> effects, disable;
  std::string target = "hand";
  std::string board;
  bool poses_given = false;
  int projector_poses = sim::CalibrationClipOptions{}.projector_poses;
  bool json = false;
};

struct SheetArgs {
  std::string clip, out;
  int pose = 0, tile = 400;
  bool json = false;
};

// What the summary of either target says: the clip made, its poses and cameras, the options it
// was made with, its files and the time it took.
json clipSummaryJson(const sim::ClipSummary& s, uint64_t seed, int width, int height,
                     PixelFormat format) {
  return {{"clip", s.dir.string()},
          {"poses", s.poses},
          {"seed", seed},
          {"cameras", s.cameras},
          {"width", width},
          {"height", height},
          {"pixel_format", toString(format)},
          {"files", s.files},
          {"seconds", s.seconds}};
}

// `sim generate --target charuco`: a calibration capture instead of the hand.
void runCalibrationTarget(const GenerateArgs& a,
                          const std::function<void(const sim::ClipProgress&)>& progress) {
  // A printed board held still takes the lens, the sensor and the projector as built; the
  // skin's models, the room's light (the board clips light their own) and motion do not apply.
  for (const std::string& e : a.effects)
    if (e == "scatter" || e == "deformation" || e == "room" || e == "motion_blur" || e == "surface")
      throw CLI::ValidationError("--effects", "--target charuco: '" + e +
                                                  "' does not apply to a calibration board (it "
                                                  "takes lens, sensor and projection)");
  sim::CalibrationClipOptions o;
  o.lens = a.clip.lens;
  o.sensor = a.clip.sensor;
  o.projection = a.clip.projection;
  o.out = a.clip.out;
  o.poses = a.poses_given ? a.clip.poses : o.poses;
  o.projector_poses = a.projector_poses;
  o.width = a.clip.width;
  o.height = a.clip.height;
  o.cameras = a.clip.cameras;
  o.seed = a.clip.seed;
  o.format = a.clip.format;
  o.noise = a.clip.effects.noise;
  o.defocus = a.clip.effects.defocus;
  o.force = a.clip.force;
  if (!a.board.empty()) o.board = calib::parseBoardSpec(a.board);
  const sim::ClipSummary s = sim::generateCalibrationClip(o, progress);
  json j = clipSummaryJson(s, o.seed, o.width, o.height, o.format);
  j["target"] = "charuco";
  j["board"] = o.board.toString();
  j["camera_poses"] = o.poses;
  j["projector_poses"] = o.projector_poses;
  if (a.json) {
    std::printf("%s\n", j.dump(2).c_str());
    return;
  }
  std::printf("calibration clip: %s\n", s.dir.c_str());
  std::printf(
      "  %d board poses (pose 0 on the table), then %d for the projector (room-lit, then "
      "projector-lit), board %s, %d cameras %dx%d\n",
      o.poses, o.projector_poses, o.board.toString().c_str(), s.cameras, o.width, o.height);
  std::printf(
      "  %zu files in %.1f s: target.yaml rig.yaml (nominal) clip.yaml frames/ "
      "truth/{rig.yaml,board_poses.csv}\n",
      s.files, s.seconds);
}

void runGenerate(GenerateArgs& a) {
  if (a.format == "bayer")
    a.clip.format = PixelFormat::kBayerRG8;
  else if (a.format == "rgb")
    a.clip.format = PixelFormat::kRGB8;
  else
    throw CLI::ValidationError("--format", "expected bayer or rgb, got '" + a.format + "'");
  // std::invalid_argument naming the option: main() says it and exits 2.
  // New clips are realistic; calibration clips do not take the physical models yet.
  if (a.preset.empty()) a.preset = a.target == "charuco" ? "ideal" : "realistic";
  sim::applyPreset(a.clip, a.preset);
  for (const auto& e : a.effects)
    sim::setEffect(a.clip, e, true, "--effects");
  for (const auto& d : a.disable)
    sim::setEffect(a.clip, d, false, "--disable");
  const bool tty = ::isatty(STDERR_FILENO);
  auto progress = [tty](const sim::ClipProgress& p) {
    if (p.stage == "mesh") {
      if (p.done == 0) std::fprintf(stderr, "sim: meshing and skinning the hand...\n");
      return;
    }
    const double per = p.seconds / std::max(p.done, 1);
    std::fprintf(stderr, "%ssim: rendered pose %d/%d  %.1f s elapsed, ~%.0f s left%s",
                 tty ? "\r" : "", p.done, p.total, p.seconds, per * (p.total - p.done),
                 tty ? "   " : "\n");
    if (tty && p.done == p.total) std::fprintf(stderr, "\n");
  };
  if (a.target == "charuco") {
    runCalibrationTarget(a, progress);
    return;
  }
  if (a.target != "hand")
    throw CLI::ValidationError("--target", "expected hand or charuco, got '" + a.target + "'");
  if (!a.board.empty()) throw CLI::ValidationError("--board", "only for --target charuco");
  const sim::ClipSummary s = sim::generateClip(a.clip, progress);
  json j = clipSummaryJson(s, a.clip.seed, a.clip.width, a.clip.height, a.clip.format);
  j["motion"] = a.clip.motion;
  j["scanners"] = s.scanners;
  j["markers"] = s.markers;
  j["triangles"] = s.triangles;
  j["max_deform_mm"] = s.max_deform_mm;
  j["rays"] = s.rays;
  if (a.json) {
    std::printf("%s\n", j.dump(2).c_str());
    return;
  }
  std::printf("clip: %s\n", s.dir.c_str());
  std::printf("  %d poses (motion %s, seed %llu), %d cameras %dx%d (%d scanners), %d markers\n",
              s.poses, a.clip.motion.c_str(), static_cast<unsigned long long>(a.clip.seed),
              s.cameras, a.clip.width, a.clip.height, s.scanners, s.markers);
  std::printf("  skin mesh %zu triangles, true deformation up to %.2f mm\n", s.triangles,
              s.max_deform_mm);
  std::printf("  %zu files, %.1f Mrays in %.1f s\n", s.files, s.rays / 1e6, s.seconds);
  std::printf(
      "  rig.yaml hand.yaml clip.yaml pattern.png frames/ truth/{segments,markers,joints}.csv "
      "truth/surface/ truth/depth/ truth/lit/\n");
}

void runContactSheet(const SheetArgs& a) {
  const int n = sim::writeContactSheet(a.clip, a.pose, a.out, a.tile);
  if (a.json) {
    const json j = {{"clip", a.clip},
                    {"pose", a.pose},
                    {"output", a.out},
                    {"views", n},
                    {"tile_width", a.tile}};
    std::printf("%s\n", j.dump(2).c_str());
    return;
  }
  std::printf("contact sheet: %s (%d views of pose %d)\n", a.out.c_str(), n, a.pose);
}

}  // namespace

void addSimCommand(CLI::App& app) {
  CLI::App* sim = app.add_subcommand("sim", "Simulated clips with ground truth");
  sim->require_subcommand(1);

  auto args = std::make_shared<GenerateArgs>();
  CLI::App* gen = sim->add_subcommand("generate", "Render a simulated clip of the rig");
  gen->add_option("--out", args->clip.out, "Output folder (must not exist unless --force)")
      ->required();
  gen->add_option("--poses", args->clip.poses,
                  "Number of poses; pose 0 is the reference pose (--target charuco: 80 by "
                  "default, pose 0 the board on the table)")
      ->capture_default_str()
      ->each([args](const std::string&) { args->poses_given = true; });
  gen->add_option("--target", args->target,
                  "What the rig sees: hand, or charuco (a calibration board moved through the "
                  "volume, for handscan calibrate)")
      ->capture_default_str();
  gen->add_option(
      "--board", args->board,
      "--target charuco: the board, charuco:<x>x<y>:<square_mm>:<marker_mm>[:<dict>[:<margin>]] "
      "or a board YAML file (default " +
          calib::BoardSpec{}.toString() + ")");
  gen->add_option("--projector-poses", args->projector_poses,
                  "--target charuco: board poses facing the projector, each recorded twice (room "
                  "light, then the projector's pattern)")
      ->capture_default_str();
  gen->add_option("--width", args->clip.width, "Camera width (px)")->capture_default_str();
  gen->add_option("--height", args->clip.height, "Camera height (px)")->capture_default_str();
  gen->add_option("--cameras", args->clip.cameras, "Number of cameras")->capture_default_str();
  gen->add_option("--seed", args->clip.seed, "Seed of the motion, rig jitter and noise")
      ->capture_default_str();
  gen->add_option("--motion", args->clip.motion,
                  "Motion script: " + sim::motionNameList() +
                      " (survey: the whole hand turns palm up and back, for the scanners)")
      ->capture_default_str();
  gen->add_option("--detail", args->clip.detail, "Skin mesh detail 1..4 (2: >100k triangles)")
      ->capture_default_str();
  gen->add_option("--marker-radius", args->clip.marker_radius_mm, "Marker disk radius (mm)")
      ->capture_default_str();
  gen->add_option("--format", args->format, "Pixel format: bayer (BayerRG8) or rgb (RGB8)")
      ->capture_default_str();
  gen->add_option(
      "--preset", args->preset,
      "realistic (the default: the lens, the skin's scattering, surface and deformation, the "
      "sensor, the projector, the room's light, motion; docs/sim.md) or ideal "
      "(constant blurs, Gaussian noise; the default for --target charuco)");
  gen->add_option("--effects", args->effects,
                  "Switch effects on, after the preset: " + sim::effectNames())
      ->delimiter(',');
  gen->add_option("--disable", args->disable,
                  "Switch effects off, after the preset: " + sim::effectNames())
      ->delimiter(',');
  gen->add_flag(
      "--no-surface", [args](int64_t) { args->clip.surface_truth = false; },
      "Skip the per-pose truth surface PLY files");
  gen->add_flag("--unlit", args->clip.unlit,
                "Also render every view with the projector off (cam_NN_unlit.png), which the sim "
                "cameras serve for triggers that did not light it");
  gen->add_flag("--force", args->clip.force, "Replace an existing clip at --out");
  gen->add_flag("--json", args->json, "Print the clip summary as one JSON document on stdout");
  gen->callback([args] { runGenerate(*args); });

  auto sheet = std::make_shared<SheetArgs>();
  CLI::App* cs = sim->add_subcommand("contact-sheet", "All views of one pose in one picture");
  cs->add_option("clip", sheet->clip, "Clip folder")->required()->check(CLI::ExistingDirectory);
  cs->add_option("--pose", sheet->pose, "Pose index")->capture_default_str();
  cs->add_option("--out", sheet->out, "Output PNG")->required();
  cs->add_option("--tile", sheet->tile, "Width of one view (px)")
      ->capture_default_str()
      ->check(CLI::Range(16, 4096));
  cs->add_flag("--json", sheet->json, "Print the result as one JSON document on stdout");
  cs->callback([sheet] { runContactSheet(*sheet); });
}

}  // namespace handscan::cli
