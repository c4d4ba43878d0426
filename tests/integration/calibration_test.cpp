// `handscan calibrate` end to end on small simulated captures: a ChArUco clip (the board moved
// for the cameras, then held facing the projector) calibrated against its truth, the errors a
// user meets, a calibration recorded by the daemon as a session, and the bumped-camera check on
// an ordinary clip with one camera's calibration moved by 1 mm or by 0.1°.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <tuple>
#include <vector>

#include "daemon/daemon_config.h"
#include "daemon/rig_factory.h"
#include "daemon/session.h"
#include "processing/calibration/bump_check.h"
#include "processing/calibration/rig_compare.h"
#include "simulator/calibration_clip.h"
#include "simulator/clip.h"
#include "tests/support/board_clip.h"
#include "tests/support/run_command.h"
#include "tests/support/shared_inputs.h"
#include "tests/support/sim_session.h"
#include "tests/support/temp_dir.h"

namespace handscan {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using ::testing::HasSubstr;
using testing::run;

const std::string kTool = HANDSCAN_PATH;

fs::path scratch() {
  static const fs::path dir = testing::emptyPidDir("calibration_test");
  return dir;
}

// The board clip is made once per ctest run (the Calibrate.Inputs fixture) and only read.
testing::SharedInputs& boardInputs() {
  static testing::SharedInputs inputs("calibration_test");
  return inputs;
}

// The suites' board clip (tests/support/board_clip.h), with its 12 projector poses.
const fs::path& boardClip() {
  static const fs::path clip = [] {
    boardInputs().prepare([](const fs::path& dir) {
      sim::generateCalibrationClip(testing::boardClipOptions(dir / "board"));
    });
    return boardInputs().dir() / "board";
  }();
  return clip;
}

// The board clip's cameras' half (its first 40 poses, linked) in `dir`, with or without its
// target.yaml.
fs::path camerasOnly(const fs::path& dir, bool with_target) {
  fs::remove_all(dir);
  fs::create_directories(dir / "frames");
  fs::copy(boardClip() / "rig.yaml", dir / "rig.yaml");
  if (with_target) fs::copy(boardClip() / "target.yaml", dir / "target.yaml");
  for (int k = 0; k < testing::boardClipOptions({}).poses; ++k)
    fs::create_directory_symlink(boardClip() / "frames" / sim::poseDir(k),
                                 dir / "frames" / sim::poseDir(k));
  std::ofstream(dir / "clip.yaml")
      << "format: handscan-clip/1\nposes: " << testing::boardClipOptions({}).poses << "\n";
  return dir;
}

// The fixture ctest runs first: the board clip every Calibrate case reads is complete.
TEST(Calibrate, Inputs) {
  EXPECT_TRUE(fs::exists(boardClip() / "truth" / "rig.yaml"));
  EXPECT_TRUE(boardInputs().complete());
}

TEST(Calibrate, RecoversTheSimulatedRig) {
  const fs::path out = scratch() / "est" / "rig.yaml";
  // From the clip's nominal rig.yaml, the projector a few mm and tenths of a degree off.
  const auto r = run(kTool + " calibrate " + boardClip().string() + " --out " + out.string() +
                     " --projector --json");
  ASSERT_EQ(r.status, 0) << r.err;
  const json j = json::parse(r.out);
  EXPECT_TRUE(j.at("complete").get<bool>());
  // At half the rig's resolution and with 40 poses; the full-size figures are in
  // docs/calibration.md.
  EXPECT_LT(j.at("rms_px").get<double>(), 0.25);
  for (const auto& c : j.at("cameras")) {
    EXPECT_LT(c.at("rms_px").get<double>(), 0.3) << c.at("name");
    EXPECT_GE(c.at("views").get<int>(), 6) << c.at("name");
  }
  // What the rest of the system reads, in the world frame of the table board.
  const RigCalibration est = loadRig(out), truth = loadRig(boardClip() / "truth" / "rig.yaml");
  const calib::RigDifference d = calib::compareRigs(est, truth, false);
  std::printf(
      "8 cameras 800x600, 40 poses: RMS %.3f px, centres worst %.3f mm, orientation "
      "worst %.4f deg\n",
      j.at("rms_px").get<double>(), d.worst_center_mm, d.worst_rotation_deg);
  EXPECT_TRUE(d.missing.empty());
  EXPECT_LT(d.worst_center_mm, 1.0);
  EXPECT_LT(d.worst_rotation_deg, 0.15);
  // The projector, from its stripes and the pattern's edges on the board's margin: the clip
  // lists its lit sets, each after the room-lit set of the same board pose.
  const store::Recording rec(boardClip());
  ASSERT_EQ(rec.sets().size(), 64u);
  for (const auto& set : rec.sets())
    EXPECT_EQ(set.projector_lit, set.seq >= 40 && set.seq % 2 == 1) << set.seq;
  const json& pj = j.at("projector_calibration");
  const calib::DeviceDifference nominal =
      calib::compareRigs(loadRig(boardClip() / "rig.yaml"), truth, false).projector;
  std::printf(
      "projector: %d stripe centres RMS %.3f px, %d edge points RMS %.3f rows; centre %.3f mm "
      "(along the stripes %.3f), %.4f deg, columns %.3f px (nominal: %.3f mm, %.3f deg, %.2f "
      "px)\n",
      pj.at("observations").get<int>(), pj.at("rms_px").get<double>(),
      pj.at("edge_points").get<int>(), pj.at("edge_rms_rows").get<double>(), d.projector.center_mm,
      d.projector.center_along_mm, d.projector.rotation_deg, d.projector.column_px,
      nominal.center_mm, nominal.rotation_deg, nominal.column_px);
  EXPECT_EQ(pj.at("frame_sets_used").get<int>(), 12);
  EXPECT_TRUE(pj.at("rows").get<bool>());
  EXPECT_LT(pj.at("rms_px").get<double>(), 0.3);
  EXPECT_GT(nominal.center_mm, 1.0);
  EXPECT_LT(d.projector.center_mm, 0.5);
  EXPECT_LT(d.projector.rotation_deg, 0.05);
  EXPECT_LT(d.projector.column_px, 0.3);
  EXPECT_THAT(j.at("projector").get<std::string>(), HasSubstr("calibrated from 12"));
  EXPECT_TRUE(fs::exists(scratch() / "est" / "rig_calibration.json"));
  // The record travels in rig.yaml.
  EXPECT_THAT(testing::readAll(out), HasSubstr("calibration:"));
  // compare prints the same figures.
  const auto c = run(kTool + " calibrate compare " + out.string() + " " +
                     (boardClip() / "truth" / "rig.yaml").string() + " --no-align --json");
  ASSERT_EQ(c.status, 0) << c.err;
  EXPECT_NEAR(json::parse(c.out).at("worst_center_mm").get<double>(), d.worst_center_mm, 1e-9);
  // The errors (after the alignment of the centres) in the σ the calibration predicted: a 3-D
  // Gaussian error's norm is within 3 times its largest axis' σ in 97 % of draws and within 4σ
  // in 99.9 %; its RMS over the cameras at most √3 of it.
  const auto s = run(kTool + " calibrate compare " + out.string() + " " +
                     (boardClip() / "truth" / "rig.yaml").string() + " --json");
  ASSERT_EQ(s.status, 0) << s.err;
  const json cj = json::parse(s.out);
  ASSERT_TRUE(cj.contains("sigma")) << "the record's σ was read";
  EXPECT_EQ(cj["sigma"]["cameras"].get<size_t>(), 8u);
  double centre2 = 0, rotation2 = 0;
  for (const auto& cam : cj["cameras"]) {
    const double c_in = cam.at("center_in_sigma"), r_in = cam.at("rotation_in_sigma");
    std::printf("%s: centre %.3f mm = %.2f σ, orientation %.4f° = %.2f σ\n",
                cam["name"].get<std::string>().c_str(), cam["center_mm"].get<double>(), c_in,
                cam["rotation_deg"].get<double>(), r_in);
    EXPECT_LT(c_in, 4) << cam["name"];
    EXPECT_LT(r_in, 4) << cam["name"];
    centre2 += c_in * c_in / 8;
    rotation2 += r_in * r_in / 8;
  }
  EXPECT_LT(std::sqrt(centre2), 1.25 * std::sqrt(3.0)) << "the centres' σ is not too small";
  EXPECT_LT(std::sqrt(rotation2), 1.25 * std::sqrt(3.0)) << "the orientations' σ is not too small";
  EXPECT_LE(cj["sigma"]["beyond_3_sigma"].size(), 2u) << cj["sigma"].dump();

  // --clip: the board clip's lens has no thin prism, so the truth is what the model holds.
  const std::string truth_yaml = (boardClip() / "truth" / "rig.yaml").string();
  auto ideal = run(kTool + " calibrate compare " + out.string() + " " + truth_yaml + " --clip " +
                   boardClip().string() + " --json");
  ASSERT_EQ(ideal.status, 0) << ideal.err;
  EXPECT_TRUE(json::parse(ideal.out).at("model_fit").is_null()) << ideal.out;
  // The same truth as a clip whose lenses had a prism: the comparison against the model's best
  // fit is judged by the same σ, and the fit's bias is the turn of 2 × 5e-4 rad it must make
  // (model_fit_test).
  const fs::path prism = scratch() / "prism_clip";
  fs::create_directories(prism / "truth");
  fs::copy_file(truth_yaml, prism / "truth" / "rig.yaml", fs::copy_options::overwrite_existing);
  std::ofstream(prism / "clip.yaml")
      << "format: handscan-clip/1\nseed: 1\nmodels:\n  lens:\n    thin_prism: 0.0005\n";
  auto with = run(kTool + " calibrate compare " + out.string() + " " + truth_yaml + " --clip " +
                  prism.string() + " --json");
  ASSERT_EQ(with.status, 0) << with.err;
  const json wj = json::parse(with.out);
  ASSERT_TRUE(wj.at("model_fit").is_object()) << with.out;
  EXPECT_EQ(wj["model_fit"]["sigma"]["cameras"].get<size_t>(), 8u);
  EXPECT_EQ(wj["model_fit"]["cameras"].size(), 8u);
  EXPECT_NEAR(wj["model_bias"]["median_rotation_deg"].get<double>(), 2 * 5e-4 * 180 / M_PI, 0.005);
  EXPECT_LT(wj["model_bias"]["worst_center_mm"].get<double>(), 0.01);
  const auto text = run(kTool + " calibrate compare " + out.string() + " " + truth_yaml +
                        " --clip " + prism.string());
  EXPECT_THAT(text.out, HasSubstr("against the best fit"));
  EXPECT_THAT(text.out, HasSubstr("the model's bias"));
  // Bad input: exit status 2, the file, field and value named, nothing on stdout. A clip.yaml
  // that is no YAML, a seed that is negative, a prism of no lens; and a b that is not the clip's
  // truth (the two comparisons would be of different rigs).
  for (const auto& [yaml, b, expect] :
       std::vector<std::tuple<std::string, std::string, std::string>>{
           {"models: [\n", truth_yaml, "clip.yaml"},
           {"seed: -4\nmodels:\n  lens:\n    thin_prism: 0.0005\n", truth_yaml, "seed"},
           {"seed: 1\nmodels:\n  lens:\n    thin_prism: 1e300\n", truth_yaml, "1e+300"},
           {"seed: 1\nmodels:\n  lens:\n    thin_prism: 0.0005\n", out.string(), "another rig"}}) {
    std::ofstream(prism / "clip.yaml") << yaml;
    auto bad = run(kTool + " calibrate compare " + out.string() + " " + b + " --clip " +
                   prism.string() + " --json");
    EXPECT_EQ(bad.status, 2) << yaml;
    EXPECT_THAT(bad.err, HasSubstr(expect)) << yaml;
    EXPECT_TRUE(bad.out.empty()) << bad.out;
  }
}

TEST(Calibrate, ErrorsNameWhatIsWrong) {
  const std::string clip = boardClip().string();
  const fs::path out = scratch() / "bad" / "rig.yaml";
  auto r =
      run(kTool + " calibrate " + clip + " --out " + out.string() + " --board charuco:11x9:20:25");
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("marker_mm"));
  // Too few views for every camera: refused, nothing written, the cameras named. (One camera
  // short of views is refused with status 1 unless --allow-partial: rig_solver_test.)
  r = run(kTool + " calibrate " + clip + " --out " + out.string() + " --min-views 1000");
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("cam_07: too few views"));
  EXPECT_THAT(r.err, HasSubstr("too few views"));
  EXPECT_FALSE(fs::exists(out));
  // An existing output is kept.
  fs::create_directories(out.parent_path());
  { std::ofstream(out) << "keep\n"; }
  r = run(kTool + " calibrate " + clip + " --out " + out.string());
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("--force"));
  EXPECT_EQ(testing::readAll(out), "keep\n");
  fs::remove(out);
  r = run(kTool + " calibrate " + clip + " --out " + out.string() + " --projector --no-projector");
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("pass one of them"));
  // The same capture without its projector-lit sets: --projector refuses, nothing written;
  // without it the nominal projector is carried over, and the record says so.
  const fs::path cams_only = camerasOnly(scratch() / "cameras_only", true);
  r = run(kTool + " calibrate " + cams_only.string() + " --out " + out.string() + " --projector");
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("no projector-lit frame sets"));
  EXPECT_FALSE(fs::exists(out));
  r = run(kTool + " calibrate " + cams_only.string() + " --out " + out.string() +
          " --no-report --json");
  ASSERT_EQ(r.status, 0) << r.err;
  const json j = json::parse(r.out);
  EXPECT_THAT(j.at("projector").get<std::string>(),
              HasSubstr("not calibrated (no projector-lit frame sets)"));
  EXPECT_TRUE(j.at("projector_calibration").is_null());
  const PinholeModel kept = loadRig(out).projector, nominal = loadRig(clip + "/rig.yaml").projector;
  EXPECT_TRUE(kept.R.isApprox(nominal.R, 1e-9));
  EXPECT_TRUE(kept.t.isApprox(nominal.t, 1e-9));
}

