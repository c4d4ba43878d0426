// `handscan bench capture`: the daemon's capture pipeline on in-process simulated cameras at a
// given trigger rate, with the frame-statistics stage; prints what a rate test needs.
#include "clients/handscan/bench_command.h"

#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>

#include "cli/checks.h"
#include "clients/handscan/deformation_bench.h"
#include "clients/handscan/record_bench.h"
#include "daemon/rig_factory.h"
#include "daemon/session.h"
#include "daemon/stages.h"

namespace handscan::cli {
namespace {

struct CaptureArgs {
  int cameras = 39, width = 1600, height = 1200;
  double rate = 30, seconds = 10;
  std::string link = "gige", clip;
  std::vector<double> sweep;
  std::vector<std::string> stages = {"frame-stats"};
  bool json = false;
  bool cameras_given = false;  // --cameras on the command line (with --clip: its first N)
};

double cpuSeconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_utime.tv_sec + u.ru_utime.tv_usec / 1e6 + u.ru_stime.tv_sec +
         u.ru_stime.tv_usec / 1e6;
}

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size())))];
}

nlohmann::json runOnce(const CaptureArgs& a, double rate) {
  DaemonConfig cfg;
  cfg.source = "handscan bench capture";
  if (!parseSimLink(a.link, &cfg.sim_link))
    throw CLI::ValidationError("--link", "expected gige, 10gige or none, got '" + a.link + "'");
  cfg.sim_clip = a.clip;
  cfg.stages = a.stages;
  for (const std::string& s : a.stages)
    if (const StageKind* k = findStage(s); k && k->needs_calibration && a.clip.empty())
      throw CLI::ValidationError("--stages", s + " needs --clip (calibration" +
                                                 (k->needs_hand_model ? ", hand model" : "") +
                                                 ", frames)");
  const bool markers = std::find(a.stages.begin(), a.stages.end(), "markers") != a.stages.end();
  const bool oneshot = std::find(a.stages.begin(), a.stages.end(), "oneshot") != a.stages.end();
  cfg.sim_width = a.width;
  cfg.sim_height = a.height;
  if (!a.clip.empty()) {
    cfg.cameras_from_clip = true;
    cfg.camera_prototype.config.pixel_format = PixelFormat::kBayerRG8;
    camerasFromClip(cfg);
    // The clip's calibration names every camera the stages use: serve them all.
    if (a.cameras_given && static_cast<size_t>(a.cameras) != cfg.cameras.size())
      throw CLI::ValidationError("--cameras", "the clip has " + std::to_string(cfg.cameras.size()) +
                                                  " cameras and serves them all (got " +
                                                  std::to_string(a.cameras) + ")");
  } else {
    for (int i = 0; i < a.cameras; ++i) {
      CameraEntry e;
      e.config.name = "cam_" + std::string(i < 10 ? "0" : "") + std::to_string(i);
      e.config.id = "SIM" + std::to_string(i);
      e.config.width = a.width;
      e.config.height = a.height;
      cfg.cameras.push_back(e);
    }
  }
  auto rig = buildRig(cfg);
  // The frames' size as served: the clip's, or --width × --height.
  const int width = cfg.cameras.at(0).config.width, height = cfg.cameras.at(0).config.height;
  Session s(cfg, rig.get());
  SessionSpec spec;
  spec.name = "bench";
  spec.frames = static_cast<uint64_t>(std::llround(rate * a.seconds));
  spec.rate_hz = rate;
  spec.record = false;
  auto sub = s.bus().subscribe(static_cast<size_t>(spec.frames) + 16);
  const double cpu0 = cpuSeconds();
  s.start(spec);
  s.waitTriggers(static_cast<int64_t>(a.seconds * 1000) + 10000);
  s.stop();
  std::vector<double> marker_ms, labelled, oneshot_ms, decoded;
  std::shared_ptr<const FrameSetResult> res;
  while (sub->pop(&res, std::chrono::milliseconds(0))) {
    if (res->oneshot) {
      oneshot_ms.push_back(res->oneshot->ms);
      double px = 0;
      for (const auto& v : res->oneshot->views)
        px += v.decoded_px;
      decoded.push_back(px);
    }
    if (res->markers) {
      marker_ms.push_back(res->markers->ms);
      labelled.push_back(static_cast<double>(
          std::count_if(res->markers->points.begin(), res->markers->points.end(),
                        [](const MarkerSetResult::Point& p) { return p.segment >= 0; })));
    }
  }
  const double cpu = cpuSeconds() - cpu0;
  const SessionCounts c = s.counts();
  const auto& asm_counters = s.assembler()->counters();
  uint64_t underruns = 0, ring_drops = 0;
  for (const auto& cam : rig->cameras) {
    underruns += cam->counters().underruns;
    ring_drops += cam->counters().dropped;
  }
  const uint64_t frames = asm_counters.frames_matched;
  const auto lat = s.latenciesMs();
  const LatenessStats l = s.scheduler()->lateness();
  const double link_limit = linkBitsPerSecond(cfg.sim_link) > 0
                                ? linkBitsPerSecond(cfg.sim_link) / (8.0 * width * height)
                                : 0;
  nlohmann::json j = {
      {"rate_hz", rate},
      {"seconds", a.seconds},
      {"cameras", rig->cameras.size()},
      {"width", width},
      {"height", height},
      {"link", a.link},
      {"link_limit_hz", link_limit},
      {"triggers", c.pulses},
      {"sets",
       {{"complete", c.complete}, {"partial", c.partial}, {"skipped_by_stages", c.skipped}}},
      {"zero_drop", c.partial == 0 && c.skipped == 0 && c.complete == c.pulses && underruns == 0},
      {"frames_per_s", static_cast<double>(frames) / a.seconds},
      {"frames",
       {{"matched", frames},
        {"late", asm_counters.frames_late.load()},
        {"orphan", asm_counters.frames_orphan.load()},
        {"underruns", underruns},
        {"ring_drops", ring_drops}}},
      {"trigger_lateness_us", {{"p50", l.p50_us}, {"p99", l.p99_us}, {"max", l.max_us}}},
      {"trigger_realtime", s.scheduler()->realtime()},
      {"set_latency_ms", {{"p50", percentile(lat, 0.5)}, {"p99", percentile(lat, 0.99)}}},
      {"cpu_us_per_frame", frames ? cpu * 1e6 / static_cast<double>(frames) : 0},
      {"assembler_us_per_frame",
       frames ? static_cast<double>(asm_counters.busy_ns.load()) / 1e3 / static_cast<double>(frames)
              : 0},
  };
  if (markers)
    j["markers"] = {
        {"stage_ms", {{"p50", percentile(marker_ms, 0.5)}, {"p99", percentile(marker_ms, 0.99)}}},
        {"labelled_per_set",
         {{"p50", percentile(labelled, 0.5)}, {"min", percentile(labelled, 0)}}}};
  if (oneshot)
    j["oneshot"] = {
        {"stage_ms", {{"p50", percentile(oneshot_ms, 0.5)}, {"p99", percentile(oneshot_ms, 0.99)}}},
        {"decoded_px_per_set",
         {{"p50", percentile(decoded, 0.5)}, {"min", percentile(decoded, 0)}}}};
  j["stages"] = a.stages;
  return j;
}

