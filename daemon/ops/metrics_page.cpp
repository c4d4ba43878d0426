#include "daemon/ops/metrics_page.h"

#include <httplib.h>
#include <spdlog/spdlog.h>
#include <sys/socket.h>

#include <atomic>
#include <cerrno>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstring>
#include <stdexcept>
#include <utility>
#include <vector>

namespace handscan::ops {
namespace {

namespace v1 = handscan::v1;
using Labels = std::vector<std::pair<std::string, std::string>>;

std::string escapeLabel(const std::string& v) {
  std::string out;
  out.reserve(v.size());
  for (char c : v) {
    if (c == '\\')
      out += "\\\\";
    else if (c == '"')
      out += "\\\"";
    else if (c == '\n')
      out += "\\n";
    else
      out += c;
  }
  return out;
}

std::string number(double v) {
  if (std::isnan(v)) return "NaN";
  if (std::isinf(v)) return v > 0 ? "+Inf" : "-Inf";
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, r.ptr);
}

std::string number(uint64_t v) {
  return std::to_string(v);
}

// Writes families in order; each family's # HELP and # TYPE come once, before its samples.
class Exposition {
 public:
  void family(const char* name, const char* type, const char* help) {
    out_ += "# HELP ";
    out_ += name;
    out_ += ' ';
    out_ += help;  // our own text: no backslash or newline to escape
    out_ += "\n# TYPE ";
    out_ += name;
    out_ += ' ';
    out_ += type;
    out_ += '\n';
  }
  template <typename T>
  void sample(const char* name, const Labels& labels, T value) {
    out_ += name;
    if (!labels.empty()) {
      out_ += '{';
      for (size_t i = 0; i < labels.size(); ++i) {
        if (i) out_ += ',';
        out_ += labels[i].first;
        out_ += "=\"";
        out_ += escapeLabel(labels[i].second);
        out_ += '"';
      }
      out_ += '}';
    }
    out_ += ' ';
    out_ += number(value);
    out_ += '\n';
  }
  template <typename T>
  void single(const char* name, const char* type, const char* help, T value) {
    family(name, type, help);
    sample(name, {}, value);
  }
  std::string take() { return std::move(out_); }

