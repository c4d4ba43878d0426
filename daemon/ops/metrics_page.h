// The daemon's Status (handscan.v1.Monitor) as a Prometheus page: text exposition format
// 0.0.4, served over plain HTTP at GET /metrics when `service.metrics` is set (HOST:PORT).
//
// Names and units follow Prometheus practice: every family starts with `handscan_`, units are
// base units in the name (`_seconds`, `_bytes`, `_hertz`, `_ratio`), counters end in `_total`.
// What the families are:
//
//   handscan_build_info{version}                   gauge 1
//   handscan_uptime_seconds                        gauge
//   handscan_session_running                       gauge 0/1
//   handscan_session_{triggers,complete_sets,partial_sets,processed_sets,skipped_sets,
//                     recorded_sets,store_dropped_sets}_total   counters of the current (or
//                                                  last) session; absent before the first one
//   handscan_trigger_rate_hertz                    gauge
//   handscan_trigger_lateness_seconds{quantile}    summary, quantile 0.5, 0.99 and 1 (the max);
//                                                  _count: the pulses they are over
//   handscan_trigger_lateness_pulses_total         counter: pulses the quantiles are over
//   handscan_camera_state{camera,role,state}       gauge 0/1, one series per state
//   handscan_camera_fps{camera,role}               gauge, completed frames/s, last second
//   handscan_camera_<status>_total{camera,role}    counters since the session started:
//                                                  frames_completed, incomplete_frames,
//                                                  timeouts, underruns, late_frames,
//                                                  dropped_frames, reconnects, missing_in_sets,
//                                                  malformed_frames, packets_received,
//                                                  packets_missing, resend_requests,
//                                                  packets_resent
//   handscan_assembler_pending_sets, handscan_graph_in_flight_sets   gauges
//   handscan_stage_latency_seconds{stage,quantile} summary, quantile 0.5 and 0.99 over the
//                                                  stage's window (the last 256 sets; _count)
//   handscan_stage_window_sets{stage}              gauge: sets in that window
//   handscan_store_recording                       gauge 0/1
//   handscan_store_recorded_sets_total             counter
//   handscan_store_backlog_sets, handscan_store_backlog_bytes       gauges
//   handscan_store_write_bytes_per_second          gauge, since the session started
//   handscan_store_compression_ratio               gauge, raw / stored bytes
//   handscan_store_free_bytes{root}                gauge, per storage root
//   handscan_store_failed                          gauge 0/1 (the reason is in the Status)
//   handscan_drops_total{cause}                    counter, cause camera, assembler, stage,
//                                                  store, subscriber
//   handscan_subscribers, handscan_control_held    gauges
//
// The Status's MB and GB are decimal (1e6, 1e9 bytes), its _ms and _us are converted to
// seconds. Label values are escaped (backslash, double quote, newline).
#pragma once

#include <atomic>
#include <functional>
#include <memory>
#include <string>
#include <thread>

#include "handscan/v1/monitor.pb.h"

namespace httplib {
class Server;
}

namespace handscan::ops {

// \context This function is \threadsafe (a pure function of its argument).
std::string prometheusText(const handscan::v1::Status& status);

// The Content-Type of prometheusText's output.
inline constexpr const char* kPrometheusContentType = "text/plain; version=0.0.4; charset=utf-8";

// Serves GET /metrics (prometheusText of `status()`) and GET / (a one-line hint) on HOST:PORT
// from its own threads, from construction to destruction.
//
// \context Construct and destroy from one thread. `status` is called on the server's threads,
// once per scrape, possibly from two scrapes at once: it must be thread-safe. port() is
// \threadsafe.
class MetricsPage {
 public:
  // `port` 0 binds an ephemeral port (see port()). Throws std::runtime_error
  // "service.metrics: cannot listen on HOST:PORT: reason" when the address cannot be bound.
  MetricsPage(const std::string& host, int port, std::function<handscan::v1::Status()> status);
  ~MetricsPage();
  MetricsPage(const MetricsPage&) = delete;
  MetricsPage& operator=(const MetricsPage&) = delete;

  // The port listened on (the ephemeral one when constructed with 0).
  int port() const { return port_; }

 private:
  std::function<handscan::v1::Status()> status_;
  std::unique_ptr<httplib::Server> server_;
  int port_ = 0;
  std::atomic<bool> served_{false};  // the listener returned
  std::thread thread_;
};

}  // namespace handscan::ops
