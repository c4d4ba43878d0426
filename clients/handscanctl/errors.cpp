#include "clients/handscanctl/errors.h"

#include "cli/checks.h"

namespace handscan::ctl {
namespace {

bool has(const std::string& text, const char* what) {
  return text.find(what) != std::string::npos;
}

std::string unavailableHint(const std::string& message, const ConnectionOptions& o) {
  const std::string h = "handscanctl: hint: ";
  if (has(message, "peer certificate") || has(message, "Peer name"))
    return h + "the daemon's certificate does not name the host of " + o.target +
           ": --server-name NAME (a name in its certificate)\n";
  if (has(message, "certificate verify failed") || has(message, "handshake") || has(message, "SSL"))
    return h + "TLS failed: did the CA in --ca " + o.ca + " sign the daemon's certificate?\n";
  std::string hint =
      h + "is handscand running and listening on " + o.target + "? (--target or HANDSCAN_TARGET)\n";
  if (o.target.rfind("unix:", 0) != 0 && o.cert.empty())
    hint += h +
            "a daemon that wants client certificates (service.tls.client_ca) closes the "
            "connection without --cert and --key\n";
  return hint;
}

}  // namespace

std::string statusCodeName(grpc::StatusCode code) {
  switch (code) {
    case grpc::StatusCode::OK:
      return "OK";
    case grpc::StatusCode::CANCELLED:
      return "CANCELLED";
    case grpc::StatusCode::UNKNOWN:
      return "UNKNOWN";
    case grpc::StatusCode::INVALID_ARGUMENT:
      return "INVALID_ARGUMENT";
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      return "DEADLINE_EXCEEDED";
    case grpc::StatusCode::NOT_FOUND:
      return "NOT_FOUND";
    case grpc::StatusCode::ALREADY_EXISTS:
      return "ALREADY_EXISTS";
    case grpc::StatusCode::PERMISSION_DENIED:
      return "PERMISSION_DENIED";
    case grpc::StatusCode::RESOURCE_EXHAUSTED:
      return "RESOURCE_EXHAUSTED";
    case grpc::StatusCode::FAILED_PRECONDITION:
      return "FAILED_PRECONDITION";
    case grpc::StatusCode::ABORTED:
      return "ABORTED";
    case grpc::StatusCode::OUT_OF_RANGE:
      return "OUT_OF_RANGE";
    case grpc::StatusCode::UNIMPLEMENTED:
      return "UNIMPLEMENTED";
    case grpc::StatusCode::INTERNAL:
      return "INTERNAL";
    case grpc::StatusCode::UNAVAILABLE:
      return "UNAVAILABLE";
    case grpc::StatusCode::DATA_LOSS:
      return "DATA_LOSS";
    case grpc::StatusCode::UNAUTHENTICATED:
      return "UNAUTHENTICATED";
    default:
      return "CODE_" + std::to_string(static_cast<int>(code));
  }
}

int exitCodeFor(grpc::StatusCode code) {
  if (code == grpc::StatusCode::OK) return 0;
  if (code == grpc::StatusCode::INVALID_ARGUMENT) return cli::kExitUsage;
  return cli::kExitFailed;
}

std::string describeRpcError(const std::string& command, const grpc::Status& status,
                             const ConnectionOptions& options) {
  std::string msg = "handscanctl: " + command + ": " + statusCodeName(status.error_code()) + ": " +
                    status.error_message() + "\n";
  switch (status.error_code()) {
    case grpc::StatusCode::UNAVAILABLE:
      msg += unavailableHint(status.error_message(), options);
      break;
    case grpc::StatusCode::UNAUTHENTICATED:
      msg += options.token_file.empty()
                 ? "handscanctl: hint: the daemon wants a bearer token: --token-file FILE (or "
                   "HANDSCAN_TOKEN_FILE)\n"
                 : "handscanctl: hint: the daemon refused the token in " + options.token_file +
                       " (--token-file)\n";
      break;
    case grpc::StatusCode::UNIMPLEMENTED:
      msg += "handscanctl: hint: the daemon at " + options.target +
             " does not have this call (older than handscanctl?)\n";
      break;
    default:
      break;
  }
  return msg;
}

}  // namespace handscan::ctl
