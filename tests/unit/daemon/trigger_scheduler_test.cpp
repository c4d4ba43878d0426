// The trigger scheduler's standby (daemon/trigger_scheduler.h): a CPU held for several periods
// costs no pulse, and each deadline is fired once, by one thread.
#include "daemon/trigger_scheduler.h"

#include <gtest/gtest.h>
#include <pthread.h>
#include <sched.h>
#include <sys/syscall.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <mutex>
#include <thread>
#include <vector>

#include "core/frame.h"

namespace handscan {
namespace {

class NullLine : public TriggerLine {
 public:
  void pulse(const TriggerPulse&) override {}
  std::string describe() const override { return "test"; }
};

class Recorder : public TriggerListener {
 public:
  void onTrigger(const TriggerRecord& r) override {
    std::lock_guard<std::mutex> lock(mutex_);
    records_.push_back(r);
  }
  std::vector<TriggerRecord> records() {
    std::lock_guard<std::mutex> lock(mutex_);
    return records_;
  }

 private:
  std::mutex mutex_;
  std::vector<TriggerRecord> records_;
};

// Holds CPUs as a host that does not run a vCPU would: on each CPU of `cpus`, a thread pinned
// there and raised to SCHED_FIFO above the trigger threads' priority, all spinning together for
// `ms` once every one has started. False when the machine refuses (not root).
//
// The hog raises and lowers its own priority with raw system calls and spins in code that
// ThreadSanitizer does not instrument: at priority 90 it must never wait for a lock of the
// sanitizer's runtime, which a trigger thread it preempted on the same CPU may hold (one did,
// in the hog's thread exit under `make tsan`, and the hog spun on it for ever).
struct Hog {
  pthread_t thread{};
  std::atomic<int>* ready = nullptr;
  int n = 0;
  int64_t ms = 0;
  bool raised = false;
};

#if defined(__clang__)
__attribute__((no_sanitize("thread")))
#endif
void spinHeld(Hog* h) {
  sched_param fifo{};
  fifo.sched_priority = 90;
  h->raised = ::syscall(SYS_sched_setscheduler, 0, SCHED_FIFO, &fifo) == 0;
  __atomic_fetch_add(reinterpret_cast<int*>(h->ready), 1, __ATOMIC_SEQ_CST);
  while (__atomic_load_n(reinterpret_cast<int*>(h->ready), __ATOMIC_SEQ_CST) < h->n) {
  }
  auto now = [] {
    timespec ts{};
    ::clock_gettime(CLOCK_MONOTONIC, &ts);
    return static_cast<int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
  };
  const int64_t end = now() + h->ms * 1'000'000;
  while (now() < end) {
  }
  sched_param other{};
  ::syscall(SYS_sched_setscheduler, 0, SCHED_OTHER, &other);
}

bool holdCpus(const std::vector<int>& cpus, int ms) {
  std::atomic<int> ready{0};
  std::vector<Hog> hogs(cpus.size());
  size_t started = 0;
  for (size_t i = 0; i < cpus.size(); ++i) {
    pthread_attr_t attr;
    pthread_attr_init(&attr);
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(cpus[i], &set);
    pthread_attr_setaffinity_np(&attr, sizeof set, &set);
    hogs[i].ready = &ready;
    hogs[i].n = static_cast<int>(cpus.size());
    hogs[i].ms = ms;
    const int rc = pthread_create(
        &hogs[i].thread, &attr,
        [](void* p) -> void* {
          spinHeld(static_cast<Hog*>(p));
          return nullptr;
        },
        &hogs[i]);
    pthread_attr_destroy(&attr);
    if (rc != 0) break;
    ++started;
  }
  if (started < cpus.size()) ready.store(1 << 20);  // let those that started go at once
  bool raised = started == cpus.size();
  for (size_t i = 0; i < started; ++i) {
    pthread_join(hogs[i].thread, nullptr);
    raised = raised && hogs[i].raised;
  }
  return raised;
}

// A scheduler on a line that goes nowhere, its pulses recorded, started at `hz` for `count`.
struct Scheduled {
  NullLine line;
  Recorder rec;
  TriggerScheduler s{&line, &rec};
  Scheduled(double hz, uint64_t count) {
    TriggerPlan plan;
    plan.rate_hz = hz;
    plan.count = count;
    s.start(plan);
  }
};

struct HeldRun {
  std::vector<TriggerRecord> records;
  uint64_t missed = 0, standby = 0;
  bool held = false;
};

enum class Hold { kTriggerThreadsCpu, kEveryCpu };

// 50 Hz for 60 pulses; 0.4 s in, a CPU (or all) held for 150 ms: 7 deadlines.
HeldRun runHeld(Hold what) {
  Scheduled run(50, 60);
  TriggerScheduler& s = run.s;
  std::this_thread::sleep_for(std::chrono::milliseconds(400));
  HeldRun r;
  if (what == Hold::kTriggerThreadsCpu) {
    if (s.primaryCpu() >= 0) r.held = holdCpus({s.primaryCpu()}, 150);
  } else {
    std::vector<int> all;
    for (int c = 0; c < static_cast<int>(std::thread::hardware_concurrency()); ++c)
      all.push_back(c);
    r.held = holdCpus(all, 150);
  }
  s.waitFinished();
  s.stop();
  r.records = run.rec.records();
  r.missed = s.missed();
  r.standby = s.standbyFired();
  return r;
}

void expectOnePulsePerDeadline(const std::vector<TriggerRecord>& records, int64_t period) {
  for (size_t i = 0; i < records.size(); ++i) {
    EXPECT_EQ(records[i].seq, i) << "seqs in order, each once";
    if (i == 0) continue;
    const int64_t step = records[i].planned_ns - records[i - 1].planned_ns;
    EXPECT_GE(step, period) << "seq " << i << ": a deadline fired twice";
    EXPECT_EQ(step % period, 0) << "seq " << i << ": off the period's grid";
    EXPECT_GE(records[i].actual_ns - records[i - 1].actual_ns, period / 2)
        << "seq " << i << ": two pulses closer than half a period";
  }
}

TEST(TriggerScheduler, ACpuHeldForSevenPeriodsCostsNoPulseWithTheStandby) {
  if (std::thread::hardware_concurrency() < 2) GTEST_SKIP() << "the standby needs two CPUs";
  const HeldRun r = runHeld(Hold::kTriggerThreadsCpu);
  if (!r.held) GTEST_SKIP() << "needs SCHED_FIFO (root) for the standby and the CPU hold";
  ASSERT_EQ(r.records.size(), 60u);
  EXPECT_EQ(r.missed, 0u);
  EXPECT_GE(r.standby, 5u) << "150 ms at 50 Hz is 7 deadlines the standby fires";
  expectOnePulsePerDeadline(r.records, 20'000'000);
  int64_t worst = 0;
  for (const auto& x : r.records)
    worst = std::max(worst, x.actual_ns - x.planned_ns);
  EXPECT_LT(worst, 10'000'000) << "the standby fires within its 2 ms grace, not half a period";
}

TEST(TriggerScheduler, WithEveryCpuHeldTheDeadlinesAreSkippedAndCountedOnce) {
  // The control of the test above: the hold is real, and where the standby is held too the
  // deadlines are skipped (by whichever thread wakes first), never fired in a burst.
  if (std::thread::hardware_concurrency() < 2) GTEST_SKIP() << "the standby needs two CPUs";
  const HeldRun r = runHeld(Hold::kEveryCpu);
  if (!r.held) GTEST_SKIP() << "needs SCHED_FIFO (root) for the CPU hold";
  EXPECT_GE(r.missed, 4u) << "150 ms at 50 Hz: 7 deadlines, the last ones within half a period";
  EXPECT_LE(r.missed, 8u);
  EXPECT_EQ(r.records.size(), 60u) << "the plan's pulses all go out, later";
  expectOnePulsePerDeadline(r.records, 20'000'000);
}

TEST(TriggerScheduler, AtFiveHundredHertzEveryDeadlineIsFiredOnceByOneThread) {
  // The two threads race for every deadline here: the standby's grace is a quarter period
  // (0.5 ms), within the trigger thread's own wake-up jitter on a busy machine.
  Scheduled run(500, 1000);
  TriggerScheduler& s = run.s;
  s.waitFinished();
  s.stop();
  const auto records = run.rec.records();
  ASSERT_EQ(records.size(), 1000u);
  EXPECT_EQ(s.pulses(), 1000u);
  expectOnePulsePerDeadline(records, 2'000'000);
  std::printf("500 Hz: %llu fired by the standby, %llu missed\n",
              static_cast<unsigned long long>(s.standbyFired()),
              static_cast<unsigned long long>(s.missed()));
}

}  // namespace
}  // namespace handscan
