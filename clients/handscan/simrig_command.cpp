// `handscan simrig`: fake GigE Vision cameras on loopback, serving a clip, triggered by wire.
// With --json, stdout holds two JSON lines: one when the cameras are up, one with the counters
// when it stops.
#include "clients/handscan/simrig_command.h"

#include <signal.h>

#include <atomic>
#include <cstdio>
#include <memory>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>

#include "simulator/gige/fake_gige_host.h"

namespace handscan::cli {
namespace {
using nlohmann::json;

std::atomic<bool> g_quit{false};
void onSignal(int) {
  g_quit = true;
}

struct SimrigArgs {
  sim::FakeGigeOptions host;
  bool json = false;
};

void runSimrig(const SimrigArgs& a) {
  const sim::FakeGigeOptions& o = a.host;
  // Removed again when simrig ends (SIGINT, SIGTERM); a killed simrig leaves them.
  const sim::LoopbackAddresses lo(sim::loopbackAddresses(o.base_address, o.cameras));
  if (const auto& missing = lo.missing(); !missing.empty()) {
    // Thrown, not exited: the addresses this run did add come off again (exit status 2).
    std::string how;
    for (const auto& m : missing)
      how += "\n  sudo " + m;
    throw std::invalid_argument("simrig: " + std::to_string(missing.size()) +
                                " camera addresses are not on an interface and cannot be added "
                                "without root. Run as root:" +
                                how);
  }
  sim::FakeGigeHost host(o);
  struct sigaction sa {};
  sa.sa_handler = onSignal;
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
  const auto& addresses = host.addresses();
  if (a.json) {
    json cams = json::array();
    for (size_t i = 0; i < addresses.size(); ++i)
      cams.push_back({{"address", addresses[i]}, {"serial", host.serials()[i]}});
    const json ready = {
        {"event", "ready"},        {"cameras", cams},      {"trigger_socket", o.socket_path},
        {"clip", o.clip.string()}, {"poll_hz", o.poll_hz}, {"realtime", host.realtime()}};
    std::printf("%s\n", ready.dump().c_str());
  } else {
    std::printf(
        "simrig: %d fake GigE cameras %s..%s (serials %s..%s), trigger wire %s, clip %s, %s\n",
        o.cameras, addresses.front().c_str(), addresses.back().c_str(),
        host.serials().front().c_str(), host.serials().back().c_str(), o.socket_path.c_str(),
        o.clip.c_str(), host.realtime() ? "SCHED_FIFO" : "SCHED_OTHER");
    std::printf("simrig: ready\n");
  }
  std::fflush(stdout);
  host.run(g_quit);
  if (a.json) {
    // Late and dropped are camera-pulses: summed over the cameras.
    const json stopped = {{"event", "stopped"},
                          {"pulses", host.pulses()},
                          {"camera_pulses_late", host.latePulses()},
                          {"camera_pulses_dropped", host.droppedPulses()}};
    std::printf("%s\n", stopped.dump().c_str());
    return;
  }
  std::printf(
      "simrig: stopped after %llu pulses; camera-pulses answered late %llu, dropped (camera "
      "overrun) %llu\n",
      static_cast<unsigned long long>(host.pulses()),
      static_cast<unsigned long long>(host.latePulses()),
      static_cast<unsigned long long>(host.droppedPulses()));
}

}  // namespace

void addSimrigCommand(CLI::App& app) {
  auto a = std::make_shared<SimrigArgs>();
  sim::FakeGigeOptions* o = &a->host;
  CLI::App* cmd = app.add_subcommand(
      "simrig", "Host fake GigE Vision cameras on loopback addresses, serving a clip's frames");
  cmd->add_option("--clip", o->clip, "Clip folder (handscan sim generate)")
      ->required()
      ->check(CLI::ExistingDirectory);
  cmd->add_option("--cameras", o->cameras, "Number of cameras (the clip's first N)")
      ->capture_default_str()
      ->check(CLI::Range(1, 200));
  cmd->add_option("--base-address", o->base_address,
                  "Address of the first camera; the others follow")
      ->capture_default_str();
  cmd->add_option("--socket", o->socket_path, "Trigger wire: Unix datagram socket to listen on")
      ->capture_default_str();
  cmd->add_option("--poses", o->poses, "Poses of the clip held in memory")->capture_default_str();
  cmd->add_option("--poll-hz", o->poll_hz,
                  "How often each fake camera looks for a trigger: above the trigger rate, and "
                  "low enough not to spin (each slot's last ms is a busy wait)")
      ->capture_default_str()
      ->check(CLI::Range(1.0, 2000.0));
  cmd->add_flag("!--no-realtime", o->realtime,
                "Leave the camera threads at normal priority (default: SCHED_FIFO when permitted)");
  cmd->add_flag("--json", a->json,
                "Print one JSON line on stdout when the cameras are up and one with the counters "
                "when stopped (SIGINT, SIGTERM); logs on stderr");
  cmd->callback([a] { runSimrig(*a); });
}

}  // namespace handscan::cli
