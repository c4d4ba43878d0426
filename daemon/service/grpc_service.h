// The gRPC server of handscand: handscan.v1 Control, Monitor and Results over a RigController,
// plus grpc.health.v1 and server reflection (both open to every caller: they say nothing of
// the rig). gRPC's callback API:
//
//   * Read-only unary calls answer on gRPC's thread. Control calls that change things run one
//     at a time on the service's control thread (starting and stopping a session take
//     seconds), which finishes their reactor.
//   * Each stream (WatchStatus, WatchResults) has its own writer thread with one write in
//     flight; a reader slower than the stream loses updates (WatchStatus: `skipped`) or the
//     oldest results of its bounded queue (WatchResults: `dropped`), never slowing capture.
//     At most service.max_streams at once: more get RESOURCE_EXHAUSTED.
//   * Authentication: with service.tokens, every handscan.v1 call needs `authorization: Bearer
//     TOKEN` (UNAUTHENTICATED without a known one); viewers may call Monitor and Results,
//     Control needs an operator (PERMISSION_DENIED). Without tokens (a Unix socket only, whose
//     mode and group are the gate) every caller is an operator named by its
//     `handscan-operator` metadata.
//   * Listening: unix:PATH (mode 0660, group service.socket_group; a stale socket file is
//     replaced, a live one is an error) or HOST:PORT, which needs TLS and tokens.
//
// Shutdown: streams end (CANCELLED), queued control calls finish, then the server stops.
#pragma once

#include <memory>
#include <string>

#include "daemon/daemon_config.h"
#include "daemon/service/rig_controller.h"
#include "daemon/service/tokens.h"

namespace handscan::service {

struct ListenAddress {
  bool unix_socket = false;
  std::string path;  // unix
  std::string host;  // tcp
  int port = 0;      // tcp; 0: any free port
  std::string grpc() const;
};
// Throws ConfigError naming `field` and the value.
ListenAddress parseListenAddress(const std::string& text, const std::string& field);

class GrpcServer {
 public:
  // Listens at once; throws ConfigError (bad address, TLS files, tokens file, a live socket).
  GrpcServer(RigController& rig, const ServiceConfig& config);
  ~GrpcServer();
  void shutdown();
  // Reads service.tokens again: from the next call on only its tokens are accepted (a renewed
  // token works, a removed one no longer does). Throws ConfigError naming the file and line when
  // it is bad, and the tokens in force stay. Returns what it did, for the log. \threadsafe
  std::string reloadTokens();
  // The tokens in force (null without service.tokens), for the web page's sign-in. \threadsafe
  std::shared_ptr<const TokenTable> tokens() const;
  // The bound address (with the port chosen for HOST:0).
  std::string address() const;
  int port() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace handscan::service
