// handscan — the offline tool. Subcommands: sim (simulated clips with ground truth), process,
// analyze, calibrate, export, session, bench. Exit status: 0 done, 1 failed, 2 bad usage or input.
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <iostream>

#include "clients/handscan/analyze_command.h"
#include "clients/handscan/bench_command.h"
#include "clients/handscan/calibrate_command.h"
#include "clients/handscan/export_command.h"
#include "clients/handscan/process_command.h"
#include "clients/handscan/session_command.h"
#include "clients/handscan/sim_command.h"
#ifdef HANDSCAN_HAVE_SIMRIG
#include "clients/handscan/simrig_command.h"
#endif

int main(int argc, char** argv) {
  // Logs on stderr: stdout holds what a command prints (one JSON document with --json).
  spdlog::set_default_logger(spdlog::stderr_color_mt("handscan"));
  CLI::App app{"handscan: offline tool for the handscan hand-measurement rig"};
  app.require_subcommand(1);
  handscan::cli::addSimCommand(app);
  handscan::cli::addBenchCommand(app);
  handscan::cli::addProcessCommand(app);
  handscan::cli::addAnalyzeCommand(app);
  handscan::cli::addCalibrateCommand(app);
  handscan::cli::addExportCommand(app);
  handscan::cli::addSessionCommand(app);
#ifdef HANDSCAN_HAVE_SIMRIG
  handscan::cli::addSimrigCommand(app);
#endif
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // --help and --version are successes; every other parse error is bad usage.
    return app.exit(e) == 0 ? 0 : 2;
  } catch (const std::invalid_argument& e) {
    std::fprintf(stderr, "handscan: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "handscan: %s\n", e.what());
    return 1;
  }
  return 0;
}
