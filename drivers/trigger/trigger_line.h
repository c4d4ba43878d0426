// The trigger interface: one pulse per frame set, to every camera and (when lit) the projector.
// Backends: gpiod/ (libgpiod), sim/ (in-process fan-out, or a wire to `handscan simrig`),
// and a software fan-out for cameras triggered over the network.
#pragma once

#include <cstdint>
#include <string>

namespace handscan {

struct TriggerPulse {
  uint64_t seq = 0;        // 0 for the first pulse of a session
  int64_t time_ns = 0;     // CLOCK_MONOTONIC when the edge was raised
  bool projector = false;  // whether the projector line was strobed with this exposure
};

// \context pulse() is called by one trigger thread at a time (the scheduler's, or its standby
// when that is held: never both at once); it must not block for longer than the pulse itself.
class TriggerLine {
 public:
  virtual ~TriggerLine() = default;
  virtual void pulse(const TriggerPulse& p) = 0;
  virtual std::string describe() const = 0;
  // Why the line cannot carry pulses now (a wire's socket missing), or empty. Called before a
  // session starts. \context any thread
  virtual std::string unready() const { return ""; }
  // Pulses the line could not send. \threadsafe
  virtual uint64_t failed() const { return 0; }
};

}  // namespace handscan
