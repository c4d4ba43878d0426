// Where handscanctl connects: `unix:PATH` (a local socket, no TLS) or `HOST:PORT` (TCP, always
// TLS), with IPv6 literals in brackets ([::1]:50051).
#pragma once

#include <string>

namespace handscan::ctl {

struct Target {
  enum class Kind { kUnix, kTcp };
  Kind kind = Kind::kUnix;
  std::string text;  // as given
  std::string path;  // kUnix: the socket
  std::string host;  // kTcp: name or address, IPv6 without its brackets
  int port = 0;      // kTcp: 1..65535

  // What grpc::CreateCustomChannel takes.
  std::string grpcAddress() const;
};

// Throws std::invalid_argument naming the option and the value:
// "--target: expected unix:PATH or HOST:PORT (got 'x')".
Target parseTarget(const std::string& text);

}  // namespace handscan::ctl
