// `control take|release`, `trigger`, `rate set`, `settings set`: the calls that change the
// rig and need control.
#include <memory>

#include "cli/checks.h"
#include "clients/handscanctl/command_parts.h"
#include "clients/handscanctl/format.h"
#include "clients/handscanctl/render.h"
#include "clients/handscanctl/requests.h"

namespace handscan::ctl {

void addControlCommands(CLI::App& app, Invocation& inv) {
  CLI::App* control = app.add_subcommand("control", "Who holds control of the rig");
  control->require_subcommand(1);
  auto force = std::make_shared<bool>(false);
  addLeaf(control, inv, "take", "Take control (--force: from another operator, logged)",
          [force](Connection& c, Io& io) {
            v1::TakeControlRequest req;
            req.set_force(*force);
            const auto h = c.call(c.control(), &v1::Control::Stub::TakeControl, req);
            print(io, c, h, renderControl(h));
            return 0;
          })
      ->add_flag("--force", *force, "Take it from the operator who holds it");
  addLeaf(control, inv, "release", "Give control back", [](Connection& c, Io& io) {
    const auto h =
        c.call(c.control(), &v1::Control::Stub::ReleaseControl, v1::ReleaseControlRequest{});
    print(io, c, h, renderControl(h));
    return 0;
  });

  auto count = std::make_shared<uint32_t>(1);
  addLeaf(&app, inv, "trigger", "Pulse the trigger (a session must be running)",
          [count](Connection& c, Io& io) {
            v1::TriggerRequest req;
            req.set_count(*count);
            const auto r = c.call(c.control(), &v1::Control::Stub::Trigger, req);
            print(io, c, r, "triggers: " + std::to_string(r.triggers()) + " in the session\n");
            return 0;
          })
      ->add_option("--count", *count, "Pulses")
      ->capture_default_str()
      ->check(CLI::Range(1u, 100u));  // the daemon's limit per call

  CLI::App* rate = app.add_subcommand("rate", "The running session's trigger rate");
  rate->require_subcommand(1);
  auto hz = std::make_shared<double>(0);
  addLeaf(rate, inv, "set", "Set the trigger rate (Hz; 0: manual triggers only)",
          [hz](Connection& c, Io& io) {
            v1::SetTriggerRateRequest req;
            req.set_rate_hz(*hz);
            const auto r = c.call(c.control(), &v1::Control::Stub::SetTriggerRate, req);
            print(io, c, r,
                  r.rate_hz() > 0 ? "rate: " + fixed(r.rate_hz(), 2) + " Hz\n"
                                  : std::string("rate: manual triggers only\n"));
            return 0;
          })
      ->add_option("HZ", *hz, "Trigger rate (Hz), 0: manual")
      ->required()
      ->check(nonNegative());

  CLI::App* settings = app.add_subcommand("settings", "Camera settings");
  settings->require_subcommand(1);
  auto a = std::make_shared<SettingsArgs>();
  CLI::App* set = addLeaf(
      settings, inv, "set",
      "Set exposure, gain, white balance of some cameras (all of them by default); one line per "
      "camera, exit 1 if any failed",
      [a](Connection& c, Io& io) {
        const auto r =
            c.call(c.control(), &v1::Control::Stub::SetCameraSettings, settingsRequest(*a));
        print(io, c, r, renderSettings(r));
        for (const auto& res : r.results())
          if (!res.ok()) return cli::kExitFailed;
        return 0;
      });
  set->add_option("--exposure", a->exposure_us, "Exposure (us)")->check(cli::positive());
  set->add_option("--gain", a->gain_db, "Gain (dB)")->check(finite());
  set->add_option("--wb-red", a->wb_red, "White balance, red to green")->check(cli::positive());
  set->add_option("--wb-blue", a->wb_blue, "White balance, blue to green")->check(cli::positive());
  set->add_option("--role", a->role, "Only the cameras of this role: marker or scanner")
      ->check(CLI::IsMember({"marker", "scanner"}));
  set->add_option("--cameras", a->cameras, "Only these cameras (names, comma-separated)")
      ->delimiter(',');
}

}  // namespace handscan::ctl