// A live stage's line of the summary, when the bench ran it: its time per set, and the per-set
// count under `count_key` (p50 and min).
void printStageLine(const nlohmann::json& j, const char* stage, const char* name,
                    const char* count_key, const char* count_name) {
  if (!j.contains(stage)) return;
  const nlohmann::json& s = j[stage];
  std::printf("  %s stage p50 %.1f ms, p99 %.1f ms per set; %s p50 %.0f, min %.0f\n", name,
              s["stage_ms"]["p50"].get<double>(), s["stage_ms"]["p99"].get<double>(), count_name,
              s[count_key]["p50"].get<double>(), s[count_key]["min"].get<double>());
}

void print(const nlohmann::json& j) {
  std::printf("capture %s cameras %dx%d at %.1f Hz for %.0f s, link %s (limit %.1f Hz)\n",
              j["cameras"].dump().c_str(), j["width"].get<int>(), j["height"].get<int>(),
              j["rate_hz"].get<double>(), j["seconds"].get<double>(),
              j["link"].get<std::string>().c_str(), j["link_limit_hz"].get<double>());
  std::printf("  sets: %s complete, %s partial, %s skipped by the stages of %s triggers%s\n",
              j["sets"]["complete"].dump().c_str(), j["sets"]["partial"].dump().c_str(),
              j["sets"]["skipped_by_stages"].dump().c_str(), j["triggers"].dump().c_str(),
              j["zero_drop"].get<bool>() ? "  (zero drop)" : "");
  std::printf("  frames/s %.0f; trigger lateness p50 %.0f us, p99 %.0f us, max %.0f us (%s)\n",
              j["frames_per_s"].get<double>(), j["trigger_lateness_us"]["p50"].get<double>(),
              j["trigger_lateness_us"]["p99"].get<double>(),
              j["trigger_lateness_us"]["max"].get<double>(),
              j["trigger_realtime"].get<bool>() ? "SCHED_FIFO" : "SCHED_OTHER");
  std::printf("  trigger -> frame set latency p50 %.1f ms, p99 %.1f ms\n",
              j["set_latency_ms"]["p50"].get<double>(), j["set_latency_ms"]["p99"].get<double>());
  std::printf("  CPU %.1f us per frame (process); assembler %.2f us per frame\n",
              j["cpu_us_per_frame"].get<double>(), j["assembler_us_per_frame"].get<double>());
  printStageLine(j, "markers", "marker", "labelled_per_set", "labelled markers");
  printStageLine(j, "oneshot", "one-shot", "decoded_px_per_set", "decoded pixels");
}

}  // namespace

