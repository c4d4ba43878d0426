// `status` (Monitor.GetStatus) and `cameras` (Control.GetRig).
#include "clients/handscanctl/command_parts.h"
#include "clients/handscanctl/render.h"

namespace handscan::ctl {

void addStatusCommands(CLI::App& app, Invocation& inv) {
  addLeaf(&app, inv, "status",
          "The session, each camera's state, fps and drops, trigger lateness, the store, drops by "
          "cause, who holds control",
          [](Connection& c, Io& io) {
            const auto s =
                c.call(c.monitor(), &v1::Monitor::Stub::GetStatus, v1::GetStatusRequest{});
            print(io, c, s, renderStatus(s));
            return 0;
          });
  addLeaf(&app, inv, "cameras", "The rig: cameras, their settings, trigger, calibration, storage",
          [](Connection& c, Io& io) {
            const auto r = c.call(c.control(), &v1::Control::Stub::GetRig, v1::GetRigRequest{});
            print(io, c, r, renderRig(r));
            return 0;
          });
}

}  // namespace handscan::ctl
