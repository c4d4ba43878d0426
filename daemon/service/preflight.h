// The preflight before a session (`handscanctl check`), run on the daemon's host:
//
//   link_bandwidth     each camera's frames × rate against its link (sim: the simulated link;
//                      GigE Vision: 1 Gb/s); above 80 % warns, above 95 % fails
//   mtu                the network interfaces' MTU (GigE Vision cameras want jumbo frames)
//   socket_buffers     net.core.rmem_max against what a GigE stream needs (32 MiB)
//   storage_space      (recording) the roots' free space against rate × duration × set size
//   storage_bandwidth  (recording) a 256 MB O_DIRECT write per root against the rate's MB/s
//   clock              the system clock synchronised (adjtimex); CLOCK_MONOTONIC resolution
//   trigger            a self-test: `triggers` pulses at the rate, no recording, no stages;
//                      every camera must answer every pulse (per camera: answered/sent and
//                      trigger → frame latency); SCHED_FIFO refused warns
//
// A failing item or camera makes the report not ok.
#pragma once

#include "daemon/daemon_config.h"
#include "daemon/rig_factory.h"
#include "handscan/v1/control.pb.h"

namespace handscan::service {

struct PreflightOptions {
  double rate_hz = 30;
  uint32_t triggers = 5;
  bool record_frames = false;
  double duration_s = 60;
};

// Borrows the rig for the self-test; no session may be running.
v1::CheckReport runPreflight(const DaemonConfig& config, RigDevices* rig,
                             const PreflightOptions& options);

}  // namespace handscan::service
