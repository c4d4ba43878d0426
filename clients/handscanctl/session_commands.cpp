// `session start|stop|list|show`.
#include <memory>

#include "cli/checks.h"
#include "clients/handscanctl/command_parts.h"
#include "clients/handscanctl/render.h"
#include "clients/handscanctl/requests.h"
#include "clients/handscanctl/session_wait.h"
#include "core/printable.h"

namespace handscan::ctl {
namespace {

// A session that ended without every set taken and recorded whole: exit 1, and why on stderr.
int incompleteStatus(Io& io, const char* command, const v1::SessionInfo& s) {
  if (!s.incomplete()) return 0;
  io.err << "handscanctl: " << command << ": session " << printable(s.name(), 128)
         << " is incomplete:\n";
  for (const auto& l : s.losses())
    io.err << "  " << printable(l, 4096) << "\n";
  if (s.losses_size() == 0)
    io.err << "  " << s.store_dropped() << " frame sets dropped by the store\n";
  return cli::kExitFailed;
}

struct StartArgs : SessionStartArgs {
  bool wait = false;
};

int startSession(Connection& c, Io& io, const StartArgs& a) {
  const v1::StartSessionRequest req = startSessionRequest(a);
  v1::SessionInfo s = c.call(c.control(), &v1::Control::Stub::StartSession, req);
  if (!a.wait) {
    print(io, c, s, "started: " + progressLine(s) + "\n");
    return 0;
  }
  s = waitForSession(c, io, s.name().empty() ? req.name() : s.name());
  print(io, c, s, renderSession(s));
  if (s.state() != v1::SESSION_STATE_FINISHED) {
    io.err << "handscanctl: session start: session " << s.name() << " "
           << (s.state() == v1::SESSION_STATE_FAILED ? "failed" : "was interrupted")
           << (s.error().empty() ? "" : ": " + s.error()) << "\n";
    return cli::kExitFailed;
  }
  return incompleteStatus(io, "session start", s);
}

}  // namespace

void addSessionCommands(CLI::App& app, Invocation& inv) {
  CLI::App* session = app.add_subcommand("session", "Sessions: start, stop, list, show");
  session->require_subcommand(1);

  auto a = std::make_shared<StartArgs>();
  CLI::App* start = addLeaf(session, inv, "start", "Start a session (needs control)",
                            [a](Connection& c, Io& io) { return startSession(c, io, *a); });
  start->add_option("--name", a->name, "Session name (letters, digits, - _ .)")->required();
  CLI::Option* rate =
      start->add_option("--rate", a->rate_hz, "Trigger rate (Hz)")->check(cli::positive());
  start->add_flag("--manual", a->manual, "Triggers only by `handscanctl trigger`")->excludes(rate);
  CLI::Option* frames =
      start->add_option("--frames", a->frames, "Stop after N triggers")->check(cli::count());
  start->add_option("--duration", a->duration_s, "Stop after S seconds")
      ->check(cli::positive())
      ->excludes(frames);
  start->add_flag("--raw", a->raw, "Record every frame set's frames in the session store");
  start->add_option("--codec", a->codec, "Codec of recorded frames: raw or lz4")
      ->check(CLI::IsMember({"raw", "lz4"}));
  start->add_option("--stages", a->stages, "Live stages (comma-separated; default: the daemon's)")
      ->delimiter(',');
  start->add_option("--projector", a->projector, "Projector: off, always, strobed or every:N");
  start->add_option("--meta", a->meta, "Manifest metadata KEY=VALUE (repeatable)")
      ->allow_extra_args(false);
  start->add_option("--purpose", a->purpose, "Metadata: purpose");
  start->add_option("--subject", a->subject, "Metadata: subject");
  start->add_option("--notes", a->notes, "Metadata: notes");
  start->add_flag(
      "--wait", a->wait,
      "Wait until the session ended, showing progress on stderr; exit 1 if it failed or "
      "is incomplete");

  addLeaf(session, inv, "stop",
          "Stop the running session (waits for its last frame sets); exit 1 if it is incomplete",
          [](Connection& c, Io& io) {
            const auto s = c.call(c.control(), &v1::Control::Stub::StopSession,
                                  v1::StopSessionRequest{}, c.longTimeout());
            print(io, c, s, renderSession(s));
            return incompleteStatus(io, "session stop", s);
          });
  addLeaf(session, inv, "list", "The sessions the daemon knows, oldest first",
          [](Connection& c, Io& io) {
            const auto r =
                c.call(c.control(), &v1::Control::Stub::ListSessions, v1::ListSessionsRequest{});
            print(io, c, r, renderSessionList(r));
            return 0;
          });
  auto name = std::make_shared<std::string>();
  addLeaf(session, inv, "show", "One session (default: the running or last one)",
          [name](Connection& c, Io& io) {
            v1::GetSessionRequest req;
            req.set_name(*name);
            const auto s = c.call(c.control(), &v1::Control::Stub::GetSession, req);
            print(io, c, s, renderSession(s));
            return 0;
          })
      ->add_option("NAME", *name, "Session name");
}

}  // namespace handscan::ctl
