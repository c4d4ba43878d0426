#include "clients/handscan/calibrate_command.h"

#include <fmt/format.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>

#include "clients/handscan/python_report.h"
#include "evaluation/model_fit.h"
#include "processing/calibration/bump_check.h"
#include "processing/calibration/capture.h"
#include "processing/calibration/record.h"
#include "processing/calibration/rig_compare.h"

namespace handscan::cli {
namespace {
namespace fs = std::filesystem;
using nlohmann::json;

struct CalibrateArgs {
  std::string input, out, board, target, projector_from;
  int table_set = -1;
  std::vector<double> table_origin;
  int min_views = 6;
  double max_rms = 0.3;
  double max_incidence = 60;
  bool allow_partial = false, force = false, json = false, no_uncertainty = false;
  bool no_report = false;
  bool projector = false, no_projector = false;
};

struct CheckArgs {
  std::string input, rig;
  int sets = 20;
  double flag_px = 1.0;
  bool json = false;
};

struct CompareArgs {
  std::string a, b, clip;
  bool no_align = false, json = false;
};

// Progress of a stage over frame sets on stderr: redrawn in place on a terminal, else a whole
// line every `every` sets and at the end.
std::function<void(int, int)> setProgress(std::string what, int every = 1) {
  const bool tty = ::isatty(STDERR_FILENO);
  return [tty, every, what = std::move(what)](int done, int total) {
    if (tty || done == total || done % every == 0)
      std::fprintf(stderr, "%s%s frame set %d/%d%s", tty ? "\r" : "", what.c_str(), done, total,
                   tty ? (done == total ? "\n" : "   ") : "\n");
  };
}

void runCalibrate(const CalibrateArgs& a) {
  const fs::path out(a.out);
  if (fs::exists(out) && !a.force)
    throw std::invalid_argument("--out: " + a.out + " exists (pass --force to replace it)");
  const store::Recording rec(a.input);

  // The target: --target FILE, or the recording's (target.yaml, a session's metadata), then
  // --board / --table-* over it.
  calib::CalibrationTarget target;
  if (!a.target.empty()) {
    if (!fs::exists(a.target))
      throw std::invalid_argument("--target: " + a.target + " does not exist");
    target = calib::loadTarget(a.target);
  } else if (const auto t = calib::recordingTarget(rec)) {
    target = *t;
  } else if (a.board.empty()) {
    throw std::invalid_argument(
        "--board: " + rec.folder().string() +
        " names no calibration target (no target.yaml, no metadata board); say which board it "
        "shows: charuco:<x>x<y>:<square_mm>:<marker_mm>[:<dict>]");
  }
  if (!a.board.empty()) target.board = calib::parseBoardSpec(a.board);
  if (a.table_set >= 0) target.table_frame_set = a.table_set;
  if (!a.table_origin.empty()) {
    if (a.table_origin.size() != 3)
      throw std::invalid_argument("--table-origin: expected x,y,z in mm, got " +
                                  std::to_string(a.table_origin.size()) + " values");
    target.table_origin_mm =
        Eigen::Vector3d(a.table_origin[0], a.table_origin[1], a.table_origin[2]);
  }

  // The nominal projector: where its calibration starts, what the stripes cannot show, and what
  // is carried over when it is not calibrated.
  const fs::path projector_file =
      a.projector_from.empty() ? rec.calibrationPath() : fs::path(a.projector_from);
  if (!fs::exists(projector_file))
    throw std::invalid_argument("--projector-from: no rig file with the nominal projector (" +
                                projector_file.string() + ")");
  PinholeModel projector = loadRig(projector_file).projector;
  const bool has_lit = std::any_of(rec.sets().begin(), rec.sets().end(),
                                   [](const store::RecordingSet& s) { return s.projector_lit; });
  if (a.projector && a.no_projector)
    throw std::invalid_argument("--projector and --no-projector: pass one of them");
  if (a.projector && !has_lit)
    throw std::invalid_argument(
        "--projector: " + rec.folder().string() +
        " has no projector-lit frame sets; record the board facing the projector, each place in "
        "the room's light and then lit (handscanctl session start --projector every:2)");

  std::vector<std::string> problems;
  const calib::CalibrationObservations obs = calib::detectObservations(
      rec, target, setProgress("calibrate: detecting the board,", 10), &problems);
  for (const auto& p : problems)
    std::fprintf(stderr, "calibrate: %s\n", p.c_str());

  calib::CalibrationOptions o;
  o.min_views = a.min_views;
  o.max_rms_px = a.max_rms;
  o.max_incidence_deg = a.max_incidence;
  o.uncertainty = !a.no_uncertainty;
  o.progress = [](const std::string& stage, int done, int) {
    if (done == 0) std::fprintf(stderr, "calibrate: %s...\n", stage.c_str());
  };
  const calib::CalibrationResult r = calib::calibrateRig(obs, o);
  calib::CalibrationMeta meta;
  meta.input = rec.folder().string();
  meta.max_rms_px = a.max_rms;
  json projector_json = nullptr;
  if (a.no_projector) {
    meta.projector_note = "not calibrated (--no-projector): copied from " + projector_file.string();
  } else if (!has_lit) {
    meta.projector_note =
        "not calibrated (no projector-lit frame sets): copied from " + projector_file.string();
  } else {
    try {
      const StripePattern pattern;
      const calib::ProjectorCapture capture = calib::collectProjectorObservations(
          rec, obs.board, r, projector, pattern, {},
          setProgress("calibrate: decoding the projector's stripes,"));
      for (const auto& s : capture.sets)
        if (!s.problem.empty())
          std::fprintf(stderr, "calibrate: projector: frame set %d: %s\n", s.frame_set,
                       s.problem.c_str());
      std::fprintf(stderr, "calibrate: projector...\n");
      calib::ProjectorCalibrationOptions po;
      po.uncertainty = !a.no_uncertainty;
      const calib::ProjectorCalibration pc = calib::calibrateProjector(capture, projector, po);
      projector = pc.projector;
      projector_json = calib::projectorJson(capture, pc, projector_file.string());
      meta.projector_note = calib::projectorNote(pc, projector_file.string());
    } catch (const std::exception& e) {
      // The cameras' calibration is kept: only --projector makes the projector's failure fatal.
      if (a.projector) throw;
      meta.projector_note =
          std::string("not calibrated (") + e.what() + "): copied from " + projector_file.string();
      std::fprintf(stderr, "calibrate: projector: %s\n", meta.projector_note.c_str());
    }
  }
  json record = calib::calibrationJson(r, obs, meta);
  record["projector_calibration"] = projector_json;

  if (!r.complete() && !a.allow_partial) {
    std::string names;
    for (const auto& q : r.cameras)
      if (!q.calibrated) names += "\n  " + q.name + ": " + q.problem;
    throw std::runtime_error(
        "calibration incomplete, nothing written:" + names +
        "\nrecord more views for these cameras, or pass --allow-partial to write a rig.yaml "
        "without them");
  }
  if (out.has_parent_path()) fs::create_directories(out.parent_path());
  const fs::path json_path = calib::writeCalibratedRig(r, projector, record, out);
  const int report =
      a.no_report ? 0 : runPythonReport("handscan.calibration_report", json_path, true);
  const fs::path html = out.parent_path() / "calibration_report.html";
  if (report != 0)
    std::fprintf(stderr,
                 "calibrate: the report was not drawn (python3 exit %d); rig.yaml and %s "
                 "are complete\n",
                 report, json_path.c_str());
  if (a.json) {
    record["rig_yaml"] = out.string();
    record["report_json"] = json_path.string();
    record["report"] = !a.no_report && report == 0 ? json(html.string()) : json(nullptr);
    std::printf("%s\n", record.dump(2).c_str());
    return;
  }
  std::printf("calibrated %s from %s\n", out.c_str(), rec.folder().c_str());
  std::printf("  board %s, %zu of %zu frame sets used, %d corners (%d dropped), RMS %.3f px\n",
              obs.board.toString().c_str(), r.frame_sets_used.size(), obs.detections.size(),
              r.observations, r.dropped, r.rms_px);
  std::printf("  %-8s %6s %7s %8s %8s %9s %9s\n", "camera", "views", "corners", "RMS px", "cover",
              "σC mm", "σR deg");
  for (const auto& q : r.cameras) {
    if (!q.calibrated) {
      std::printf("  %-8s %6d  not calibrated: %s\n", q.name.c_str(), q.views, q.problem.c_str());
      continue;
    }
    std::printf("  %-8s %6d %7d %8.3f %7.0f%% %9.4f %9.5f%s%s\n", q.name.c_str(), q.views,
                q.corners, q.rms_px, 100 * q.coverage, q.sigma_center_mm, q.sigma_rotation_deg,
                q.problem.empty() ? "" : "  ! ", q.problem.c_str());
  }
  for (const auto& w : r.warnings)
    std::printf("  warning: %s\n", w.c_str());
  std::printf("  projector: %s\n", meta.projector_note.c_str());
  if (projector_json.is_object()) {
    std::printf("    σ centre%s %.4f mm, σ orientation %.5f deg\n",
                projector_json["rows"].get<bool>() ? "" : " across the stripes",
                projector_json["sigma_center_mm"].get<double>(),
                projector_json["sigma_rotation_deg"].get<double>());
    for (const auto& w : projector_json["warnings"])
      std::printf("  warning: %s\n", w.get<std::string>().c_str());
  }
  std::printf("  figures: %s\n", json_path.c_str());
  if (!a.no_report && report == 0) std::printf("  report: %s\n", html.c_str());
}

void runCompare(const CompareArgs& a) {
  const RigCalibration ra = loadRig(a.a), rb = loadRig(a.b);
  const calib::RigDifference d = calib::compareRigs(ra, rb, !a.no_align);
  auto dev = [](const calib::DeviceDifference& x) {
    return json{{"name", x.name},
                {"center_mm", x.center_mm},
                {"rotation_deg", x.rotation_deg},
                {"focal_px", x.focal_px},
                {"principal_px", x.principal_px},
                {"reprojection_px", x.reprojection_px},
                {"center_along_mm", x.center_along_mm},
                {"center_across_mm", x.center_across_mm},
                {"column_px", x.column_px}};
  };
  // Each camera's errors in the σ a's calibration predicted for it, when a has the record.
  const auto sigmas = calib::readCameraSigmas(a.a);
  struct Judged {
    json cameras = json::array(), sigma;
    std::vector<std::string> beyond;
  };
  auto judge = [&](const calib::RigDifference& diff) {
    Judged out;
    size_t judged = 0;
    for (const auto& c : diff.cameras) {
      out.cameras.push_back(dev(c));
      const auto s = sigmas.find(c.name);
      if (s == sigmas.end()) continue;
      ++judged;
      const double in_c = c.center_mm / s->second.center_mm,
                   in_r = c.rotation_deg / s->second.rotation_deg;
      out.cameras.back()["sigma_center_mm"] = s->second.center_mm;
      out.cameras.back()["sigma_rotation_deg"] = s->second.rotation_deg;
      out.cameras.back()["center_in_sigma"] = in_c;
      out.cameras.back()["rotation_in_sigma"] = in_r;
      if (in_c > 3 || in_r > 3) out.beyond.push_back(c.name);
    }
    if (judged)  // two 3-D errors a camera: each beyond 3σ in at most kBeyond3SigmaShare of draws
      out.sigma = {{"cameras", judged},
                   {"beyond_3_sigma", out.beyond},
                   {"expected_beyond_3_sigma", 2 * calib::kBeyond3SigmaShare * judged}};
    return out;
  };
  const Judged truth = judge(d);
  // Against what the model can hold of the clip's lens (evaluation/model_fit.h), and that fit's
  // own difference from the truth: the statistical error and the model's bias apart.
  std::optional<calib::RigDifference> fitted, bias;
  Judged against_fit;
  if (!a.clip.empty()) {
    // The fit is of the clip's own truth: b must be it, or the two comparisons would be of
    // different rigs.
    const auto clip_truth = std::filesystem::path(a.clip) / "truth" / "rig.yaml";
    const RigCalibration ct = loadRig(clip_truth);
    const calib::RigDifference same = calib::compareRigs(ct, rb, false);
    if (ct.cameras.size() != rb.cameras.size() || !same.missing.empty() ||
        same.worst_center_mm > 1e-6 || same.worst_rotation_deg > 1e-6)
      throw std::invalid_argument(fmt::format(
          "--clip {}: {} is another rig than {} ({} cameras against {}; centres up to {:.3g} mm "
          "apart): give the clip's truth as b",
          a.clip, clip_truth.string(), a.b, ct.cameras.size(), rb.cameras.size(),
          same.worst_center_mm));
    if (const auto prism = sim::readClipPrism(a.clip)) {
      const RigCalibration fit = sim::fitFiveCoefficientModel(rb, prism->lens, prism->seed);
      fitted = calib::compareRigs(ra, fit, !a.no_align);
      bias = calib::compareRigs(fit, rb, !a.no_align);
      against_fit = judge(*fitted);
    }
  }
  auto summary = [](const calib::RigDifference& x) {
    return json{{"worst_center_mm", x.worst_center_mm},
                {"median_center_mm", x.median_center_mm},
                {"worst_rotation_deg", x.worst_rotation_deg},
                {"median_rotation_deg", x.median_rotation_deg},
                {"worst_reprojection_px", x.worst_reprojection_px}};
  };
  const Eigen::AngleAxisd align(d.b_from_a.linear());
  json j = {{"a", a.a},
            {"b", a.b},
            {"aligned", !a.no_align},
            {"alignment_mm", d.b_from_a.translation().norm()},
            {"alignment_deg", align.angle() * 180 / M_PI},
            {"missing", d.missing},
            {"projector", dev(d.projector)},
            {"cameras", truth.cameras}};
  j.update(summary(d));
  if (!truth.sigma.is_null()) j["sigma"] = truth.sigma;
  if (!a.clip.empty()) {
    if (fitted) {
      j["model_fit"] = summary(*fitted);
      j["model_fit"]["cameras"] = against_fit.cameras;
      j["model_fit"]["projector"] = dev(fitted->projector);
      if (!against_fit.sigma.is_null()) j["model_fit"]["sigma"] = against_fit.sigma;
      j["model_bias"] = summary(*bias);
    } else {
      j["model_fit"] = nullptr;  // the clip's lens is what the model holds
    }
  }
  if (a.json) {
    std::printf("%s\n", j.dump(2).c_str());
    return;
  }
  std::printf("%s against %s%s\n", a.a.c_str(), a.b.c_str(),
              a.no_align ? "" : " (after the rigid alignment of the camera centres)");
  if (!a.no_align)
    std::printf("  alignment: %.4f mm, %.5f deg\n", d.b_from_a.translation().norm(),
                align.angle() * 180 / M_PI);
  std::printf("  %-9s %10s %11s %9s %9s %10s\n", "device", "centre mm", "rotation °", "focal px",
              "pp px", "reproj px");
  for (const auto& c : d.cameras)
    std::printf("  %-9s %10.4f %11.5f %9.3f %9.3f %10.3f\n", c.name.c_str(), c.center_mm,
                c.rotation_deg, c.focal_px, c.principal_px, c.reprojection_px);
  const auto& p = d.projector;
  std::printf("  %-9s %10.4f %11.5f %9.3f %9.3f %10.3f\n", "projector", p.center_mm, p.rotation_deg,
              p.focal_px, p.principal_px, p.reprojection_px);
  std::printf(
      "  projector: centre across its stripes %.4f mm, along them %.4f mm; columns over the "
      "volume differ by %.3f px at most\n",
      p.center_across_mm, p.center_along_mm, p.column_px);
  std::printf(
      "  cameras: centre worst %.4f mm (median %.4f), orientation worst %.5f deg (median "
      "%.5f), reprojection worst %.3f px\n",
      d.worst_center_mm, d.median_center_mm, d.worst_rotation_deg, d.median_rotation_deg,
      d.worst_reprojection_px);
  auto printSigma = [&](const Judged& x, const char* what) {
    if (x.sigma.is_null()) return;
    std::string names;
    for (const auto& n : x.beyond)
      names += (names.empty() ? "" : ", ") + n;
    const size_t judged = x.sigma["cameras"].get<size_t>();
    std::printf(
        "  %s: %zu of %zu cameras off by more than 3σ (the σ %s predicted) in centre or "
        "orientation%s%s (a Gaussian error would be in about %.1f)\n",
        what, x.beyond.size(), judged, a.a.c_str(), names.empty() ? "" : ": ", names.c_str(),
        2 * calib::kBeyond3SigmaShare * static_cast<double>(judged));
  };
  printSigma(truth, "against the truth");
  if (!a.clip.empty() && !fitted)
    std::printf("  %s's lens has no thin prism: the truth is what the model holds\n",
                a.clip.c_str());
  if (fitted) {
    std::printf(
        "  against the five-coefficient model's best fit of %s's lens: centre worst %.4f mm "
        "(median %.4f), orientation worst %.5f deg (median %.5f)\n",
        a.clip.c_str(), fitted->worst_center_mm, fitted->median_center_mm,
        fitted->worst_rotation_deg, fitted->median_rotation_deg);
    printSigma(against_fit, "against the best fit");
    std::printf(
        "  the model's bias (the best fit against the truth): centre worst %.4f mm (median "
        "%.4f), orientation worst %.5f deg (median %.5f)\n",
        bias->worst_center_mm, bias->median_center_mm, bias->worst_rotation_deg,
        bias->median_rotation_deg);
  }
  for (const auto& m : d.missing)
    std::printf("  missing from %s: %s\n", a.a.c_str(), m.c_str());
}

// Exit status 3 when a camera has moved: scripts can tell it from a failure (1).
void runCheck(const CheckArgs& a) {
  const store::Recording rec(a.input);
  const fs::path rig_path = a.rig.empty() ? rec.calibrationPath() : fs::path(a.rig);
  const RigCalibration rig = loadRig(rig_path);
  calib::BumpOptions o;
  o.max_sets = a.sets;
  o.flag_px = a.flag_px;
  const calib::BumpReport r =
      calib::checkBumpedCameras(rec, rig, o, setProgress("calibrate check:"));
  json cams = json::array();
  for (const auto& c : r.cameras)
    cams.push_back({{"name", c.name},
                    {"matches", c.matches},
                    {"offset_px", {c.offset_px.x(), c.offset_px.y()}},
                    {"offset_norm_px", c.offset_px.norm()},
                    {"spread_px", c.spread_px},
                    {"judged", c.judged},
                    {"moved", c.moved}});
  const json j = {{"recording", rec.folder().string()},
                  {"calibration", rig_path.string()},
                  {"sets", r.sets},
                  {"markers", r.markers},
                  {"rig_median_px", r.rig_median_px},
                  {"flag_px", o.flag_px},
                  {"moved", r.moved},
                  {"cameras", cams}};
  if (a.json) {
    std::printf("%s\n", j.dump(2).c_str());
  } else {
    std::printf("%s against %s: %d frame sets, %d markers, rig median offset %.3f px\n",
                rec.folder().c_str(), rig_path.c_str(), r.sets, r.markers, r.rig_median_px);
    std::printf("  %-8s %8s %16s %10s %10s\n", "camera", "matches", "offset px", "|offset|",
                "spread px");
    for (const auto& c : r.cameras)
      std::printf("  %-8s %8d  (%6.2f, %6.2f) %10.3f %10.3f%s\n", c.name.c_str(), c.matches,
                  c.offset_px.x(), c.offset_px.y(), c.offset_px.norm(), c.spread_px,
                  c.moved ? "  MOVED: recalibrate" : (c.judged ? "" : "  (too few markers)"));
    if (r.moved.empty())
      std::printf("  no camera has moved\n");
    else
      std::printf("  %zu camera(s) moved since %s was made; nothing was changed\n", r.moved.size(),
                  rig_path.c_str());
  }
  std::fflush(stdout);
  if (!r.moved.empty()) std::exit(3);
}

}  // namespace

void addCalibrateCommand(CLI::App& app) {
  auto args = std::make_shared<CalibrateArgs>();
  CLI::App* cal = app.add_subcommand(
      "calibrate", "Calibrate the rig's cameras from a ChArUco capture (a clip or a session)");
  cal->add_option("input", args->input, "Clip or session folder")->check(CLI::ExistingDirectory);
  cal->add_option("--out", args->out, "The rig.yaml to write (beside it: <stem>_calibration.json)");
  cal->add_option("--board", args->board,
                  "The board, charuco:<x>x<y>:<square_mm>:<marker_mm>[:<dict>] or a board YAML "
                  "file (default: the recording's target.yaml)");
  cal->add_option("--target", args->target, "A target.yaml other than the recording's");
  cal->add_option("--table-set", args->table_set,
                  "Frame set with the board lying on the table (sets the world frame; default "
                  "the target's, else 0)")
      ->check(CLI::NonNegativeNumber);
  cal->add_option("--table-origin", args->table_origin,
                  "World coordinates (mm) of the table board's origin corner: x,y,z")
      ->delimiter(',');
  cal->add_option("--projector-from", args->projector_from,
                  "rig.yaml with the nominal projector: the calibration's start, the values the "
                  "stripes cannot show, and the projector carried over when it is not "
                  "calibrated (default: the recording's)");
  cal->add_flag("--projector", args->projector,
                "Require the projector's calibration (an error when the recording has no "
                "projector-lit frame sets or too few); by default it is calibrated when it can be");
  cal->add_flag("--no-projector", args->no_projector,
                "Do not calibrate the projector: carry over --projector-from's");
  cal->add_option("--min-views", args->min_views, "Views a camera needs to be calibrated")
      ->capture_default_str()
      ->check(CLI::Range(3, 10000));
  cal->add_option("--max-incidence", args->max_incidence,
                  "Views of the board steeper than this (degrees from face on) are left out")
      ->capture_default_str()
      ->check(CLI::Range(10.0, 89.0));
  cal->add_option("--max-rms", args->max_rms,
                  "Reprojection RMS (px) above which a camera is flagged")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cal->add_flag(
      "--allow-partial", args->allow_partial,
      "Write rig.yaml even when some cameras could not be calibrated (they are left out)");
  cal->add_flag("--no-uncertainty", args->no_uncertainty,
                "Skip the extrinsics' standard deviations");
  cal->add_flag("--force", args->force, "Replace an existing --out");
  cal->add_flag("--no-report", args->no_report,
                "Skip calibration_report.html and its figures (python3 -m "
                "handscan.calibration_report <stem>_calibration.json draws them later)");
  cal->add_flag("--json", args->json, "Print the calibration record as one JSON document");

  auto cmp = std::make_shared<CompareArgs>();
  CLI::App* c = cal->add_subcommand("compare", "Two rig.yaml files of the same rig side by side");
  c->add_option("a", cmp->a, "rig.yaml (e.g. the estimated one)")
      ->required()
      ->check(CLI::ExistingFile);
  c->add_option("b", cmp->b, "rig.yaml (e.g. the truth)")->required()->check(CLI::ExistingFile);
  c->add_option("--clip", cmp->clip,
                "b is this simulated clip's truth: also compare a against the five-coefficient "
                "model's best fit of the clip's lens (its thin prism), the error a's σ predicts, "
                "and give that fit's own bias")
      ->check(CLI::ExistingDirectory);
  c->add_flag("--no-align", cmp->no_align, "Compare in the files' own world frames");
  c->add_flag("--json", cmp->json, "Print the comparison as one JSON document");
  c->callback([cmp] { runCompare(*cmp); });

  auto chk = std::make_shared<CheckArgs>();
  CLI::App* k =
      cal->add_subcommand("check",
                          "Has a camera moved? Marker residuals of an ordinary recording against a "
                          "calibration (exit 3 when one has)");
  k->add_option("input", chk->input, "Clip or session with the hand's markers")
      ->required()
      ->check(CLI::ExistingDirectory);
  k->add_option("--rig", chk->rig, "Calibration to check (default: the recording's)")
      ->check(CLI::ExistingFile);
  k->add_option("--sets", chk->sets, "Frame sets to read, spread over the recording")
      ->capture_default_str()
      ->check(CLI::Range(1, 100000));
  k->add_option("--flag-px", chk->flag_px, "Marker offset (px) above which a camera has moved")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  k->add_flag("--json", chk->json, "Print the check as one JSON document");
  k->callback([chk] { runCheck(*chk); });

  cal->callback([args, cal] {
    if (cal->got_subcommand("compare") || cal->got_subcommand("check")) return;
    if (args->input.empty()) throw CLI::RequiredError("input");
    if (args->out.empty()) throw CLI::RequiredError("--out");
    runCalibrate(*args);
  });
}

}  // namespace handscan::cli
