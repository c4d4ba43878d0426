// The connection to handscand: one channel for the three services, and every call's metadata
// (bearer token, operator name) and deadline.
#pragma once

#include <grpcpp/grpcpp.h>

#include <algorithm>
#include <chrono>
#include <memory>
#include <stdexcept>
#include <string>

#include "clients/handscanctl/target.h"
#include "handscan/v1/control.grpc.pb.h"
#include "handscan/v1/monitor.grpc.pb.h"
#include "handscan/v1/results.grpc.pb.h"

namespace handscan::ctl {

inline constexpr const char* kDefaultTarget = "unix:/run/handscan/handscand.sock";
// Unary calls that wait for the rig (StopSession drains the last sets, Check pulses the
// cameras) get at least this long.
inline constexpr double kLongCallS = 60;

// What every command takes on its command line.
struct ConnectionOptions {
  std::string target = kDefaultTarget;  // env HANDSCAN_TARGET
  std::string token_file;               // env HANDSCAN_TOKEN_FILE
  std::string operator_name;            // $USER@hostname
  bool operator_given = false;          // --operator on the command line
  std::string ca, cert, key;            // PEM files, TCP targets only
  std::string server_name;              // checked against the server's certificate
  double timeout_s = 10;                // deadline of a unary call
  bool json = false;
};

// The defaults, with the environment's overrides.
ConnectionOptions defaultConnectionOptions();

// The bearer token on FILE's first line; throws std::invalid_argument naming the file (never
// the token).
std::string readTokenFile(const std::string& file);

// A failed call: its status, for the message and the exit code.
class RpcError : public std::runtime_error {
 public:
  explicit RpcError(grpc::Status status)
      : std::runtime_error(status.error_message()), status_(std::move(status)) {}
  const grpc::Status& status() const { return status_; }

 private:
  grpc::Status status_;
};

// \context One thread (the command's); the stubs are thread-safe, the options immutable.
class Connection {
 public:
  // Checks the options (target, TLS files, token, operator) and makes the channel; nothing is
  // sent yet. Throws std::invalid_argument naming the option and the value.
  explicit Connection(const ConnectionOptions& options);

  const ConnectionOptions& options() const { return options_; }
  const Target& target() const { return target_; }
  double timeout() const { return options_.timeout_s; }
  double longTimeout() const { return std::max(options_.timeout_s, kLongCallS); }

  // Metadata and, when timeout_s > 0, the deadline.
  void prepare(grpc::ClientContext& ctx, double timeout_s) const;

  v1::Control::Stub& control() { return *control_; }
  v1::Monitor::Stub& monitor() { return *monitor_; }
  v1::Results::Stub& results() { return *results_; }

  // One unary call with the default deadline (or timeout_s); throws RpcError when it fails.
  template <class Stub, class Req, class Rep>
  Rep call(Stub& stub, grpc::Status (Stub::*method)(grpc::ClientContext*, const Req&, Rep*),
           const Req& req, double timeout_s = 0) {
    grpc::ClientContext ctx;
    prepare(ctx, timeout_s > 0 ? timeout_s : options_.timeout_s);
    Rep rep;
    grpc::Status s = (stub.*method)(&ctx, req, &rep);
    if (!s.ok()) throw RpcError(std::move(s));
    return rep;
  }

 private:
  ConnectionOptions options_;
  Target target_;
  std::string token_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::Control::Stub> control_;
  std::unique_ptr<v1::Monitor::Stub> monitor_;
  std::unique_ptr<v1::Results::Stub> results_;
};

}  // namespace handscan::ctl