 private:
  std::string out_;
};

const char* roleName(v1::CameraRole r) {
  switch (r) {
    case v1::CAMERA_ROLE_MARKER:
      return "marker";
    case v1::CAMERA_ROLE_SCANNER:
      return "scanner";
    default:
      return "unspecified";
  }
}

Labels cameraLabels(const v1::CameraStatus& c) {
  return {{"camera", c.name()}, {"role", roleName(c.role())}};
}

double bool01(bool b) {
  return b ? 1.0 : 0.0;
}

void cameraFamilies(Exposition& e, const v1::Status& s) {
  if (s.cameras().empty()) return;
  e.family("handscan_camera_state", "gauge",
           "Camera state: 1 for the state the camera is in, 0 for the others.");
  static const std::pair<v1::CameraState, const char*> kStates[] = {
      {v1::CAMERA_STATE_CLOSED, "closed"},
      {v1::CAMERA_STATE_OPEN, "open"},
      {v1::CAMERA_STATE_STREAMING, "streaming"},
      {v1::CAMERA_STATE_LOST, "lost"}};
  for (const auto& c : s.cameras())
    for (const auto& [state, name] : kStates) {
      Labels l = cameraLabels(c);
      l.emplace_back("state", name);
      e.sample("handscan_camera_state", l, bool01(c.state() == state));
    }
  e.family("handscan_camera_fps", "gauge", "Completed frames per second over the last second.");
  for (const auto& c : s.cameras())
    e.sample("handscan_camera_fps", cameraLabels(c), c.fps());

  struct Counter {
    const char* name;
    const char* help;
    uint64_t (v1::CameraStatus::*get)() const;
  };
  static const Counter kCounters[] = {
      {"handscan_camera_frames_completed_total", "Frames completed since the session started.",
       &v1::CameraStatus::completed},
      {"handscan_camera_incomplete_frames_total",
       "Frames closed with stream packets missing since the session started.",
       &v1::CameraStatus::incomplete},
      {"handscan_camera_timeouts_total",
       "Frames whose missing packets did not come in time since the session started.",
       &v1::CameraStatus::timeouts},
      {"handscan_camera_packets_received_total",
       "Stream packets received since the session started.", &v1::CameraStatus::packets_received},
      {"handscan_camera_packets_missing_total",
       "Stream packets the closed frames lacked since the session started.",
       &v1::CameraStatus::packets_missing},
      {"handscan_camera_resend_requests_total",
       "Stream packets asked for again since the session started.",
       &v1::CameraStatus::resend_requests},
      {"handscan_camera_packets_resent_total",
       "Stream packets resent in answer since the session started.",
       &v1::CameraStatus::packets_resent},
      {"handscan_camera_underruns_total",
       "Frames the driver dropped for want of a free buffer since the session started.",
       &v1::CameraStatus::underruns},
      {"handscan_camera_late_frames_total",
       "Frames that arrived after their frame set left, since the session started.",
       &v1::CameraStatus::late},
      {"handscan_camera_dropped_frames_total",
       "Frames dropped because the queue to the assembler was full, since the session started.",
       &v1::CameraStatus::dropped},
      {"handscan_camera_reconnects_total", "Reconnections since the session started.",
       &v1::CameraStatus::reconnects},
      {"handscan_camera_missing_in_sets_total",
       "Frame sets that left without this camera's frame, since the session started.",
       &v1::CameraStatus::missing_in_sets},
      {"handscan_camera_malformed_frames_total",
       "Frames refused because their buffer was not width x height x pixel format, since the "
       "session started.",
       &v1::CameraStatus::malformed},
  };
  for (const Counter& k : kCounters) {
    e.family(k.name, "counter", k.help);
    for (const auto& c : s.cameras())
      e.sample(k.name, cameraLabels(c), (c.*k.get)());
  }
}

void sessionFamilies(Exposition& e, const v1::Status& s) {
  e.single("handscan_session_running", "gauge", "1 while a capture session runs.",
           bool01(s.session_running()));
  if (!s.has_session()) return;
  const v1::SessionInfo& i = s.session();
  e.single("handscan_session_triggers_total", "counter",
           "Triggers of the current (or last) session.", i.triggers());
  e.single("handscan_session_complete_sets_total", "counter",
           "Complete frame sets of the current (or last) session.", i.complete());
  e.single("handscan_session_partial_sets_total", "counter",
           "Partial frame sets (a camera's frame missing) of the current (or last) session.",
           i.partial());
  e.single("handscan_session_processed_sets_total", "counter",
           "Frame sets the live stages processed in the current (or last) session.", i.processed());
  e.single("handscan_session_skipped_sets_total", "counter",
           "Frame sets the live stages skipped (still recorded) in the current (or last) session.",
           i.skipped());
  e.single("handscan_session_recorded_sets_total", "counter",
           "Frame sets in the session store of the current (or last) session.", i.recorded());
  e.single("handscan_session_store_dropped_sets_total", "counter",
           "Frame sets the store did not record in the current (or last) session.",
           i.store_dropped());
}

void triggerFamilies(Exposition& e, const v1::Status& s) {
  e.single("handscan_trigger_rate_hertz", "gauge", "Trigger rate.", s.trigger_rate_hz());
  const v1::Lateness& l = s.trigger_lateness();
  // Quantiles make a summary (a gauge may not carry a quantile label); its _count is the pulses.
  e.family("handscan_trigger_lateness_seconds", "summary",
           "Lateness of trigger pulses behind their schedule (quantile 1 is the maximum).");
  e.sample("handscan_trigger_lateness_seconds", {{"quantile", "0.5"}}, l.p50_us() / 1e6);
  e.sample("handscan_trigger_lateness_seconds", {{"quantile", "0.99"}}, l.p99_us() / 1e6);
  e.sample("handscan_trigger_lateness_seconds", {{"quantile", "1"}}, l.max_us() / 1e6);
  e.sample("handscan_trigger_lateness_seconds_count", {}, l.count());
  e.single("handscan_trigger_lateness_pulses_total", "counter",
           "Trigger pulses the lateness quantiles are over.", l.count());
}

void pipelineFamilies(Exposition& e, const v1::Status& s) {
  e.single("handscan_assembler_pending_sets", "gauge",
           "Frame sets waiting for their frames or their deadline.", s.assembler_pending());
  e.single("handscan_graph_in_flight_sets", "gauge", "Frame sets in the live stages.",
           s.graph_in_flight());
  if (s.stages().empty()) return;
  e.family("handscan_stage_latency_seconds", "summary",
           "Trigger-to-result latency of a live stage over its window of sets.");
  for (const auto& st : s.stages()) {
    e.sample("handscan_stage_latency_seconds", {{"stage", st.stage()}, {"quantile", "0.5"}},
             st.p50_ms() / 1e3);
    e.sample("handscan_stage_latency_seconds", {{"stage", st.stage()}, {"quantile", "0.99"}},
             st.p99_ms() / 1e3);
    e.sample("handscan_stage_latency_seconds_count", {{"stage", st.stage()}}, st.count());
  }
  e.family("handscan_stage_window_sets", "gauge",
           "Frame sets in a stage's latency window (the last 256 processed).");
  for (const auto& st : s.stages())
    e.sample("handscan_stage_window_sets", {{"stage", st.stage()}}, st.count());
}

void storeFamilies(Exposition& e, const v1::Status& s) {
  const v1::StoreStatus& st = s.store();
  e.single("handscan_store_recording", "gauge", "1 while frames are recorded.",
           bool01(st.recording()));
  e.single("handscan_store_recorded_sets_total", "counter",
           "Frame sets recorded in the session store.", st.recorded());
  e.single("handscan_store_backlog_sets", "gauge", "Frame sets waiting for the disks.",
           st.backlog_sets());
  e.single("handscan_store_backlog_bytes", "gauge", "Bytes waiting for the disks.",
           st.backlog_mb() * 1e6);
  e.single("handscan_store_write_bytes_per_second", "gauge",
           "Bytes written per second since the session started.", st.mb_per_s() * 1e6);
  e.single("handscan_store_compression_ratio", "gauge",
           "Raw bytes over stored bytes (1 for raw frames).", st.compression());
  if (!st.roots().empty()) {
    e.family("handscan_store_free_bytes", "gauge", "Free space of a storage root.");
    for (const auto& r : st.roots())
      e.sample("handscan_store_free_bytes", {{"root", r.path()}}, r.free_gb() * 1e9);
  }
  e.single("handscan_store_failed", "gauge",
           "1 when a storage root failed (the reason is in the daemon's Status).",
           bool01(!st.failure().empty()));
}

void dropFamilies(Exposition& e, const v1::Status& s) {
  const v1::Drops& d = s.drops();
  e.family("handscan_drops_total", "counter", "Frames, frame sets and results lost, by cause.");
  e.sample("handscan_drops_total", {{"cause", "camera"}}, d.camera());
  e.sample("handscan_drops_total", {{"cause", "assembler"}}, d.assembler());
  e.sample("handscan_drops_total", {{"cause", "stage"}}, d.stage());
  e.sample("handscan_drops_total", {{"cause", "store"}}, d.store());
  e.sample("handscan_drops_total", {{"cause", "subscriber"}}, d.subscriber());
}

}  // namespace

