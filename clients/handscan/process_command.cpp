// `handscan process CLIP|SESSION --out DIR`: the marker pipeline (and the one-shot scan) over a
// recording read through store::Recording; outputs in processing/markers/marker_tables.h and
// sim/oneshot_evaluation.h, the scores against a clip's truth in sim/clip_truth.h.
#include "clients/handscan/process_command.h"

#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>

#include "cli/checks.h"
#include "clients/handscan/set_count.h"
#include "core/partial_folder.h"
#include "evaluation/clip_truth.h"
#include "evaluation/oneshot_evaluation.h"
#include "processing/markers/marker_pipeline.h"
#include "processing/markers/marker_tables.h"
#include "recording/recording.h"

namespace handscan::cli {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

struct ProcessArgs {
  fs::path input;
  fs::path out;
  fs::path hand;  // default: the input's hand.yaml
  fs::path rig;   // default: the input's calibration
  int sets = 0;   // 0: all
  bool force = false;
  bool json = false;
  bool truth = true;
  std::optional<double> rate_hz;  // C3D frame rate for a clip, whose poses carry no time
  bool oneshot = true;            // also decode the scanner cameras into range images and meshes
  int mesh_step = 4;
};

constexpr double kClipRateHz = 60;

json toJson(const sim::MarkerTruthSummary& t) {
  return {{"marker_rms_mm", t.marker_rms_mm},
          {"marker_max_mm", t.marker_max_mm},
          {"labelled", t.labelled},
          {"labels_correct", t.labels_correct},
          {"unlabelled", t.unlabelled},
          {"seen_by_2_cameras", t.seen_by_2_cameras},
          {"seen_by_2_reconstructed", t.seen_by_2_reconstructed},
          {"valid_segments", t.valid_segments},
          {"segments_expected", t.segments_expected},
          {"rotation_median_deg", t.rotation_median_deg},
          {"translation_median_mm", t.translation_median_mm},
          {"rotation_max_deg", t.rotation_max_deg}};
}

json toJson(const sim::OneshotSummary& o) {
  json j = {{"views", o.views},
            {"cross_check_ms_per_set", o.cross_check_ms_per_set},
            {"curves_rejected", o.curves_rejected},
            {"curves_labelled_by_other_views", o.curves_labelled_by_other_views},
            {"pixels_removed_by_cross_check", o.pixels_removed_by_cross_check},
            {"decode_ms_per_view", o.decode_ms_per_view},
            {"decoder_setup_ms_per_camera", o.decoder_setup_ms_per_camera},
            {"fused_triangles", o.fused_triangles}};
  if (o.with_truth)
    j["truth"] = {{"depth_rms_mm", o.truth.depth_rms_mm},
                  {"lit_visible_decoded", o.truth.lit_visible_decoded},
                  {"decoded_off_surface_2mm", o.truth.decoded_off_surface_2mm},
                  {"decoded_off_depth_2mm", o.truth.decoded_off_depth_2mm},
                  {"decoded_wrong_stripe", o.truth.decoded_wrong_stripe}};
  if (o.with_truth && std::isfinite(o.truth.fused_complete)) {
    j["truth"]["fused_complete"] = o.truth.fused_complete;
    j["truth"]["fused_skin_share"] = o.truth.fused_skin_share;
    j["truth"]["fused_seen_vertices"] = o.truth.fused_seen_vertices;
  }
  return j;
}

void printSummary(const json& j, const ProcessArgs& a) {
  std::printf(
      "process: %d sets -> %s (markers.csv, segments.csv, markers.c3d: %zu frames at %g Hz from "
      "seq %llu); marker stage %.1f ms per set\n",
      j["sets"].get<int>(), a.out.c_str(), j["c3d"]["frames"].get<size_t>(),
      j["c3d"]["rate_hz"].get<double>(), j["c3d"]["first_seq"].get<unsigned long long>(),
      j["marker_stage_ms_per_set"].get<double>());
  if (!j["sets_without_frames"].empty())
    std::printf("  %zu set%s without frames (listed on stderr and in accuracy.json)\n",
                j["sets_without_frames"].size(), j["sets_without_frames"].size() == 1 ? "" : "s");
  if (j.contains("truth")) {
    const auto& t = j["truth"];
    const size_t labelled = t["labelled"], correct = t["labels_correct"];
    std::printf("  3-D markers: RMS error %.3f mm (max %.3f) over %zu labelled\n",
                t["marker_rms_mm"].get<double>(), t["marker_max_mm"].get<double>(), labelled);
    std::printf("  labels: %zu of %zu correct (%.2f%%), %zu points unlabelled\n", correct, labelled,
                labelled ? 100.0 * correct / labelled : 0.0, t["unlabelled"].get<size_t>());
    const size_t seen2 = t["seen_by_2_cameras"], found = t["seen_by_2_reconstructed"];
    std::printf("  reconstructed: %zu of %zu markers seen by >= 2 cameras (%.2f%%)\n", found, seen2,
                seen2 ? 100.0 * found / seen2 : 0.0);
    std::printf(
        "  segments: %zu of %zu valid; rotation error median %.3f deg (max %.3f), "
        "translation error median %.3f mm\n",
        t["valid_segments"].get<size_t>(), t["segments_expected"].get<size_t>(),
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
    if (o.contains("truth") && o["truth"].contains("fused_complete"))
      std::printf(
          "  fused mesh: within 1 mm of %.1f%% of the skin the decoded views see lit (%zu "
          "vertices of the truth surface), %.1f%% of the whole skin\n",
          100 * o["truth"]["fused_complete"].get<double>(),
          o["truth"]["fused_seen_vertices"].get<size_t>(),
          100 * o["truth"]["fused_skin_share"].get<double>());
  }
}

void runProcess(const ProcessArgs& a) {
  const auto t0 = std::chrono::steady_clock::now();
  const store::Recording rec(a.input);
  const bool clip = rec.kind() == store::RecordingKind::kClip;
  const fs::path rig_file = !a.rig.empty() ? a.rig : rec.calibrationPath();
  if (!a.rig.empty() && !fs::exists(rig_file))
    throw std::invalid_argument("--rig: " + rig_file.string() + " does not exist");
  if (!fs::exists(rig_file))
    throw std::invalid_argument(rig_file.string() +
                                ": missing; the session was recorded without a calibration (give "
                                "one with --rig)");
  const fs::path hand_file = !a.hand.empty() ? a.hand : rec.handModelPath();
  if (!fs::exists(hand_file))
    throw std::invalid_argument("--hand: " + hand_file.string() +
                                " does not exist; give the hand model the session was taken with");
  // A session's C3D runs at its trigger rate; --rate is for clips (and sessions that lack one).
  if (!clip && a.rate_hz && rec.rateHz() > 0)
    throw std::invalid_argument("--rate: a session's markers.c3d runs at its trigger rate (" +
                                json(rec.rateHz()).dump() + " Hz); --rate is for clips");
  const double rate = rec.rateHz() > 0 ? rec.rateHz() : a.rate_hz.value_or(kClipRateHz);

  size_t with_frames = 0;
  const std::vector<store::RecordingSet> sets =
      rec.firstSets(static_cast<size_t>(a.sets), &with_frames);
  if (with_frames == 0)
    throw std::runtime_error(a.input.string() +
                             (clip ? ": clip has no frames"
                                   : ": session has no recorded frames (record it with --raw)"));

  const RigCalibration rig = loadRig(rig_file);
  const HandModel model = HandModel::load(hand_file);
  MarkerPipeline pipeline(rig, model);
  // The recording's cameras by the calibration's names (the rig's order).
  std::vector<int> source(rig.cameras.size(), -1);
  size_t matched = 0;
  for (size_t c = 0; c < rig.cameras.size(); ++c)
    for (size_t r = 0; r < rec.cameras().size(); ++r)
      if (rec.cameras()[r] == rig.cameras[c].name) source[c] = static_cast<int>(r), ++matched;
  if (matched == 0)
    throw std::invalid_argument(rig_file.string() +
                                ": cameras: no camera name matches the recording's (first '" +
                                (rec.cameras().empty() ? "" : rec.cameras()[0]) + "')");

  PartialFolder folder(a.out, a.force);  // refuses an existing --out unless --force
  MarkerTables tables(folder.path(), model, rate);
  // The truth: a clip's own, or for a session the sim rig recorded, the clip it served (set seq
  // showed pose seq % poses).
  const fs::path truth_clip = clip ? a.input : (rec.simPoses() > 0 ? rec.simClip() : fs::path{});
  const bool with_truth = a.truth && !truth_clip.empty() && sim::hasClipTruth(truth_clip);
  // A processed folder is self-contained for `handscan analyze`: the calibration and hand model
  // it was made with, and where it came from (and the clip whose truth judges it).
  fs::copy_file(rig_file, folder.path() / "rig.yaml");
  fs::copy_file(hand_file, folder.path() / "hand.yaml");
  {
    std::ofstream f(folder.path() / "source.json");
    f << json{{"input", fs::absolute(a.input).lexically_normal().string()},
              {"kind", clip ? "clip" : "session"},
              {"truth_clip",
               truth_clip.empty() ? json(nullptr) : json(fs::absolute(truth_clip).string())}}
             .dump(2)
      << "\n";
    if (!f) throw std::runtime_error((folder.path() / "source.json").string() + ": cannot write");
  }
  if (a.truth && !clip && !truth_clip.empty() && !with_truth)
    std::fprintf(stderr, "process: %s: the clip this session served has no truth; not compared\n",
                 truth_clip.c_str());
  const sim::ClipTruth truth = with_truth ? sim::loadClipTruth(truth_clip) : sim::ClipTruth{};
  auto poseOf = [&](uint64_t seq) {
    return static_cast<int>(clip ? seq : seq % static_cast<uint64_t>(rec.simPoses()));
  };
  std::optional<sim::MarkerTruthScore> score;
  if (with_truth) score.emplace(truth, rig, model);
  std::optional<sim::OneshotEvaluation> oneshot;
  if (a.oneshot)
    oneshot.emplace(rig, folder.path(), with_truth ? truth_clip : fs::path{}, a.mesh_step);

  const bool tty = ::isatty(STDERR_FILENO);
  json without = json::array();
  std::vector<std::string> problems = rec.problems();
  const size_t opening_problems = problems.size();  // the rest: frames that could not be read
  double detect_ms = 0;
  int done = 0;
  for (const auto& set : sets) {
    if (!set.has_frames) {
      cli::noteSetWithoutFrames("process", set.seq, set.cause, tty, without);
      continue;
    }
    const std::vector<cv::Mat> recorded = rec.images(set, &problems);
    std::vector<cv::Mat> imgs(rig.cameras.size());
    for (size_t c = 0; c < imgs.size(); ++c)
      if (source[c] >= 0) imgs[c] = recorded[static_cast<size_t>(source[c])];
    std::vector<MarkerImage> in(imgs.size());
    for (size_t c = 0; c < imgs.size(); ++c)
      if (!imgs[c].empty())
        in[c] = {imgs[c].data, imgs[c].cols, imgs[c].rows,
                 imgs[c].channels() == 3 ? PixelFormat::kRGB8 : PixelFormat::kBayerRG8};
    const auto p0 = std::chrono::steady_clock::now();
    const MarkerFrame r = pipeline.process(in);
    detect_ms +=
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - p0).count();
    const int pose = with_truth ? poseOf(set.seq) : static_cast<int>(set.seq);
    if (oneshot) {
      for (size_t c = 0; c < imgs.size(); ++c)
        oneshot->add(c, imgs[c]);
      oneshot->finishSet(set.seq, pose);
    }
    tables.add(set.seq, r);
    if (score) score->add(pose, r, imgs);
    ++done;
    if (!a.json)
      std::fprintf(
          stderr, "%sprocess: set %llu (%d/%zu): %zu markers, %zu labelled%s", tty ? "\r" : "",
          static_cast<unsigned long long>(set.seq), done, with_frames, r.markers.size(),
          static_cast<size_t>(std::count_if(r.labels.segment.begin(), r.labels.segment.end(),
                                            [](int s) { return s >= 0; })),
          tty ? "   " : "\n");
  }
  if (!a.json && tty) std::fprintf(stderr, "\n");
  for (const auto& p : problems)
    std::fprintf(stderr, "process: %s\n", p.c_str());
  const std::vector<std::string> incomplete =
      store::incompleteness(rec, sets, problems.size() - opening_problems);
  tables.finish();

  json j;
  j["input"] = a.input.string();
  j["recording"] = store::toString(rec.kind());
  j["sets"] = done;
  j["sets_without_frames"] = without;
  j["problems"] = problems;
  j["incomplete"] = incomplete;
  j["output"] = a.out.string();
  j["c3d"] = {{"frames", tables.c3dFrames()},
              {"first_seq", tables.firstSeq().value_or(0)},
              {"gap_frames", tables.gapFrames()},
              {"rate_hz", rate}};
  j["marker_stage_ms_per_set"] = detect_ms / done;
  j["seconds"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (score) {
    j["truth"] = toJson(score->summary());
    j["truth"]["clip"] = truth_clip.string();
  }
  if (oneshot) j["oneshot"] = toJson(oneshot->summary());
  {
    std::ofstream f(folder.path() / "accuracy.json");
    f << j.dump(2) << "\n";
    if (!f) throw std::runtime_error((folder.path() / "accuracy.json").string() + ": cannot write");
  }
  folder.commit();
  if (a.json)
    std::printf("%s\n", j.dump(2).c_str());
  else
    printSummary(j, a);
  throwIfIncomplete("process", a.input, incomplete);
}

}  // namespace

void addProcessCommand(CLI::App& app) {
  auto a = std::make_shared<ProcessArgs>();
  CLI::App* cmd = app.add_subcommand(
      "process",
      "Run the marker pipeline over a clip or a recorded session: labelled 3-D markers and "
      "segment motions");
  cmd->add_option("input", a->input, "Clip folder (handscan sim generate) or session folder")
      ->required()
      ->check(CLI::ExistingDirectory);
  cmd->add_option("--out", a->out, "Output folder (must not exist unless --force)")->required();
  cmd->add_flag("--force", a->force, "Replace an existing --out once the new results are complete");
  cmd->add_option("--rig", a->rig,
                  "Calibration (rig.yaml) to process with, e.g. a newer one from handscan "
                  "calibrate; default: the input's");
  cmd->add_option("--hand", a->hand,
                  "Hand model (hand.yaml with the reference pose); default: the input's")
      ->check(CLI::ExistingFile);
  cmd->add_option("--sets,--poses", a->sets,
                  "Process only the first N sets (a clip's poses) in seq order (0: all)")
      ->capture_default_str()
      ->check(setCount());
  cmd->add_flag("!--no-truth", a->truth, "Do not compare with the clip's ground truth");
  cmd->add_flag("--json", a->json, "Print the summary as JSON (stdout), no progress");
  cmd->add_flag("!--no-oneshot", a->oneshot,
                "Skip the scanner cameras' one-shot decoding (range/, meshes/)");
  cmd->add_option("--mesh-step", a->mesh_step, "Pixels between mesh vertices")
      ->capture_default_str()
      ->check(CLI::Range(1, 64));
  cmd->add_option("--rate", a->rate_hz,
                  "Frame rate of a clip's markers.c3d, Hz (default 60; a clip's poses carry no "
                  "time; a session's C3D runs at its trigger rate)")
      ->check(positive());
  cmd->callback([a] { runProcess(*a); });
}

}  // namespace handscan::cli
