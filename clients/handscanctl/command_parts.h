// Inside handscan_ctl: each *_commands.cpp adds its commands to the command line.
#pragma once

#include <google/protobuf/message.h>

#include <CLI/CLI.hpp>
#include <string>

#include "clients/handscanctl/commands.h"

namespace handscan::ctl {

using RunFn = std::function<int(Connection&, Io&)>;

// A command the user runs (`status`, `session start`): the connection options in its help, and
// `run` selected when it is parsed.
CLI::App* addLeaf(CLI::App* parent, Invocation& inv, const std::string& name,
                  const std::string& description, RunFn run);

// The result: the message as one JSON line with --json, else the human text.
void print(Io& io, const Connection& conn, const google::protobuf::Message& m,
           const std::string& human);

void addStatusCommands(CLI::App& app, Invocation& inv);
void addControlCommands(CLI::App& app, Invocation& inv);
void addSessionCommands(CLI::App& app, Invocation& inv);
void addWatchCommands(CLI::App& app, Invocation& inv);
void addFetchCommands(CLI::App& app, Invocation& inv);
void addCheckCommands(CLI::App& app, Invocation& inv);

}  // namespace handscan::ctl
