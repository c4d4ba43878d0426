#include "clients/handscanctl/render.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "clients/handscanctl/format.h"
#include "core/printable.h"

namespace handscan::ctl {
namespace {

std::string rateText(double hz) {
  return hz > 0 ? fixed(hz, 1) + " Hz" : "manual";
}

std::string triggersText(const v1::SessionInfo& s) {
  return number(s.triggers()) + (s.frames() > 0 ? "/" + number(s.frames()) : "");
}

std::string countsText(const v1::SessionInfo& s) {
  std::string t = "triggers " + triggersText(s) + "  complete " + number(s.complete()) +
                  "  partial " + number(s.partial()) + "  processed " + number(s.processed()) +
                  "  skipped " + number(s.skipped());
  if (s.raw_frames())
    t += "  recorded " + number(s.recorded()) + "  store dropped " + number(s.store_dropped());
  return t;
}

std::string metadataText(const v1::SessionInfo& s) {
  std::vector<std::pair<std::string, std::string>> kv(s.metadata().begin(), s.metadata().end());
  std::sort(kv.begin(), kv.end());
  std::vector<std::string> parts;
  // Values as the operator typed them, but never as terminal control sequences.
  for (const auto& [k, v] : kv)
    parts.push_back(printable(k, 64) + "=" + printable(v, 4096));
  return join(parts, ", ");
}

std::string stagesText(const v1::Status& s) {
  std::vector<std::string> parts;
  for (const auto& st : s.stages())
    parts.push_back(st.stage() + " " + fixed(st.p50_ms(), 1) + "/" + fixed(st.p99_ms(), 1) + " ms");
  return parts.empty() ? "-" : join(parts, "  ") + " (p50/p99)";
}

std::string latenessText(const v1::Lateness& l) {
  return "p50 " + fixed(l.p50_us(), 0) + " us  p99 " + fixed(l.p99_us(), 0) + " us  max " +
         fixed(l.max_us(), 0) + " us";
}

std::string dropsText(const v1::Drops& d) {
  return "camera " + number(d.camera()) + "  assembler " + number(d.assembler()) + "  stage " +
         number(d.stage()) + "  store " + number(d.store()) + "  subscriber " +
         number(d.subscriber());
}

std::string storeText(const v1::StoreStatus& st) {
  std::string t = std::string(st.recording() ? "recording" : "idle") + "  recorded " +
                  number(st.recorded()) + "  backlog " + number(st.backlog_sets()) + " sets " +
                  fixed(st.backlog_mb(), 1) + " MB (peak " + fixed(st.backlog_peak_mb(), 1) +
                  " MB)  " + fixed(st.mb_per_s(), 1) + " MB/s";
  if (st.compression() > 0) t += "  compression " + fixed(st.compression(), 2);
  return t;
}

std::string freeText(const v1::StoreStatus& st) {
  std::vector<std::string> parts;
  for (const auto& r : st.roots())
    parts.push_back(r.path() + " " + fixed(r.free_gb(), 1) + " GB free");
  return join(parts, "  ");
}

uint64_t cameraDrops(const v1::CameraStatus& c) {
  return c.underruns() + c.timeouts() + c.dropped();
}

// 1500, 6.1 %, 0.25 ms: whole numbers without decimals.
std::string compact(double v, const std::string& unit) {
  const std::string n =
      std::fabs(v - std::round(v)) < 1e-9 ? fixed(v, 0) : fixed(v, std::fabs(v) < 10 ? 2 : 1);
  return unit.empty() ? n : n + " " + unit;
}

std::string line(const std::string& label, const std::string& text) {
  char b[16];
  std::snprintf(b, sizeof b, "%-10s", label.c_str());
  return b + text + "\n";
}

std::string holderText(const v1::ControlHolder& c) {
  if (c.holder().empty()) return "nobody holds it";
  return c.holder() + " since " + localTime(c.since_unix_ns());
}

std::string sessionSummary(const v1::SessionInfo& s) {
  std::string t = s.name() + "  " + sessionStateName(s.state()) + "  " + rateText(s.rate_hz());
  t += "  " + durationText(s.duration_s());
  if (s.raw_frames()) t += "  frames recorded (" + codecName(s.codec()) + ")";
  return t;
}

// The status's session: its summary, counts and error, or `none` when there is none.
std::string sessionLines(const v1::Status& s, const char* none) {
  if (!s.has_session()) return line("session", none);
  std::string o = line("session", sessionSummary(s.session()));
  o += line("", countsText(s.session()));
  if (!s.session().error().empty()) o += line("", "error: " + s.session().error());
  return o;
}

}  // namespace

std::string renderStatus(const v1::Status& s) {
  std::string o = "handscand " + s.daemon_version() + ", up " + durationText(s.uptime_s()) +
                  "; control: " + (s.control_holder().empty() ? "nobody" : s.control_holder()) +
                  "; " + std::to_string(s.subscribers()) + " subscribers\n";
  o += sessionLines(s, "none since the daemon started");
  o += line("trigger", (s.session_running() ? rateText(s.trigger_rate_hz()) : "idle") +
                           "  lateness " + latenessText(s.trigger_lateness()) + "  (" +
                           number(s.trigger_lateness().count()) + " pulses)");
  o += line("pipeline", "pending " + number(s.assembler_pending()) + " sets  in the stages " +
                            number(s.graph_in_flight()));
  o += line("stages", stagesText(s));
  o += line("store", storeText(s.store()));
  if (s.store().roots_size() > 0) o += line("", freeText(s.store()));
  if (!s.store().failure().empty()) o += line("", "failure: " + s.store().failure());
  o += line("drops", dropsText(s.drops()));
  if (!s.trigger_problem().empty()) o += line("problem", "trigger: " + s.trigger_problem());
  for (const auto& c : s.cameras())
    if (!c.problem().empty()) o += line("problem", c.name() + ": " + c.problem());
  if (s.cameras_size() == 0) return o;
  // Each camera's counters (the role is in `cameras`).
  Table t({"camera", "state", "fps", "frames", "incompl", "timeout", "underrun", "dropped", "late",
           "miss-sets", "pkt-miss", "resend-req", "resent", "reconn"});
  for (const auto& c : s.cameras())
    t.add({c.name(), cameraStateName(c.state()), fixed(c.fps(), 1), number(c.completed()),
           number(c.incomplete()), number(c.timeouts()), number(c.underruns()), number(c.dropped()),
           number(c.late()), number(c.missing_in_sets()), number(c.packets_missing()),
           number(c.resend_requests()), number(c.packets_resent()), number(c.reconnects())});
  return o + "\n" + t.render();
}

std::string renderRig(const v1::Rig& r) {
  std::string o = line(
      "rig", std::to_string(r.cameras_size()) + " cameras, trigger " +
                 (r.trigger().empty() ? "-" : r.trigger()) + ", stages " +
                 (r.stages().empty() ? "-" : join({r.stages().begin(), r.stages().end()}, ",")) +
                 ", handscand " + r.version());
  o += line("calib", r.calibration_file().empty()
                         ? "none"
                         : r.calibration_file() + " (" + localTime(r.calibration_unix_ns()) + ")");
  o += line("storage", r.storage_root());
  o += line("config", r.config_file());
  o += line("control", holderText(r.control()));
  if (r.cameras_size() == 0) return o;
  Table t({"camera", "serial", "role", "driver", "state", "size", "format", "exposure", "gain",
           "wb r/b"});
  for (const auto& c : r.cameras())
    t.add({c.name(), c.serial(), roleName(c.role()), c.driver(), cameraStateName(c.state()),
           std::to_string(c.width()) + "x" + std::to_string(c.height()), c.pixel_format(),
           fixed(c.exposure_us(), 0) + " us", fixed(c.gain_db(), 1) + " dB",
           fixed(c.white_balance_red(), 2) + "/" + fixed(c.white_balance_blue(), 2)});
  return o + "\n" + t.render();
}

std::string renderControl(const v1::ControlHolder& c) {
  return "control: " + holderText(c) + "\n";
}

std::string renderSession(const v1::SessionInfo& s) {
  std::string o = line("session", printable(s.name(), 128) + "  " + sessionStateName(s.state()));
  if (!s.error().empty()) o += line("error", printable(s.error(), 4096));
  if (!s.path().empty()) o += line("path", printable(s.path(), 4096));
  o += line("started", localTime(s.started_unix_ns()) +
                           (s.started_by().empty() ? "" : " by " + printable(s.started_by(), 128)) +
                           ", " + durationText(s.duration_s()));
  o += line("trigger",
            rateText(s.rate_hz()) + (s.frames() > 0 ? ", " + number(s.frames()) + " planned" : ""));
  o += line("frames", s.raw_frames() ? "recorded, " + codecName(s.codec()) : "not recorded");
  if (s.stages_size() > 0) o += line("stages", join({s.stages().begin(), s.stages().end()}, ", "));
  if (!s.metadata().empty()) o += line("metadata", metadataText(s));
  o += line("counts", countsText(s));
  if (s.incomplete()) {
    o += line("", "INCOMPLETE: some frame sets were not taken or not recorded whole");
    for (const auto& l : s.losses())
      o += line("", "  " + printable(l, 4096));
  }
  return o;
}

std::string renderSessionList(const v1::ListSessionsReply& r) {
  if (r.sessions_size() == 0) return "no sessions\n";
  Table t({"session", "state", "started", "by", "rate", "duration", "triggers", "complete",
           "partial", "recorded", "frames"});
  for (const auto& s : r.sessions())
    t.add({printable(s.name(), 128),
           sessionStateName(s.state()) + (s.incomplete() ? " (incomplete)" : ""),
           localTime(s.started_unix_ns()),
           s.started_by().empty() ? "-" : printable(s.started_by(), 128), rateText(s.rate_hz()),
           durationText(s.duration_s()), number(s.triggers()), number(s.complete()),
           number(s.partial()), number(s.recorded()), s.raw_frames() ? codecName(s.codec()) : "-"});
  return t.render();
}

std::string renderSettings(const v1::SetCameraSettingsReply& r) {
  if (r.results_size() == 0) return "no camera addressed\n";
  Table t({"camera", "result", "exposure", "gain", "wb r/b"});
  for (const auto& c : r.results()) {
    if (c.ok())
      t.add({c.camera(), "ok", fixed(c.exposure_us(), 0) + " us", fixed(c.gain_db(), 1) + " dB",
             fixed(c.white_balance_red(), 2) + "/" + fixed(c.white_balance_blue(), 2)});
    else
      t.add({c.camera(), "FAILED: " + c.error(), "", "", ""});
  }
  return t.render();
}

std::string renderCheck(const v1::CheckReport& r) {
  std::string o;
  Table items({"check", "level", "value", "limit", "detail"});
  for (const auto& i : r.items())
    items.add({i.name(), checkLevelName(i.level()), compact(i.value(), i.unit()),
               compact(i.limit(), i.unit()), i.detail()});
  o += items.render();
  if (r.cameras_size() > 0) {
    Table cams({"camera", "answered", "latency p50", "latency max", "level"});
    for (const auto& c : r.cameras())
      cams.add({c.camera(), std::to_string(c.answered()) + "/" + std::to_string(c.sent()),
                fixed(c.latency_p50_ms(), 2) + " ms", fixed(c.latency_max_ms(), 2) + " ms",
                checkLevelName(c.level())});
    o += "\n" + cams.render();
  }
  int failed_items = 0, failed_cams = 0, warned = 0;
  for (const auto& i : r.items()) {
    failed_items += i.level() == v1::CHECK_LEVEL_FAIL;
    warned += i.level() == v1::CHECK_LEVEL_WARN;
  }
  for (const auto& c : r.cameras()) {
    failed_cams += c.level() == v1::CHECK_LEVEL_FAIL;
    warned += c.level() == v1::CHECK_LEVEL_WARN;
  }
  o += "\ncheck: ";
  if (r.ok()) {
    o += "passed";
    if (warned) o += " with " + std::to_string(warned) + (warned == 1 ? " warning" : " warnings");
  } else {
    o += "FAILED (" + std::to_string(failed_items) + " checks, " + std::to_string(failed_cams) +
         " cameras failed)";
  }
  return o + "\n";
}

std::string progressLine(const v1::SessionInfo& s) {
  std::string t = s.name() + " " + sessionStateName(s.state()) + "  " +
                  durationText(s.duration_s()) + "  triggers " + triggersText(s) + "  complete " +
                  number(s.complete()) + "  partial " + number(s.partial());
  if (s.raw_frames()) t += "  recorded " + number(s.recorded());
  if (s.store_dropped() > 0) t += "  store dropped " + number(s.store_dropped());
  return t;
}

std::string resultLine(const v1::FrameSetResult& r, const std::vector<v1::Component>& components) {
  auto wants = [&](v1::Component c) {
    if (components.empty())
      return c == v1::COMPONENT_MARKERS || c == v1::COMPONENT_SEGMENTS ||
             c == v1::COMPONENT_ONESHOT;
    return std::find(components.begin(), components.end(), c) != components.end();
  };
  char b[128];
  std::snprintf(b, sizeof b, "seq %8llu  %-8s  %-9s", static_cast<unsigned long long>(r.seq()),
                outcomeName(r.outcome()).c_str(), r.processed() ? "processed" : "skipped");
  std::string t = b;
  if (wants(v1::COMPONENT_MARKERS)) {
    const auto labelled = std::count_if(r.markers().begin(), r.markers().end(),
                                        [](const v1::Marker& m) { return !m.segment().empty(); });
    std::snprintf(b, sizeof b, "  markers %3ld/%-3d labelled", static_cast<long>(labelled),
                  r.markers_size());
    t += b;
  }
  if (wants(v1::COMPONENT_SEGMENTS)) {
    const auto valid = std::count_if(r.segments().begin(), r.segments().end(),
                                     [](const v1::SegmentMotion& m) { return m.valid(); });
    std::snprintf(b, sizeof b, "  segments %2ld/%-2d valid", static_cast<long>(valid),
                  r.segments_size());
    t += b;
  }
  if (wants(v1::COMPONENT_ONESHOT)) {
    std::snprintf(b, sizeof b, "  oneshot %9llu px %d/%d views",
                  static_cast<unsigned long long>(r.oneshot().decoded_px()),
                  r.oneshot().views_decoded(), r.oneshot().views());
    t += b;
  }
  std::snprintf(b, sizeof b, "  latency %6.1f ms", r.latency_ms());
  t += b;
  if (wants(v1::COMPONENT_CAMERAS)) {
    int missing = 0;
    for (const auto& c : r.cameras())
      missing += c.missing();
    t += "  cameras " + std::to_string(r.cameras_size() - missing) + "/" +
         std::to_string(r.cameras_size());
  }
  if (r.missing_cameras_size() > 0)
    t += "  missing " + join({r.missing_cameras().begin(), r.missing_cameras().end()}, ",");
  if (r.dropped() > 0) t += "  dropped " + number(r.dropped());
  return t + "\n";
}

std::string monitorScreen(const v1::Status& s, int columns) {
  // At 80 x 24 the 39 cameras fit below these lines.
  std::string o = "handscand " + s.daemon_version() + "  up " + durationText(s.uptime_s()) +
                  "  control " + (s.control_holder().empty() ? "nobody" : s.control_holder()) +
                  "  " + localTime(s.time_unix_ns()) + "\n";
  o += sessionLines(s, "none");
  o += line("trigger", (s.session_running() ? rateText(s.trigger_rate_hz()) : "idle") +
                           "  lateness " + latenessText(s.trigger_lateness()));
  o += line("pipeline", "pending " + number(s.assembler_pending()) + "  in the stages " +
                            number(s.graph_in_flight()) + "  subscribers " +
                            std::to_string(s.subscribers()));
  o += line("stages", stagesText(s));
  o += line("store", storeText(s.store()));
  if (s.store().roots_size() > 0) o += line("free", freeText(s.store()));
  if (!s.store().failure().empty()) o += line("", "FAILURE: " + s.store().failure());
  o += line("drops", dropsText(s.drops()));
  if (s.skipped() > 0) o += line("", "this view missed " + number(s.skipped()) + " updates");
  if (s.cameras_size() == 0) return o;
  // Cameras in as many columns as fit: name, fps (or the state when not streaming), frames the
  // driver lost, sets that left without its frame.
  int name_w = 6;
  for (const auto& c : s.cameras())
    name_w = std::max(name_w, std::min(16, static_cast<int>(c.name().size())));
  const int cell_w = name_w + 16, gap = 2;
  const int per_row = std::max(1, (columns + gap) / (cell_w + gap));
  const int n = s.cameras_size(), rows = (n + per_row - 1) / per_row;
  char b[96];
  std::string head;
  for (int c = 0; c < std::min(per_row, n); ++c) {
    std::snprintf(b, sizeof b, "%s%-*s %5s %4s %4s", c ? "  " : "", name_w, "camera", "fps", "drop",
                  "miss");
    head += b;
  }
  o += head + "\n";
  for (int r = 0; r < rows; ++r) {
    std::string l;
    for (int c = 0; c < per_row; ++c) {
      const int i = c * rows + r;
      if (i >= n) break;
      const auto& cam = s.cameras(i);
      const std::string fps = cam.state() == v1::CAMERA_STATE_STREAMING
                                  ? fixed(cam.fps(), 1)
                                  : cameraStateName(cam.state()).substr(0, 5);
      std::snprintf(b, sizeof b, "%s%-*.*s %5s %4llu %4llu", c ? "  " : "", name_w, name_w,
                    cam.name().c_str(), fps.c_str(),
                    static_cast<unsigned long long>(cameraDrops(cam)),
                    static_cast<unsigned long long>(cam.missing_in_sets()));
      l += b;
    }
    o += l + "\n";
  }
  return o;
}

std::string monitorLine(const v1::Status& s) {
  std::string t = localTime(s.time_unix_ns());
  if (s.has_session()) {
    const auto& se = s.session();
    t += "  " + se.name() + " " + sessionStateName(se.state()) + "  triggers " +
         number(se.triggers()) + " complete " + number(se.complete()) + " partial " +
         number(se.partial()) + " skipped " + number(se.skipped());
    if (se.raw_frames()) t += " recorded " + number(se.recorded());
  } else {
    t += "  no session";
  }
  double fps_min = 0, fps_max = 0;
  uint64_t drops = 0;
  for (int i = 0; i < s.cameras_size(); ++i) {
    const auto& c = s.cameras(i);
    fps_min = i == 0 ? c.fps() : std::min(fps_min, c.fps());
    fps_max = i == 0 ? c.fps() : std::max(fps_max, c.fps());
    drops += cameraDrops(c);
  }
  t += "  | fps " + fixed(fps_min, 1) + "-" + fixed(fps_max, 1) + " camera drops " + number(drops);
  t += "  | lateness p99 " + fixed(s.trigger_lateness().p99_us(), 0) + " us";
  double p99 = 0;
  for (const auto& st : s.stages())
    p99 = std::max(p99, st.p99_ms());
  t += "  | stage p99 " + fixed(p99, 1) + " ms";
  t += "  | store backlog " + number(s.store().backlog_sets()) + " " +
       fixed(s.store().mb_per_s(), 1) + " MB/s";
  const auto& d = s.drops();
  t += "  | drops camera " + number(d.camera()) + " assembler " + number(d.assembler()) +
       " stage " + number(d.stage()) + " store " + number(d.store()) + " subscriber " +
       number(d.subscriber());
  if (s.skipped() > 0) t += "  | missed " + number(s.skipped());
  return t + "\n";
}

}  // namespace handscan::ctl
