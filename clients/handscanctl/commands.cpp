#include "clients/handscanctl/commands.h"

#include <grpc/support/log.h>

#include <cstdlib>

#include "cli/checks.h"
#include "clients/handscanctl/command_parts.h"
#include "clients/handscanctl/errors.h"
#include "clients/handscanctl/json.h"

#ifndef HANDSCANCTL_VERSION
#define HANDSCANCTL_VERSION "unknown"
#endif

namespace handscan::ctl {
namespace {

void addConnectionOptions(CLI::App* app, ConnectionOptions& o) {
  CLI::App* g = app->add_option_group("Connection");
  g->add_option("--target", o.target,
                "unix:PATH or HOST:PORT (TLS) of handscand (env HANDSCAN_TARGET; default " +
                    std::string(kDefaultTarget) + ")");
  g->add_option("--token-file", o.token_file,
                "File with the bearer token on its first line (env HANDSCAN_TOKEN_FILE)");
  g->add_option("--operator", o.operator_name,
                "Who holds control (default $USER@hostname; with a token, the token's name)")
      ->each([&o](const std::string&) { o.operator_given = true; });
  g->add_option("--ca", o.ca, "CA of the server's certificate (PEM; needed for HOST:PORT)");
  g->add_option("--cert", o.cert, "Client certificate (PEM), with --key");
  g->add_option("--key", o.key, "Client certificate's private key (PEM)");
  g->add_option("--server-name", o.server_name, "Name to check the server's certificate against");
  g->add_option("--timeout", o.timeout_s,
                "Deadline of each call (s; StopSession and Check: 60 at least)")
      ->check(cli::positive());
  g->add_flag("--json", o.json,
              "Machine-readable output: one JSON document (streams: one per line)");
}

}  // namespace

CLI::App* addLeaf(CLI::App* parent, Invocation& inv, const std::string& name,
                  const std::string& description, RunFn run) {
  CLI::App* leaf = parent->add_subcommand(name, description);
  addConnectionOptions(leaf, inv.connection);
  const std::string full = parent->get_parent() ? parent->get_name() + " " + name : name;
  leaf->callback([&inv, full, run = std::move(run)] {
    inv.command = full;
    inv.run = run;
  });
  return leaf;
}

void print(Io& io, const Connection& conn, const google::protobuf::Message& m,
           const std::string& human) {
  if (conn.options().json)
    io.out << toJson(m) << "\n";
  else
    io.out << human;
  io.out.flush();
}

void addCommands(CLI::App& app, Invocation& inv) {
  addConnectionOptions(&app, inv.connection);
  addStatusCommands(app, inv);
  addControlCommands(app, inv);
  addSessionCommands(app, inv);
  addWatchCommands(app, inv);
  addFetchCommands(app, inv);
  addCheckCommands(app, inv);
}

int execute(const Invocation& inv, Io& io) {
  const std::string command = inv.command.empty() ? "?" : inv.command;
  try {
    Connection conn(inv.connection);
    return inv.run(conn, io);
  } catch (const RpcError& e) {
    io.err << describeRpcError(command, e.status(), inv.connection);
    return exitCodeFor(e.status().error_code());
  } catch (const std::invalid_argument& e) {
    io.err << "handscanctl: " << command << ": " << e.what() << "\n";
    return cli::kExitUsage;
  } catch (const std::exception& e) {
    io.err << "handscanctl: " << command << ": " << e.what() << "\n";
    return cli::kExitFailed;
  }
}

int runCommandLine(int argc, const char* const* argv, Io& io) {
  // gRPC's own log lines (a failed TLS handshake) would only repeat the status we print;
  // GRPC_VERBOSITY brings them back.
  if (!std::getenv("GRPC_VERBOSITY")) gpr_set_log_function([](gpr_log_func_args*) {});
  CLI::App app{
      "handscanctl: the operator's client of handscand (status, control, sessions, live "
      "results, preflight check, rate test)"};
  app.set_version_flag("--version", "handscanctl " HANDSCANCTL_VERSION);
  app.require_subcommand(1);
  Invocation inv;
  addCommands(app, inv);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e, io.out, io.err);
    return code == 0 ? 0 : cli::kExitUsage;
  }
  if (!inv.run) {
    io.err << "handscanctl: expected a command; see handscanctl --help\n";
    return cli::kExitUsage;
  }
  return execute(inv, io);
}

}  // namespace handscan::ctl
