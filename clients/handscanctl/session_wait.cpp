#include "clients/handscanctl/session_wait.h"

#include <chrono>
#include <stdexcept>

#include "clients/handscanctl/format.h"
#include "clients/handscanctl/interrupt.h"
#include "clients/handscanctl/render.h"

namespace handscan::ctl {

v1::SessionInfo waitForSession(Connection& conn, Io& io, const std::string& name,
                               const WaitOptions& o) {
  InterruptGuard guard;
  v1::GetSessionRequest req;
  req.set_name(name);
  auto last_line = std::chrono::steady_clock::now() - std::chrono::hours(1);
  size_t drawn = 0;  // characters of the progress line on a terminal
  for (;;) {
    const v1::SessionInfo s = conn.call(conn.control(), &v1::Control::Stub::GetSession, req);
    const bool ended = sessionEnded(s.state());
    const std::string p = progressLine(s);
    if (io.err_tty) {
      io.err << "\r" << p << std::string(drawn > p.size() ? drawn - p.size() : 0, ' ');
      drawn = p.size();
      if (ended) io.err << "\n";
      io.err.flush();
    } else if (ended || std::chrono::steady_clock::now() - last_line >=
                            std::chrono::duration<double>(o.line_every_s)) {
      io.err << p << "\n" << std::flush;
      last_line = std::chrono::steady_clock::now();
    }
    if (ended) return s;
    if (!sleepUnlessInterrupted(o.poll_s)) {
      if (io.err_tty) io.err << "\n";
      throw std::runtime_error("interrupted; session " + s.name() +
                               " goes on (handscanctl session stop ends it)");
    }
  }
}

}  // namespace handscan::ctl
