// handscanctl's commands: the command line (CLI11), the connection it names, and the run of
// the command it selects. main() is runCommandLine; tests call it too.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <string>

#include "clients/handscanctl/connection.h"
#include "clients/handscanctl/io.h"

namespace handscan::ctl {

// What a parsed command line selected.
struct Invocation {
  ConnectionOptions connection = defaultConnectionOptions();
  std::string command;                       // "session start", for messages
  std::function<int(Connection&, Io&)> run;  // its exit code
};

// Every command, each with the connection options (also accepted before the command).
void addCommands(CLI::App& app, Invocation& inv);

// Connects and runs the selected command: 0 done, 1 failed (an RPC error, a check or rate test
// that did not pass), 2 bad usage or input (INVALID_ARGUMENT). Errors go to io.err as
// `handscanctl: <command>: <CODE>: <message>`.
int execute(const Invocation& inv, Io& io);

// Parses argv and executes it; CLI11's help, version and usage errors go to io.
int runCommandLine(int argc, const char* const* argv, Io& io);

}  // namespace handscan::ctl
