// handscand — the capture daemon. Until the gRPC service lands, `--session NAME --frames N
// --rate HZ` runs one session headless and exits.
#include <signal.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <atomic>
#include <cstdio>
#include <thread>

#include "daemon/daemon_config.h"
#include "daemon/rig_factory.h"
#include "daemon/session.h"

namespace {
std::atomic<int> g_signal{0};
void onSignal(int sig) {
  g_signal = sig;
}
}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"handscand: the capture daemon of the handscan rig"};
  std::string config_path, data_dir, clip, session;
  uint64_t frames = 0;
  double rate = 0;
  bool raw = false;
  app.add_option("--config", config_path, "Configuration file (YAML)")->required();
  app.add_option("--data", data_dir, "Storage root (overrides storage.root)");
  app.add_option("--clip", clip, "Simulated rig: the clip its cameras serve (overrides sim.clip)");
  app.add_option("--session", session, "Run one session headless under this name, then exit");
  app.add_option("--frames", frames, "Triggers of the headless session (0: until SIGINT/SIGTERM)");
  app.add_option("--rate", rate, "Trigger rate of the headless session (Hz)");
  app.add_flag("--raw", raw, "Record raw frames (PNG per camera per frame set)");
  CLI11_PARSE(app, argc, argv);

  handscan::DaemonConfig config;
  std::unique_ptr<handscan::RigDevices> rig;
  try {
    config = handscan::loadDaemonConfig(config_path);
    if (!data_dir.empty()) config.storage_root = data_dir;
    if (!clip.empty()) config.sim_clip = clip;
    rig = handscan::buildRig(config);
  } catch (const handscan::ConfigError& e) {
    std::fprintf(stderr, "handscand: %s\n", e.what());
    return 2;
  }
  if (session.empty()) {
    std::fprintf(stderr,
                 "handscand: nothing to do: the gRPC service is not built yet; "
                 "run a headless session with --session NAME --frames N --rate HZ\n");
    return 2;
  }
  if (rate < 0 || (rate == 0 && frames > 0)) {
    std::fprintf(stderr, "handscand: --rate: must be > 0 for a headless session (got %g)\n", rate);
    return 2;
  }
  struct sigaction sa {};
  sa.sa_handler = onSignal;
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);

  handscan::Session s(config, rig.get());
  handscan::SessionSpec spec;
  spec.name = session;
  spec.frames = frames;
  spec.rate_hz = rate;
  spec.raw_frames = raw;
  try {
    s.start(spec);
  } catch (const handscan::SessionError& e) {
    std::fprintf(stderr, "handscand: %s\n", e.what());
    return 1;
  }
  while (!g_signal.load() && !s.waitTriggers(100)) {
  }
  if (g_signal.load()) spdlog::info("handscand: signal {}, stopping the session", g_signal.load());
  s.stop();
  const auto c = s.counts();
  std::printf("session %s: %s\n", session.c_str(), toString(s.state()));
  std::printf(
      "  %llu triggers: %llu complete, %llu partial, %llu dropped frame sets\n",
      static_cast<unsigned long long>(c.pulses), static_cast<unsigned long long>(c.complete),
      static_cast<unsigned long long>(c.partial), static_cast<unsigned long long>(c.dropped));
  std::printf("  written to %s\n", s.dir().c_str());
  return s.state() == handscan::SessionState::kFinished ? 0 : 1;
}
