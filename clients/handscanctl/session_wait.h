// `session start --wait`: GetSession until the session ended, with a progress line on stderr
// (redrawn with \r on a terminal, else one line every 5 s).
#pragma once

#include "clients/handscanctl/connection.h"
#include "clients/handscanctl/io.h"

namespace handscan::ctl {

struct WaitOptions {
  double poll_s = 0.5;
  double line_every_s = 5;  // not on a terminal
};

// The session as it ended. Throws RpcError when a poll fails, std::runtime_error on Ctrl-C
// (the session keeps running on the daemon).
v1::SessionInfo waitForSession(Connection& conn, Io& io, const std::string& name,
                               const WaitOptions& options = {});

}  // namespace handscan::ctl
