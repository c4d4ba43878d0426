// handscand — the capture daemon. Serves the rig over gRPC (daemon/service/grpc_service.h) until
// SIGINT/SIGTERM; `--session NAME --frames N --rate HZ` instead runs one session headless and
// exits.
#include <signal.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>
#include <sys/stat.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <atomic>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/core/utils/logger.hpp>
#include <thread>

#include "cli/checks.h"
#include "daemon/daemon_config.h"
#include "daemon/ops/metrics_page.h"
#include "daemon/ops/systemd_notify.h"
#include "daemon/rig_factory.h"
#include "daemon/service/grpc_service.h"
#include "daemon/service/rig_controller.h"
#include "daemon/session.h"
#include "daemon/web/web_page.h"
#include "store/catalogue.h"
#include "store/manifest.h"
#include "store/reader.h"

namespace {
std::atomic<int> g_signal{0};
std::atomic<bool> g_hup{false};
void onSignal(int sig) {
  g_signal = sig;
}
// SIGHUP: reload what can be reloaded (the tokens), never stop (systemd's ExecReload sends it).
void onHangup(int) {
  g_hup = true;
}

// The tokens file's change time, to reload it when it is renewed; 0 when absent.
int64_t changedNs(const std::filesystem::path& p) {
  struct stat st {};
  if (p.empty() || ::stat(p.c_str(), &st) != 0) return 0;
  return static_cast<int64_t>(st.st_ctim.tv_sec) * 1000000000 + st.st_ctim.tv_nsec +
         static_cast<int64_t>(st.st_mtim.tv_sec) * 1000000000 + st.st_mtim.tv_nsec;
}

// service.web as the web page's options; throws ConfigError for an address that is not HOST:PORT.
handscan::web::WebOptions webOptions(const handscan::ServiceConfig& service) {
  const auto a = handscan::service::parseListenAddress(service.web, "service.web");
  if (a.unix_socket) throw handscan::ConfigError("service.web: expected HOST:PORT (got unix:)");
  handscan::web::WebOptions o;
  o.host = a.host;
  o.port = a.port;
  o.tls_cert = service.tls_cert;
  o.tls_key = service.tls_key;
  o.tokens = service.tokens;
  return o;
}

// Serves the rig until a signal: the gRPC service, the web and metrics pages, systemd's
// notifications.
int serve(handscan::DaemonConfig config, std::unique_ptr<handscan::RigDevices> devices) {
  using namespace handscan;
  ops::SystemdNotifier notify;
  const size_t cameras = devices->cameras.size();
  service::RigController rig(config, std::move(devices));
  std::unique_ptr<service::GrpcServer> server;
  std::unique_ptr<ops::MetricsPage> metrics;
  std::unique_ptr<web::WebPage> page;
  try {
    server = std::make_unique<service::GrpcServer>(rig, config.service);
    if (!config.service.metrics.empty()) {
      const auto a = service::parseListenAddress(config.service.metrics, "service.metrics");
      if (a.unix_socket) throw ConfigError("service.metrics: expected HOST:PORT (got unix:)");
      metrics = std::make_unique<ops::MetricsPage>(a.host, a.port, [&rig] { return rig.status(); });
      spdlog::info("metrics on http://{}:{}/metrics", a.host, metrics->port());
    }
    if (!config.service.web.empty()) {
      page = std::make_unique<web::WebPage>(rig, webOptions(config.service),
                                            [&server] { return server->tokens(); });
      spdlog::info("web page on {}", page->url());
    }
  } catch (const ConfigError& e) {
    std::fprintf(stderr, "handscand: %s\n", e.what());
    return cli::kExitUsage;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "handscand: %s\n", e.what());
    return cli::kExitFailed;
  }
  ops::WatchdogFeeder watchdog(&notify, [&rig] { return rig.healthy(); });
  const std::string where = server->address();
  notify.ready(fmt::format("serving {} cameras on {}", cameras, where));
  spdlog::info("handscand: serving {} cameras on {} (SIGTERM stops)", cameras, where);
  const bool tty = ::isatty(STDERR_FILENO);
  int64_t next_status = monotonicNowNs();
  int64_t tokens_changed = changedNs(config.service.tokens);
  int64_t next_tokens_check = monotonicNowNs();
  while (!g_signal.load()) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    // A renewed or revoked token counts within 2 s of the file's change, or at once on SIGHUP.
    const bool hup = g_hup.exchange(false);
    if (hup || (!config.service.tokens.empty() && monotonicNowNs() >= next_tokens_check)) {
      next_tokens_check = monotonicNowNs() + 2'000'000'000;
      const int64_t changed = changedNs(config.service.tokens);
      if (hup || changed != tokens_changed) {
        tokens_changed = changed;
        try {
          spdlog::info("handscand: {}{}", hup ? "SIGHUP: " : "", server->reloadTokens());
        } catch (const std::exception& e) {
          spdlog::error("handscand: {}", e.what());
        }
      }
    }
    if (monotonicNowNs() < next_status) continue;
    next_status = monotonicNowNs() + 5'000'000'000;
    if (!rig.sessionRunning()) continue;
    const auto st = rig.status();
    const auto& s = st.session();
    const std::string line = fmt::format(
        "session {}: {:.0f} s, {} triggers, {} complete, {} partial, {} processed, {} recorded, "
        "{} dropped by the store",
        s.name(), s.duration_s(), s.triggers(), s.complete(), s.partial(), s.processed(),
        s.recorded(), s.store_dropped());
    notify.status(line);
    if (!tty) spdlog::info("{}", line);
  }
  spdlog::info("handscand: signal {}: stopping", g_signal.load());
  notify.stopping();
  page.reset();        // the page's event streams end
  server->shutdown();  // streams end, queued control calls finish
  rig.shutdown();      // a running session stops; what it recorded is kept
  return 0;
}
}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"handscand: the capture daemon of the handscan rig"};
  std::string config_path, data_dir, clip, session;
  uint64_t frames = 0;
  double rate = 0;
  bool raw = false;
  std::string codec, listen, metrics, web;
  app.add_option("--config", config_path, "Configuration file (YAML)")->required();
  app.add_option("--listen", listen,
                 "Where the gRPC service listens: unix:PATH or HOST:PORT (overrides "
                 "service.listen)");
  app.add_option("--metrics", metrics,
                 "Prometheus metrics page on HOST:PORT (overrides service.metrics)");
  app.add_option("--web", web,
                 "The rig's web page on HOST:PORT (overrides service.web; docs/web.md)");
  app.add_option("--data", data_dir, "Storage root (overrides storage.root)");
  app.add_option("--clip", clip, "Simulated rig: the clip its cameras serve (overrides sim.clip)");
  app.add_option("--session", session, "Run one session headless under this name, then exit");
  app.add_option("--frames", frames, "Triggers of the headless session (0: until SIGINT/SIGTERM)")
      ->check(handscan::cli::count());
  app.add_option("--rate", rate, "Trigger rate of the headless session (Hz)")
      ->check(handscan::cli::positive());
  app.add_flag("--raw", raw, "Record every frame set's frames in the session store");
  app.add_option("--codec", codec, "Codec of recorded frames: raw or lz4 (overrides store.codec)")
      ->check(CLI::IsMember({"raw", "lz4"}));
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return handscan::cli::exitCode(app, e);
  }
  struct sigaction hup {};
  hup.sa_handler = onHangup;
  sigaction(SIGHUP, &hup, nullptr);
  // `--session ""` is a mistake, not a request for the service.
  const bool headless = app.count("--session") > 0;
  if (headless) {
    if (const std::string why = handscan::sessionNameProblem(session); !why.empty()) {
      std::fprintf(stderr, "handscand: --session: %s\n", why.c_str());
      return handscan::cli::kExitUsage;
    }
  }
  // Logs on stderr; stdout holds the session's summary only. Our messages name the file and
  // the field; OpenCV's own log lines would only repeat them first.
  spdlog::set_default_logger(spdlog::stderr_color_mt("handscand"));
  cv::utils::logging::setLogLevel(cv::utils::logging::LOG_LEVEL_SILENT);

  handscan::DaemonConfig config;
  std::unique_ptr<handscan::RigDevices> rig;
  try {
    config = handscan::loadDaemonConfig(config_path);
    if (!data_dir.empty()) config.storage_root = std::filesystem::absolute(data_dir);
    if (!clip.empty()) config.sim_clip = clip;
    if (!listen.empty()) config.service.listen = listen;
    if (!metrics.empty()) config.service.metrics = metrics;
    if (!web.empty()) config.service.web = web;
    handscan::service::parseListenAddress(config.service.listen,
                                          listen.empty() ? "service.listen" : "--listen");
    if (!config.service.web.empty()) handscan::web::checkWebAddress(webOptions(config.service));
    rig = handscan::buildRig(config);
  } catch (const handscan::ConfigError& e) {
    std::fprintf(stderr, "handscand: %s\n", e.what());
    return handscan::cli::kExitUsage;
  }
  // Sessions a previous daemon left unfinished (killed, power lost): marked interrupted, their
  // commit logs completed from the segments. A session still being recorded is left alone.
  for (const auto& u : handscan::store::repairUnfinished(config.storage_root)) {
    if (!u.error.empty()) {
      spdlog::warn("handscand: {}: not repaired: {}", u.session.string(), u.error);
      continue;
    }
    spdlog::warn(
        "handscand: session {} was left {}: marked interrupted; {} sets recorded, {} recovered "
        "from the segments, {} incomplete left out, {} bad records",
        u.session.filename().string(), u.state, u.report.committed, u.report.recovered,
        u.report.incomplete, u.report.bad_records);
  }
  struct sigaction sa {};
  sa.sa_handler = onSignal;
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
  if (!headless) return serve(std::move(config), std::move(rig));
  if (rate <= 0) {
    std::fprintf(stderr, "handscand: --rate: a headless session needs its trigger rate (Hz > 0)\n");
    return handscan::cli::kExitUsage;
  }
  handscan::Session s(config, rig.get());
  handscan::SessionSpec spec;
  spec.name = session;
  spec.frames = frames;
  spec.rate_hz = rate;
  spec.raw_frames = raw;
  if (!codec.empty()) {
    handscan::store::Codec c;
    handscan::store::parseCodec(codec, &c);
    spec.codec = c;
  }
  try {
    s.start(spec);
  } catch (const handscan::SessionError& e) {
    std::fprintf(stderr, "handscand: %s\n", e.what());
    return handscan::cli::kExitFailed;
  }
  // A status line every 5 s on a log, redrawn twice a second on a terminal.
  const bool tty = ::isatty(STDERR_FILENO);
  const int64_t every_ns = tty ? 500000000 : 5000000000;
  int64_t next_status = handscan::monotonicNowNs() + every_ns;
  const int64_t started = handscan::monotonicNowNs();
  while (!g_signal.load() && !s.waitTriggers(100)) {
    if (g_hup.exchange(false))
      spdlog::info("handscand: SIGHUP: a headless session has nothing to reload; it goes on");
    if (handscan::monotonicNowNs() < next_status) continue;
    next_status += every_ns;
    const auto k = s.counts();
    std::string store;
    if (const auto* st = s.store()) {
      const auto t = st->stats();
      store = fmt::format(", {} recorded, {} dropped, store backlog {} sets ({:.0f} MB)",
                          t.recorded, t.dropped(), t.queued_sets, t.held_bytes / 1e6);
    }
    std::fprintf(stderr,
                 "%ssession %s: %.0f s, %llu triggers, %llu complete, %llu partial, %llu "
                 "processed%s%s",
                 tty ? "\r" : "", session.c_str(), (handscan::monotonicNowNs() - started) / 1e9,
                 static_cast<unsigned long long>(k.pulses),
                 static_cast<unsigned long long>(k.complete),
                 static_cast<unsigned long long>(k.partial),
                 static_cast<unsigned long long>(k.processed()), store.c_str(), tty ? "   " : "\n");
  }
  if (tty) std::fprintf(stderr, "\n");
  if (g_signal.load()) spdlog::info("handscand: signal {}, stopping the session", g_signal.load());
  s.stop();
  const auto c = s.counts();
  auto u = [](uint64_t v) { return static_cast<unsigned long long>(v); };
  std::printf("session %s: %s%s%s\n", session.c_str(), toString(s.state()),
              s.error().empty() ? "" : ": ", s.error().c_str());
  std::printf("  %llu triggers: %llu complete, %llu partial frame sets\n", u(c.pulses),
              u(c.complete), u(c.partial));
  std::printf("  processed by the live stages: %llu (%llu skipped while they were busy)\n",
              u(c.processed()), u(c.skipped));
  if (c.missed > 0)
    std::printf("  trigger deadlines missed: %llu (skipped, not fired late)\n", u(c.missed));
  if (const auto* t = s.scheduler(); t && t->standbyFired() > 0)
    std::printf("  pulses the standby fired while the trigger thread was held: %llu\n",
                u(t->standbyFired()));
  if (const auto* st = s.store()) {
    const auto k = st->stats();
    std::printf(
        "  frames recorded: %llu of %llu sets; dropped %llu (store_backlog %llu, storage_failed "
        "%llu, write_failed %llu); %.1f MB at %.0f MB/s, %s%s\n",
        u(k.recorded), u(c.pulses), u(k.dropped()), u(k.dropped_backlog), u(k.dropped_failed),
        u(k.dropped_write), k.disk_bytes / 1e6, k.seconds > 0 ? k.disk_bytes / 1e6 / k.seconds : 0,
        handscan::store::toString(st->layout().codec),
        k.payload_bytes
            ? (" " +
               std::to_string(static_cast<double>(k.raw_bytes) / k.payload_bytes).substr(0, 4) +
               "x")
                  .c_str()
            : "");
  } else {
    std::printf("  frames not recorded (--raw records them)\n");
  }
  // Every set not taken or not recorded whole says so, with its cause, and fails the run.
  const auto losses = s.losses();
  if (!losses.empty()) {
    std::printf(
        "  THE RECORDING IS INCOMPLETE (framesets.csv and manifest.json say which "
        "sets):\n");
    for (const auto& l : losses)
      std::printf("    %s\n", l.why.c_str());
  }
  std::printf("  written to %s\n", s.dir().c_str());
  return s.state() == handscan::SessionState::kFinished && losses.empty()
             ? 0
             : handscan::cli::kExitFailed;
}
