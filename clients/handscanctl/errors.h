// How a failed call reaches the operator: one line `handscanctl: <command>: <CODE>: <message>`
// on stderr (with a hint where the fix is on this side), and the exit code.
#pragma once

#include <grpcpp/grpcpp.h>

#include <string>

#include "clients/handscanctl/connection.h"

namespace handscan::ctl {

// UNAVAILABLE, INVALID_ARGUMENT, ... as in the gRPC documentation.
std::string statusCodeName(grpc::StatusCode code);

// 0 for OK, 2 (bad usage or input) for INVALID_ARGUMENT, 1 (failed) for every other code.
int exitCodeFor(grpc::StatusCode code);

// The message, newline-terminated, with a hint line for UNAVAILABLE (the target),
// UNAUTHENTICATED (the token) and UNIMPLEMENTED (an older daemon).
std::string describeRpcError(const std::string& command, const grpc::Status& status,
                             const ConnectionOptions& options);

}  // namespace handscan::ctl