// An ordinary clip and its calibration with one camera moved: the camera that moved is
// flagged, the others are not, and an unmoved calibration flags none.
TEST(BumpCheck, FlagsTheMovedCameraOnly) {
  sim::ClipOptions o;
  o.out = scratch() / "hand";
  o.poses = 3;
  o.width = 800;
  o.height = 600;
  o.surface_truth = false;
  sim::generateClip(o);
  const store::Recording rec(o.out);
  for (const auto& set : rec.sets())  // a hand clip is lit throughout
    EXPECT_TRUE(set.projector_lit) << set.seq;
  const RigCalibration rig = loadRig(o.out / "rig.yaml");
  const calib::BumpReport clean = calib::checkBumpedCameras(rec, rig);
  EXPECT_TRUE(clean.moved.empty()) << clean.moved.front();
  int judged = 0;
  double worst = 0;
  for (const auto& c : clean.cameras) {
    judged += c.judged;
    if (c.judged) worst = std::max(worst, c.offset_px.norm());
  }
  EXPECT_GE(judged, 25);
  std::printf("unmoved: %d cameras judged, worst offset %.3f px\n", judged, worst);

  const int moved = rig.cameraIndex("cam_05");
  ASSERT_GE(moved, 0);
  auto check = [&](const Eigen::Isometry3d& motion, const char* what) {
    RigCalibration bumped = rig;
    auto& cam = bumped.cameras[static_cast<size_t>(moved)];
    // The camera's calibration moved by `motion` in the camera's own frame.
    const Eigen::Isometry3d cam_from_world = [&] {
      Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
      T.linear() = cam.R;
      T.translation() = cam.t;
      return T;
    }();
    const Eigen::Isometry3d next = motion * cam_from_world;
    cam.R = next.linear();
    cam.t = next.translation();
    const calib::BumpReport r = calib::checkBumpedCameras(rec, bumped);
    std::printf("%s: cam_05 offset %.3f px\n", what,
                r.cameras[static_cast<size_t>(moved)].offset_px.norm());
    EXPECT_THAT(r.moved, ::testing::ElementsAre("cam_05")) << what;
  };
  Eigen::Isometry3d shift = Eigen::Isometry3d::Identity();
  shift.translation() = Eigen::Vector3d(1, 0, 0);  // 1 mm across the view
  check(shift, "moved 1 mm");
  Eigen::Isometry3d turn = Eigen::Isometry3d::Identity();
  turn.linear() = Eigen::AngleAxisd(0.1 * M_PI / 180, Eigen::Vector3d::UnitY()).toRotationMatrix();
  check(turn, "turned 0.1 deg");
  // The CLI says so with exit status 3.
  const fs::path bumped_yaml = scratch() / "bumped.yaml";
  {
    RigCalibration b = rig;
    b.cameras[static_cast<size_t>(moved)].t += Eigen::Vector3d(1, 0, 0);
    saveRig(b, bumped_yaml);
  }
  const auto r = run(kTool + " calibrate check " + o.out.string() + " --rig " +
                     bumped_yaml.string() + " --json");
  EXPECT_EQ(r.status, 3) << r.err;
  EXPECT_EQ(json::parse(r.out).at("moved"), json::array({"cam_05"}));
}

