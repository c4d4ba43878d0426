// `handscan analyze INPUT --out DIR`: the paper's analysis of a processed clip or session
// (docs/analysis.md). The stages live in processing/analysis; this reads the options, reports
// progress, writes the folder and runs the Python report for the figures.
#include "clients/handscan/analyze_command.h"

#include <unistd.h>

#include <charconv>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "clients/handscan/python_report.h"
#include "evaluation/analysis_truth.h"
#include "processing/analysis/analysis.h"
#include "processing/analysis/compare.h"

namespace handscan::cli {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

struct MergeArgs {
  std::vector<fs::path> parts;
  fs::path out;
  bool force = false, json = false, no_report = false;
};

struct CompareArgs {
  fs::path a, b;
  double match_mm = 1.0;
  bool json = false;
};

struct AnalyzeArgs {
  fs::path input, out, shapes;
  std::string poses;
  std::optional<size_t> pose;
  double radius = 15;
  bool from_truth = false, force = false, json = false, no_report = false;
  CarveOptions carve;
  double one_sided_smoothing = AnalysisOptions{}.one_sided_smoothing_mm;
};

// Progress on stderr: redrawn on a terminal, whole lines (every tenth) in a log.
AnalysisProgress progressLines(bool quiet) {
  const bool tty = ::isatty(STDERR_FILENO);
  auto last = std::make_shared<std::pair<std::string, size_t>>();
  return [tty, quiet, last](std::string_view stage, size_t done, size_t total) {
    if (quiet && !tty) return;
    const size_t tenth = done * 10 / total;
    if (!tty && last->first == stage && tenth == last->second && done != total) return;
    *last = {std::string(stage), tenth};
    std::fprintf(stderr, "%sanalyze: %.*s %zu/%zu poses%s", tty ? "\r" : "",
                 static_cast<int>(stage.size()), stage.data(), done, total,
                 tty ? (done == total ? "\n" : "   ") : "\n");
  };
}

std::pair<size_t, size_t> parseRange(const std::string& s) {
  const auto colon = s.find(':');
  auto num = [&](std::string_view v, size_t& out) {
    const auto [end, ec] = std::from_chars(v.data(), v.data() + v.size(), out);
    return ec == std::errc() && end == v.data() + v.size() && !v.empty();
  };
  size_t a = 0, b = 0;
  if (colon == std::string::npos || !num(std::string_view(s).substr(0, colon), a) ||
      !num(std::string_view(s).substr(colon + 1), b) || a >= b)
    throw std::invalid_argument("--poses: expected A:B with A < B (got '" + s + "')");
  return {a, b};
}

json readJson(const fs::path& p) {
  std::ifstream f(p);
  if (!f) return json::object();
  try {
    return json::parse(f);
  } catch (const json::exception& e) {
    throw StudyError(p.string() + ": " + e.what());
  }
}

// The figures and report.html, drawn by the Python package (matplotlib).
int runReport(const fs::path& out, bool quiet) {
  return runPythonReport("handscan.analysis_report", out, quiet);
}

// The summary on stdout: JSON, or a table for people.
void printSummary(json summary, const fs::path& out, bool with_report, bool json_out) {
  summary["out"] = out.string();
  summary["report"] = with_report ? json((out / "report.html").string()) : json(nullptr);
  if (with_report) summary["report_package"] = reportPackageDir().string();
  if (json_out) {
    std::printf("%s\n", summary.dump(2).c_str());
  } else {
    std::printf("analyze: %s -> %s\n", summary["input"].get<std::string>().c_str(), out.c_str());
    std::printf("  %zu poses (%zu:%zu), %zu shape points over %zu segments\n",
                summary["pose_count"].get<size_t>(), summary["poses"][0].get<size_t>(),
                summary["poses"][1].get<size_t>(), summary["points"].get<size_t>(),
                summary["segments"].size());
    for (const auto& s : summary["segments"])
      std::printf("  %-3s %6zu points  observed %3.0f%%  (%zu candidates, %zu carved)\n",
                  s["name"].get<std::string>().c_str(), s["points"].get<size_t>(),
                  100 * s["observed_share"].get<double>(), s["candidates"].get<size_t>(),
                  s["carved"].get<size_t>());
    const json& d = summary["deformation"];
    auto num = [](const json& v) { return v.is_null() ? std::nan("") : v.get<double>(); };
    std::printf(
        "  deformation, the paper's rule (an observed triangle within %.0f mm): %zu values, "
        "mean %.3f mm, P95 %.3f mm\n",
        summary["radius_mm"].get<double>(), d["paper_rule_values"].get<size_t>(),
        num(d["paper_rule_mean_mm"]), num(d["paper_rule_p95_mm"]));
    std::printf(
        "    facing the camera that observed their nearest triangle (%zu measured through "
        "the hand left out): %zu values, mean %.3f mm, P95 %.3f mm\n",
        d["facing_away_values"].get<size_t>(), d["values"].get<size_t>(), num(d["mean_mm"]),
        num(d["p95_mm"]));
    std::printf(
        "    counted — of those, without the %zu nearest the observed meshes' boundaries: "
        "mean %.3f mm, P95 %.3f mm\n",
        d["boundary_values"].get<size_t>(), num(d["mean_mm_no_boundary"]),
        num(d["p95_mm_no_boundary"]));
    if (summary.contains("truth")) {
      std::printf(
          "  against the truth, where the truth skin is rigid (nonrigid_mm < 0.05), P95 "
          "of the deformation: paper's rule / facing / counted; the correlation "
          "of the counted values with the truth nonrigid_mm:\n");
      for (const auto& s : summary["truth"]["segments"])
        std::printf(
            "    %-3s %7.3f / %6.3f / %6.3f mm  (%zu counted rigid values)  r = %.3f "
            "over %zu values\n",
            s["segment"].get<std::string>().c_str(), s["rigid_p95_mm_paper_rule"].get<double>(),
            s["rigid_p95_mm"].get<double>(), s["rigid_p95_mm_no_boundary"].get<double>(),
            s["rigid_values"].get<size_t>(), s["correlation"].get<double>(),
            s["values"].get<size_t>());
      std::printf(
          "  the one-sided deformation against the truth's, where it exceeds %.1f mm "
          "(docs/analysis.md): r, MAE (the paper's distance: r):\n",
          summary["truth"].value("one_sided_point_mm", 0.5));
      for (const auto& s : summary["truth"]["segments"]) {
        const json& o = s["one_sided"];
        if (o["values"].get<size_t>() == 0) continue;
        std::printf("    %-3s r = %6.3f, MAE %.3f mm over %zu values of %zu points  (r = %.3f)\n",
                    s["segment"].get<std::string>().c_str(), o["correlation"].get<double>(),
                    o["mae_mm"].get<double>(), o["values"].get<size_t>(), o["points"].get<size_t>(),
                    o["paper_correlation"].get<double>());
      }
    }
    std::printf("  R² of the pose model (cross-validated) beside a per-point mean's:\n");
    for (const auto& r : summary["r2"])
      if (!r["r2_cv"].is_null())
        std::printf("    %-3s %.3f  (mean %.3f, %zu points)\n",
                    r["segment"].get<std::string>().c_str(), r["r2_cv"].get<double>(),
                    r["r2_mean_share"].get<double>(), r["points"].get<size_t>());
    for (const auto& s : summary["stages"])
      std::printf("  %-45s %8.2f s\n", s["name"].get<std::string>().c_str(),
                  s["seconds"].get<double>());
    if (with_report)
      std::printf("  report: %s (open it in a browser: xdg-open %s)\n",
                  (out / "report.html").c_str(), (out / "report.html").c_str());
  }
}

void runAnalyze(const AnalyzeArgs& a) {
  const bool processed = fs::exists(a.input / "range") || fs::exists(a.input / "source.json");
  const bool is_clip = fs::exists(a.input / "clip.yaml");
  if (!processed && !is_clip)
    throw std::invalid_argument(
        "INPUT: " + a.input.string() +
        " is neither a folder written by `handscan process` nor a simulated clip; for a "
        "recorded session run `handscan process SESSION --out DIR` first");
  if (is_clip && !a.from_truth)
    throw std::invalid_argument("INPUT: " + a.input.string() +
                                " is a clip: run `handscan process` on it first, or analyse "
                                "its truth with --from-truth");
  // The clip whose truth judges the result: the input itself, or the one it was processed from.
  fs::path truth_clip;
  if (is_clip) {
    truth_clip = a.input;
  } else {
    const json src = readJson(a.input / "source.json");
    if (src.contains("truth_clip") && src["truth_clip"].is_string())
      truth_clip = src["truth_clip"].get<std::string>();
  }
  if (a.from_truth && truth_clip.empty())
    throw std::invalid_argument("--from-truth: " + a.input.string() +
                                " was not processed from a simulated clip with truth");
  const Study study = a.from_truth ? sim::openTruthStudy(truth_clip) : openProcessedStudy(a.input);

  AnalysisOptions o;
  o.carve = a.carve;
  o.radius_mm = static_cast<float>(a.radius);
  o.one_sided_smoothing_mm = a.one_sided_smoothing;
  if (!a.poses.empty()) std::tie(o.first_pose, o.end_pose) = parseRange(a.poses);
  o.colour_pose = a.pose;
  const AnalysisProgress progress = progressLines(a.json);

  std::vector<StageTime> times;
  std::vector<SegmentShape> shapes = a.shapes.empty()
                                         ? carveShapes(study, o.carve, progress, &times)
                                         : readShapes(a.shapes, study.model);
  Analysis result = analyze(study, std::move(shapes), o, progress);
  result.stages.insert(result.stages.begin(), times.begin(), times.end());
  json summary = analysisSummary(result);
  summary["from_truth"] = a.from_truth;
  summary["shapes_from"] = a.shapes.empty() ? json("carved") : json(a.shapes.string());
  summary["carve"] = {{"voxel_mm", o.carve.voxel_mm},
                      {"margin_mm", o.carve.margin_mm},
                      {"window_px", o.carve.window_px},
                      {"min_votes", o.carve.min_votes},
                      {"min_support", o.carve.min_support},
                      {"step_px", o.carve.step_px},
                      {"assign_slack_mm", o.carve.assign_slack_mm}};
  summary["one_sided_smoothing_mm"] = o.one_sided_smoothing_mm;
  if (!truth_clip.empty() && fs::exists(truth_clip / "truth" / "surface") &&
      !fs::is_empty(truth_clip / "truth" / "surface")) {
    summary["truth"] = sim::toJson(sim::scoreAgainstTruth(result, study, truth_clip, progress));
    summary["truth"]["clip"] = truth_clip.string();
  }
  writeAnalysis(result, study, a.out, a.force, summary);
  int report = 0;
  if (!a.no_report) report = runReport(a.out, a.json);
  printSummary(summary, a.out, report == 0 && !a.no_report, a.json);
  if (report != 0)
    throw std::runtime_error("the figures and report.html failed (python3 exit status " +
                             std::to_string(report) + "); the analysis is in " + a.out.string());
}

// The truth block of a merged folder: recomputed when the clip is at hand.
void addTruth(json& summary, const Analysis& m, bool from_truth, const json& first) {
  if (!first.contains("truth") || !first["truth"].contains("clip")) return;
  const fs::path clip = first["truth"]["clip"].get<std::string>();
  if (!fs::exists(clip / "truth" / "surface")) {
    std::fprintf(stderr, "analyze merge: %s: not here; the merged folder has no truth block\n",
                 clip.c_str());
    return;
  }
  const Study study = from_truth ? sim::openTruthStudy(clip) : openProcessedStudy(m.source);
  summary["truth"] = sim::toJson(sim::scoreAgainstTruth(m, study, clip, progressLines(true)));
  summary["truth"]["clip"] = clip.string();
}

void runMerge(const MergeArgs& a) {
  if (a.parts.size() < 2) throw std::invalid_argument("merge: give at least two folders");
  const HandModel model = HandModel::load(a.parts[0] / "hand.yaml");
  std::vector<Analysis> parts;
  std::vector<json> summaries;
  for (const fs::path& p : a.parts) {
    parts.push_back(readAnalysis(p, model));
    summaries.push_back(readJson(p / "summary.json"));
  }
  // The colour pose stays the first range's: its PLY is copied.
  size_t first = 0;
  for (size_t i = 1; i < parts.size(); ++i)
    if (parts[i].first_pose < parts[first].first_pose) first = i;
  const fs::path colour_from = a.parts[first];
  const json head = summaries[first];
  Analysis m = mergeAnalyses(std::move(parts), a.parts);
  AnalysisOptions o;
  // The first range's smoothing (none in a folder written before it: each point alone).
  o.one_sided_smoothing_mm = head.value("one_sided_smoothing_mm", 0.0);
  computeStatistics(m, model, o);
  json summary = analysisSummary(m);
  for (const char* key : {"from_truth", "shapes_from", "carve", "one_sided_smoothing_mm"})
    if (head.contains(key)) summary[key] = head[key];
  summary["merged_from"] = a.parts;
  addTruth(summary, m, head.value("from_truth", false), head);
  writeAnalysis(m, model, nullptr, colour_from, a.out, a.force, summary);
  const int report = a.no_report ? 0 : runReport(a.out, a.json);
  printSummary(summary, a.out, report == 0 && !a.no_report, a.json);
  if (report != 0)
    throw std::runtime_error("the figures and report.html failed (python3 exit status " +
                             std::to_string(report) + "); the analysis is in " + a.out.string());
}

void runCompare(const CompareArgs& a) {
  const HandModel model = HandModel::load(a.a / "hand.yaml");
  const Analysis x = readAnalysis(a.a, model), y = readAnalysis(a.b, model);
  const AnalysisComparison c = compareAnalyses(x, y, a.match_mm);
  json segs = json::array();
  for (const auto& s : c.segments)
    segs.push_back({{"segment", s.segment},
                    {"points_a", s.points_a},
                    {"points_b", s.points_b},
                    {"a_to_b_mm", s.a_to_b_mm},
                    {"b_to_a_mm", s.b_to_a_mm},
                    {"chamfer_mm", s.chamfer_mm},
                    {"beyond_cap_a", s.beyond_cap_a},
                    {"beyond_cap_b", s.beyond_cap_b},
                    {"pairs", s.pairs},
                    {"values", s.values},
                    {"mae_mm", s.mae_mm}});
  const json j{{"a", a.a.string()},      {"b", a.b.string()},
               {"match_mm", a.match_mm}, {"chamfer_mm", c.chamfer_mm},
               {"mae_mm", c.mae_mm},     {"values", c.values},
               {"segments", segs}};
  if (a.json) {
    std::printf("%s\n", j.dump(2).c_str());
    return;
  }
  std::printf("compare: A %s\n         B %s\n", a.a.c_str(), a.b.c_str());
  std::printf(
      "  seg  points A  points B   A->B mm   B->A mm  Chamfer mm  deformation MAE mm "
      "(values)\n");
  for (const auto& s : c.segments)
    std::printf("  %-3s %9zu %9zu %9.3f %9.3f %11.3f %12.3f (%zu)\n", s.segment.c_str(), s.points_a,
                s.points_b, s.a_to_b_mm, s.b_to_a_mm, s.chamfer_mm, s.mae_mm, s.values);
  std::printf(
      "  all: Chamfer %.3f mm (mean of both directions over all points), deformation "
      "MAE %.3f mm over %zu values where both have one\n",
      c.chamfer_mm, c.mae_mm, c.values);
}

}  // namespace

