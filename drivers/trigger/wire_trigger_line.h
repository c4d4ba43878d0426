// The trigger "wire" to a `handscan simrig`: each pulse is one datagram on a Unix socket.
// The simrig turns it into software triggers of its fake GigE cameras, so the daemon itself
// never triggers cameras over the network.
#pragma once

#include <atomic>
#include <string>

#include "drivers/trigger/trigger_line.h"

namespace handscan {

// The datagram: little-endian fields, 24 bytes.
struct WirePulse {
  uint32_t magic = 0x48535452;  // "HSTR"
  uint32_t projector = 0;
  uint64_t seq = 0;
  int64_t time_ns = 0;
};

class WireTriggerLine : public TriggerLine {
 public:
  explicit WireTriggerLine(std::string socket_path);
  ~WireTriggerLine() override;
  void pulse(const TriggerPulse& p) override;  // never blocks: a full socket drops the pulse
  std::string describe() const override { return "wire " + path_; }
  std::string unready() const override;
  uint64_t failed() const override { return failed_.load(); }

 private:
  std::string path_;
  int fd_ = -1;
  std::atomic<uint64_t> failed_{0};
};

}  // namespace handscan