std::string prometheusText(const v1::Status& s) {
  Exposition e;
  e.family("handscan_build_info", "gauge", "The daemon's version (always 1).");
  e.sample("handscan_build_info", {{"version", s.daemon_version()}}, 1.0);
  e.single("handscan_uptime_seconds", "gauge", "Seconds since the daemon started.", s.uptime_s());
  sessionFamilies(e, s);
  triggerFamilies(e, s);
  cameraFamilies(e, s);
  pipelineFamilies(e, s);
  storeFamilies(e, s);
  dropFamilies(e, s);
  e.single("handscan_subscribers", "gauge", "Clients subscribed to results.",
           static_cast<uint64_t>(s.subscribers()));
  e.single("handscan_control_held", "gauge", "1 when a client holds the rig's control.",
           bool01(!s.control_holder().empty()));
  return e.take();
}

MetricsPage::MetricsPage(const std::string& host, int port, std::function<v1::Status()> status)
    : status_(std::move(status)), server_(std::make_unique<httplib::Server>()) {
  // httplib gives each connection a thread while it reads: a few clients that connect and send
  // nothing (half-open, a port scan) must not hold the scrapes off. Eight threads, and a
  // connection that says nothing for a second is closed.
  server_->new_task_queue = [] { return new httplib::ThreadPool(8); };
  server_->set_read_timeout(1, 0);
  server_->set_write_timeout(2, 0);
  server_->set_keep_alive_timeout(1);
  server_->set_keep_alive_max_count(16);
  // httplib's default also sets SO_REUSEPORT, with which a second daemon binds the same port
  // without an error and takes half the scrapes. SO_REUSEADDR alone: a restart can rebind at
  // once, a port in use is an error.
  server_->set_socket_options([](socket_t sock) {
    const int yes = 1;
    setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
  });
  server_->Get("/metrics", [this](const httplib::Request&, httplib::Response& res) {
    try {
      res.set_content(prometheusText(status_()), kPrometheusContentType);
    } catch (const std::exception& ex) {
      res.status = 500;
      res.set_content(std::string("handscand: no status: ") + ex.what() + "\n", "text/plain");
    }
  });
  server_->Get("/", [](const httplib::Request&, httplib::Response& res) {
    res.set_content("handscand: Prometheus metrics at /metrics\n", "text/plain");
  });

  errno = 0;
  if (port == 0)
    port_ = server_->bind_to_any_port(host);
  else
    port_ = server_->bind_to_port(host, port) ? port : -1;
  if (port_ <= 0) {
    const int err = errno;
    throw std::runtime_error("service.metrics: cannot listen on " + host + ":" +
                             std::to_string(port) + ": " +
                             (err ? std::strerror(err) : "address not found or not bindable"));
  }
  thread_ = std::thread([this] {
    if (!server_->listen_after_bind())
      spdlog::error("service.metrics: the metrics page on port {} stopped serving", port_);
    served_ = true;
  });
}

MetricsPage::~MetricsPage() {
  // stop() only acts on a running server: wait for the thread to be in its accept loop, or the
  // listener would start after stop() and never end.
  while (thread_.joinable() && !served_ && !server_->is_running())
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  server_->stop();
  if (thread_.joinable()) thread_.join();
}

}  // namespace handscan::ops
