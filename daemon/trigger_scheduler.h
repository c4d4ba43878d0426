// Raises trigger pulses on absolute deadlines (clock_nanosleep on CLOCK_MONOTONIC), at any
// rate including none (manual triggers only), and keeps the trigger log.
//
// A deadline the thread reaches more than half a period late (the process was stopped, the
// machine stalled) is skipped and counted in missed(), never fired late: catching up would send
// the missed pulses in a burst microseconds apart, which real cameras cannot take. Pulses keep
// the period's grid; a plan's `count` is of pulses sent, so a session with missed deadlines
// ends later by them.
//
// A standby thread on another CPU (SCHED_FIFO as well, when the machine has two CPUs and grants
// it) sleeps to each deadline plus a grace of up to 2 ms, and fires the pulse itself when the
// trigger thread has not: a CPU held for tens of milliseconds (a virtual machine's vCPU not run by
// its host, an SMI) then costs a pulse 2 ms late instead of a frame set. Each deadline is claimed
// by one thread (claimed_ns_), and pulses are fired one at a time (fire_mutex_), so the
// listener and the line see a single producer.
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
  bool standby = true;         // a standby thread on a second CPU (with SCHED_FIFO only)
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

// The last time deadlines were skipped: when the thread saw it, and how long past the first
// skipped deadline it had been held (CLOCK_MONOTONIC). Zero before any miss.
struct TriggerMiss {
  uint64_t missed = 0;  // missed() when it was recorded
  int64_t seen_ns = 0;
  int64_t held_ns = 0;
};

// \context start/stop/trigger/stats from a control thread; the pulses run on its own thread
// and, while that is held, on the standby.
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
  // The latest skip (a seqlock: read from any thread without holding up the trigger thread).
  TriggerMiss lastMiss() const;
  // The longest hold past a deadline that made the thread skip it (0: none).
  int64_t longestHoldNs() const { return longest_hold_ns_.load(); }
  // Pulses the standby thread fired because the trigger thread was held past the grace.
  uint64_t standbyFired() const { return standby_fired_.load(); }
  // The CPUs the two threads are pinned to (-1: not pinned, no standby); set once they run.
  int primaryCpu() const { return primary_cpu_.load(); }
  int standbyCpu() const { return standby_cpu_.load(); }

 private:
  void run();
  void runStandby();
  // Takes a deadline for the calling thread; false if the other thread had it (or a later one).
  bool claim(int64_t planned);
  // Counts as missed the grid's deadlines from `from` up to the first no more than half a
  // period before `now`, and returns how many; 0, and nothing counted, if the other thread took
  // one of them.
  uint64_t skip(int64_t from, int64_t period, int64_t now);
  // Fires one pulse unless the plan's count is reached; false then.
  bool fire(int64_t planned);
  // Pins this thread to its CPU and starts the standby on another (with two CPUs or more).
  void startStandby();

  TriggerLine* line_;
  TriggerListener* listener_;
  TriggerPlan plan_;
  std::thread thread_;
  std::thread standby_;
  std::atomic<bool> stop_{false};
  std::atomic<bool> finished_{false};
  // The trigger thread's loop has ended: so does the standby's.
  std::atomic<bool> primary_done_{false};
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
  std::atomic<uint32_t> miss_version_{0};  // odd while skip() writes the fields
  std::atomic<uint64_t> miss_count_{0};
  std::atomic<int64_t> miss_seen_ns_{0};
  std::atomic<int64_t> miss_held_ns_{0};
  std::atomic<int64_t> longest_hold_ns_{0};
  // The standby: the deadline the trigger thread sleeps to (0: none) and its period, the latest
  // deadline taken by either thread, the pulses the standby fired.
  std::atomic<int64_t> armed_ns_{0};
  std::atomic<int64_t> armed_period_ns_{0};
  std::atomic<int64_t> claimed_ns_{0};
  std::atomic<uint64_t> standby_fired_{0};
  std::atomic<int> primary_cpu_{-1};
  std::atomic<int> standby_cpu_{-1};
  Mutex fire_mutex_;  // guards nothing (the state is atomic): one fire() at a time
};

}  // namespace handscan
