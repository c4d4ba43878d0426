// Hosts simulated cameras as real GigE Vision devices: one Aravis ArvGvFakeCamera per
// loopback address, each frame filled from a clip for the trigger it answers, triggered when
// the trigger wire (a Unix datagram socket) pulses. The daemon's Aravis backend then runs the
// real GVCP/GVSP protocol against it.
#pragma once

#include <atomic>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

namespace handscan::sim {

struct FakeGigeOptions {
  std::filesystem::path clip;
  int cameras = 8;
  std::string base_address = "127.0.0.2";
  std::string socket_path = "/tmp/handscan-simrig.sock";
  int poses = 4;         // poses of the clip held in memory
  double poll_hz = 100;  // how often each fake camera looks for a trigger (Aravis's slots)
  bool realtime = true;  // camera threads SCHED_FIFO when permitted
};

// The loopback addresses base, base+1, … (last octet), or std::invalid_argument naming the
// option when they leave 127.0.0.0/8.
std::vector<std::string> loopbackAddresses(const std::string& base, int count);
bool addressOnInterface(const std::string& address);
// The loopback addresses fake cameras need: those missing are added to `lo` (needs root), and
// removed again when this is destroyed — only those it added, so what was there stays.
class LoopbackAddresses {
 public:
  explicit LoopbackAddresses(const std::vector<std::string>& addresses);
  ~LoopbackAddresses();
  LoopbackAddresses(const LoopbackAddresses&) = delete;
  LoopbackAddresses& operator=(const LoopbackAddresses&) = delete;
  // The commands that were needed but could not run (empty when every address is present).
  const std::vector<std::string>& missing() const { return missing_; }
  const std::vector<std::string>& added() const { return added_; }

 private:
  std::vector<std::string> added_, missing_;
};

class FakeGigeHost {
 public:
  // Throws std::runtime_error naming the clip file or address that is wrong.
  explicit FakeGigeHost(const FakeGigeOptions& options);
  ~FakeGigeHost();
  // Serves triggers from the wire until `quit` is set.
  void run(const std::atomic<bool>& quit);
  const std::vector<std::string>& addresses() const { return addresses_; }
  const std::vector<std::string>& serials() const { return serials_; }
  uint64_t pulses() const { return pulses_; }
  // Pulses, summed over cameras, answered only after the next pulse had come (the camera thread
  // was late; the frame still carries its own pulse's time).
  uint64_t latePulses() const;
  // Pulses, summed over cameras, dropped because the camera was overrun (more than a few
  // waiting): no frame of their own.
  uint64_t droppedPulses() const;
  bool realtime() const { return realtime_; }

 public:
  struct Camera;

 private:
  void prime();
  uint64_t sum(uint64_t Camera::*counter) const;  // over the cameras, each under its lock

  FakeGigeOptions options_;
  std::vector<std::string> addresses_, serials_;
  std::vector<std::unique_ptr<Camera>> cameras_;
  int socket_ = -1;
  uint64_t pulses_ = 0;
  bool realtime_ = false;
};

}  // namespace handscan::sim
