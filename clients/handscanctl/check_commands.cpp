// `check` (Control.Check, the preflight) and `ratetest` (a sweep of transient sessions).
#include <memory>

#include "cli/checks.h"
#include "clients/handscanctl/command_parts.h"
#include "clients/handscanctl/ratetest.h"
#include "clients/handscanctl/render.h"
#include "clients/handscanctl/requests.h"

namespace handscan::ctl {
namespace {

struct CheckArgs {
  double rate_hz = 0;
  uint32_t triggers = 0;
  bool raw = false;
  double duration_s = 0;
};

}  // namespace

void addCheckCommands(CLI::App& app, Invocation& inv) {
  auto a = std::make_shared<CheckArgs>();
  CLI::App* check = addLeaf(
      &app, inv, "check",
      "Preflight on the daemon's host: links, MTU, buffers, storage, clock, trigger self-test; "
      "exit 1 when it did not pass",
      [a](Connection& c, Io& io) {
        v1::CheckRequest req;
        req.set_rate_hz(a->rate_hz);
        req.set_triggers(a->triggers);
        req.set_record_frames(a->raw);
        req.set_duration_s(a->duration_s);
        const auto r = c.call(c.control(), &v1::Control::Stub::Check, req, c.longTimeout());
        print(io, c, r, renderCheck(r));
        return r.ok() ? 0 : cli::kExitFailed;
      });
  check->add_option("--rate", a->rate_hz, "The session's trigger rate (Hz; default 30)")
      ->check(cli::positive());
  check->add_option("--triggers", a->triggers, "Self-test pulses (default 5)")
      ->check(CLI::Range(1u, 10000u));
  check->add_flag("--raw", a->raw, "The session will record frames: check the storage for it");
  check
      ->add_option("--duration", a->duration_s,
                   "Planned length for the space check (s; default 60)")
      ->check(cli::positive());

  auto r = std::make_shared<RatetestOptions>();
  CLI::App* rt = addLeaf(
      &app, inv, "ratetest",
      "Sweep trigger rates with transient sessions; prints the highest zero-drop rate (exit 1 if "
      "none)",
      [r](Connection& c, Io& io) { return runRatetest(c, io, *r); });
  rt->add_option("--from", r->from_hz, "First rate (Hz)")->required()->check(cli::positive());
  rt->add_option("--to", r->to_hz, "Last rate (Hz)")->required()->check(cli::positive());
  rt->add_option("--step", r->step_hz, "Rate increment (Hz)")->required()->check(cli::positive());
  rt->add_option("--hold", r->hold_s, "Each rate's session length (s)")
      ->required()
      ->check(cli::positive());
  rt->add_option("--stages", r->stages,
                 "Live stages (comma-separated); given, a set they skip is a drop")
      ->delimiter(',');
  rt->add_option("--settle", r->settle_s, "Pause between rates (s)")
      ->capture_default_str()
      ->check(nonNegative());
  rt->add_flag("--all", r->all, "Go on after the first rate with drops");
}

}  // namespace handscan::ctl