class RemoveScratch : public ::testing::Environment {
 public:
  void TearDown() override { fs::remove_all(scratch()); }
};
const auto* const kRemoveScratch = ::testing::AddGlobalTestEnvironment(new RemoveScratch);

// A calibration capture recorded as an ordinary session: sim cameras serving the board clip's
// cameras' half, the daemon recording every frame set with the board named in the session's
// metadata (as `handscanctl session start --purpose calibration --meta board=SPEC` does), then
// `handscan calibrate SESSION` reading the session store, against the clip's true calibration.
TEST(CalibrationSession, CalibratesFromTheRecordedSession) {
  const testing::TempDir dir("handscan_calibration_session");
  // The cameras' half (the simulated rig serves poses whatever is lit), without its target.yaml:
  // the session's metadata must name the board.
  const sim::CalibrationClipOptions o = testing::boardClipOptions(dir / "clip");
  camerasOnly(o.out, false);

  DaemonConfig cfg = testing::simClipConfig(o.out, dir / "sessions", o.poses);
  cfg.stages = {};
  auto rig = buildRig(cfg);
  Session s(cfg, rig.get());
  SessionSpec spec = testing::rawFramesSpec("calibration", static_cast<uint64_t>(o.poses), 5);
  spec.projector = ProjectorMode::kOff;
  spec.metadata = {{"purpose", "calibration"},
                   {"board", o.board.toString()},
                   {"table_origin_mm", [&] {
                      const Eigen::Vector3d t = sim::tableBoardPose(o.board).translation();
                      std::ostringstream os;
                      os.precision(17);
                      os << t.x() << ',' << t.y() << ',' << t.z();
                      return os.str();
                    }()}};
  ASSERT_TRUE(testing::runToLastTrigger(s, spec, 60000));
  ASSERT_EQ(s.counts().complete, static_cast<uint64_t>(o.poses));

  const fs::path out = dir / "est" / "rig.yaml";
  const std::string cmd = std::string(HANDSCAN_PATH) + " calibrate " + s.dir().string() +
                          " --out " + out.string() + " --projector-from " +
                          (boardClip() / "truth" / "rig.yaml").string() + " --no-report --json > " +
                          (dir / "calibrate.json").string();
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  std::ifstream f(dir / "calibrate.json");
  const nlohmann::json j = nlohmann::json::parse(f);
  EXPECT_TRUE(j.at("complete").get<bool>());
  EXPECT_EQ(j.at("frame_sets").get<int>(), o.poses);
  EXPECT_EQ(j.at("input").get<std::string>(), s.dir().string());
  // In the world frame the metadata's table origin sets, as from the clip (calibration_test).
  const calib::RigDifference d =
      calib::compareRigs(loadRig(out), loadRig(boardClip() / "truth" / "rig.yaml"), false);
  EXPECT_TRUE(d.missing.empty());
  EXPECT_LT(d.worst_center_mm, 1.0);
  EXPECT_LT(d.worst_rotation_deg, 0.15);
}

}  // namespace
}  // namespace handscan
