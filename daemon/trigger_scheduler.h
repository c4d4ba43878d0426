// Raises trigger pulses on absolute deadlines (clock_nanosleep on CLOCK_MONOTONIC), at any
// rate including none (manual triggers only), and keeps the trigger log.
//
// A deadline the thread reaches more than half a period late (the process was stopped, the
// machine stalled) is skipped and counted in missed(), never fired late: catching up would send
// the missed pulses in a burst microseconds apart, which real cameras cannot take. Pulses keep
// the period's grid; a plan's `count` is of pulses sent, so a session with missed deadlines
// ends later by them.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <thread>
#include <vector>

#include "core/mutex.h"
#include "drivers/trigger/trigger_line.h"

namespace handscan {

enum class ProjectorMode { kOff, kAlways, kStrobed, kEveryNth };
const char* toString(ProjectorMode mode);
bool parseProjectorMode(const std::string& name, ProjectorMode* mode);

struct TriggerPlan {
  double rate_hz = 0;  // 0: manual triggers only
  uint64_t count = 0;  // pulses to send, 0: until stopped
  ProjectorMode projector = ProjectorMode::kStrobed;
  int projector_every = 1;     // kEveryNth: lit on seq % every == 0
  bool realtime = true;        // try SCHED_FIFO + mlockall
  int64_t arm_ns = 2'000'000;  // from start() to the first pulse: cameras settle
};

struct TriggerRecord {
  uint64_t seq = 0;
  int64_t planned_ns = 0;  // CLOCK_MONOTONIC
  int64_t actual_ns = 0;   // CLOCK_MONOTONIC, just before the line was raised
  bool projector = false;
};

// Receives every pulse, on the trigger thread. Must not block.
class TriggerListener {
 public:
  virtual ~TriggerListener() = default;
  virtual void onTrigger(const TriggerRecord& record) = 0;
};

// Lateness (actual − planned) percentiles from a 1 µs histogram up to 100 ms.
struct LatenessStats {
  uint64_t count = 0;
  double p50_us = 0, p99_us = 0, max_us = 0;
};

// \context start/stop/trigger/stats from a control thread; the pulses run on its own thread.
class TriggerScheduler {
 public:
  TriggerScheduler(TriggerLine* line, TriggerListener* listener);
  ~TriggerScheduler();

  void start(const TriggerPlan& plan);
  // One manual pulse as soon as possible (also while a rate is running).
  void trigger();
  // A new rate from the next pulse on, one period after the last (0: manual triggers only).
  void setRate(double hz);
  // Pulses to send in all from now on (0: until stopped), e.g. when a rate change keeps a
  // session's duration. A count already reached ends the plan at once.
  void setCount(uint64_t count) {
    count_ = count;
    wake_.notify_all();
  }
  // Stops after the current pulse; returns once the thread has ended.
  void stop();
  // True once `count` pulses went out (or after stop()).
  bool finished() const { return finished_.load(); }
  void waitFinished();

  uint64_t pulses() const { return pulses_.load(); }
  // Deadlines skipped because they were reached more than half a period late.
  uint64_t missed() const { return missed_.load(); }
  bool realtime() const { return realtime_.load(); }
  LatenessStats lateness() const;

 private:
  void run();
  void fire(int64_t planned);

  TriggerLine* line_;
  TriggerListener* listener_;
  TriggerPlan plan_;
  std::thread thread_;
  std::atomic<bool> stop_{false};
  std::atomic<bool> finished_{false};
  std::atomic<bool> realtime_{false};
  std::atomic<uint64_t> pulses_{0};
  std::atomic<uint64_t> missed_{0};
  std::atomic<uint64_t> count_{0};  // the plan's count, or setCount's
  std::atomic<uint64_t> manual_{0};
  std::atomic<int64_t> new_period_ns_{-1};  // -1: no change pending
  Mutex mutex_;  // guards nothing (the state is atomic): wake_ waits on it
  std::condition_variable wake_;
  std::vector<std::atomic<uint32_t>> histogram_;
  std::atomic<int64_t> max_lateness_ns_{0};
};

}  // namespace handscan