void addBenchCommand(CLI::App& app) {
  CLI::App* bench = app.add_subcommand("bench", "Benchmarks of the live pipeline");
  bench->require_subcommand(1);
  auto a = std::make_shared<CaptureArgs>();
  CLI::App* cap =
      bench->add_subcommand("capture", "Capture pipeline on simulated cameras at a trigger rate");
  cap->add_option("--cameras", a->cameras, "Simulated cameras")
      ->capture_default_str()
      ->check(CLI::Range(1, 256));
  cap->add_option("--width", a->width, "Frame width (px)")
      ->capture_default_str()
      ->check(CLI::Range(16, 8192));
  cap->add_option("--height", a->height, "Frame height (px)")
      ->capture_default_str()
      ->check(CLI::Range(16, 8192));
  cap->add_option("--rate", a->rate, "Trigger rate (Hz)")->capture_default_str()->check(positive());
  cap->add_option("--seconds", a->seconds, "Duration (s)")
      ->capture_default_str()
      ->check(positive());
  cap->add_option("--link", a->link, "Each camera's link: gige, 10gige, none")
      ->capture_default_str();
  cap->add_option("--clip", a->clip, "Serve this clip's frames (default: synthetic frames)");
  cap->add_option("--sweep", a->sweep,
                  "Run at each of these rates (Hz > 0) and report the highest zero-drop one")
      ->delimiter(',')
      ->check(positive());
  cap->add_option(
         "--stages", a->stages,
         "Processing stages: " + stageNameList() + " (those with a calibration need --clip)")
      ->delimiter(',')
      ->capture_default_str()
      ->check(CLI::IsMember([] {
        std::vector<std::string> names;
        for (const StageKind& k : stageKinds())
          names.push_back(k.name);
        return names;
      }()));
  cap->add_flag("--json", a->json, "Machine-readable output");
  cap->callback([a, cap] {
    a->cameras_given = cap->count("--cameras") > 0;
    std::vector<double> rates = a->sweep.empty() ? std::vector<double>{a->rate} : a->sweep;
    nlohmann::json runs = nlohmann::json::array();
    double best = 0;
    for (double r : rates) {
      nlohmann::json j = runOnce(*a, r);
      if (j["zero_drop"].get<bool>()) best = std::max(best, r);
      if (!a->json) print(j);
      runs.push_back(j);
    }
    if (a->json) {
      nlohmann::json out = a->sweep.empty()
                               ? runs[0]
                               : nlohmann::json{{"runs", runs}, {"highest_zero_drop_hz", best}};
      std::printf("%s\n", out.dump(2).c_str());
    } else if (!a->sweep.empty()) {
      std::printf("highest zero-drop rate: %.1f Hz\n", best);
    }
  });
  addRecordBench(bench);
  addDeformationBench(bench);
}

}  // namespace handscan::cli