void addAnalyzeCommand(CLI::App& app) {
  auto a = std::make_shared<AnalyzeArgs>();
  CLI::App* cmd = app.add_subcommand(
      "analyze",
      "Segment shapes (PPP intersection), non-rigid deformation, pose parameters, "
      "figures 9-11 and report.html (docs/analysis.md)");
  cmd->add_option("INPUT", a->input,
                  "A folder written by `handscan process`, or with --from-truth a simulated clip");
  cmd->add_option("--out", a->out, "Output folder");
  cmd->add_option("--pose", a->pose, "The pose drawn in colour (pose_KKKK_colour.ply, fig10)");
  cmd->add_option("--radius", a->radius,
                  "A shape point gets a value only with an observed triangle this near (mm)")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--poses", a->poses,
                  "Deformation and pose parameters for poses A:B only (shapes from all poses, "
                  "or --shapes)");
  cmd->add_option("--shapes", a->shapes,
                  "Take the segment shapes from an earlier run's folder instead of carving")
      ->check(CLI::ExistingDirectory);
  cmd->add_flag("--from-truth", a->from_truth,
                "Analyse the simulator's truth (depth where lit, motions, markers) instead of "
                "the measurement");
  cmd->add_option("--voxel", a->carve.voxel_mm, "Shape cells (mm)")->check(CLI::PositiveNumber);
  cmd->add_option("--margin", a->carve.margin_mm,
                  "Carve a point only this far in front of an observed surface (mm)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--votes", a->carve.min_votes, "Views that must see through a point to carve it")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--support", a->carve.min_support,
                  "Poses that must observe a cell for it to be a candidate")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--one-sided-smoothing", a->one_sided_smoothing,
                  "The one-sided deformation averages each pose's signed values over the shape "
                  "points this near (mm; 0: each alone)")
      ->check(CLI::Range(0.0, 10.0));
  cmd->add_flag("--force", a->force, "Replace an existing --out");
  cmd->add_flag("--no-report", a->no_report, "Skip the figures and report.html (no Python)");
  cmd->add_flag("--json", a->json, "Print the summary as JSON (stdout); progress only on a tty");
  auto m = std::make_shared<MergeArgs>();
  CLI::App* merge = cmd->add_subcommand(
      "merge", "Join folders of consecutive --poses ranges (run with the same --shapes) into one");
  merge->add_option("DIR", m->parts, "The ranges' folders")
      ->required()
      ->check(CLI::ExistingDirectory);
  merge->add_option("--out", m->out, "Output folder")->required();
  merge->add_flag("--force", m->force, "Replace an existing --out");
  merge->add_flag("--no-report", m->no_report, "Skip the figures and report.html");
  merge->add_flag("--json", m->json, "Print the summary as JSON (stdout)");
  auto c = std::make_shared<CompareArgs>();
  CLI::App* compare = cmd->add_subcommand(
      "compare", "Shapes (Chamfer) and deformation (MAE) of two analyses of the same poses");
  compare->add_option("A", c->a, "An analysis folder")->required()->check(CLI::ExistingDirectory);
  compare->add_option("B", c->b, "Another, of the same poses")
      ->required()
      ->check(CLI::ExistingDirectory);
  compare
      ->add_option("--match", c->match_mm,
                   "Pair a point of A with B's nearest within this for the MAE (mm)")
      ->check(CLI::PositiveNumber);
  compare->add_flag("--json", c->json, "Print the comparison as JSON (stdout)");
  auto wrap = [](auto&& f) {
    try {
      f();
    } catch (const StudyError& e) {
      throw std::invalid_argument(e.what());
    }
  };
  merge->callback([m, wrap] { wrap([&] { runMerge(*m); }); });
  compare->callback([c, wrap] { wrap([&] { runCompare(*c); }); });
  cmd->callback([cmd, a, wrap] {
    if (cmd->got_subcommand("merge") || cmd->got_subcommand("compare")) return;
    if (a->input.empty()) throw std::invalid_argument("INPUT: required (or: merge, compare)");
    if (a->out.empty()) throw std::invalid_argument("--out: required");
    wrap([&] { runAnalyze(*a); });
  });
}

}  // namespace handscan::cli
