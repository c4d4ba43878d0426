// handscan — the offline tool. Subcommands: sim (simulated clips with ground truth), bench.
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <iostream>

#include "clients/handscan/bench_command.h"
#include "clients/handscan/process_command.h"
#include "clients/handscan/sim_command.h"
#ifdef HANDSCAN_HAVE_SIMRIG
#include "clients/handscan/simrig_command.h"
#endif

int main(int argc, char** argv) {
  CLI::App app{"handscan: offline tool for the handscan hand-measurement rig"};
  app.require_subcommand(1);
  handscan::cli::addSimCommand(app);
  handscan::cli::addBenchCommand(app);
  handscan::cli::addProcessCommand(app);
#ifdef HANDSCAN_HAVE_SIMRIG
  handscan::cli::addSimrigCommand(app);
#endif
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "handscan: %s\n", e.what());
    return 1;
  }
  return 0;
}
