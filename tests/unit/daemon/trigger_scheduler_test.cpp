// The trigger scheduler's standby (daemon/trigger_scheduler.h): a CPU held for several periods
// costs no pulse, and each deadline is fired once, by one thread.
#include "daemon/trigger_scheduler.h"

#include <gtest/gtest.h>
#include <pthread.h>
#include <sched.h>

#include <algorithm>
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

// Holds one CPU as a host that does not run a vCPU would: a SCHED_FIFO thread above the
// trigger thread's priority, pinned there, spinning for `ms`.
bool holdCpu(int cpu, int ms) {
  bool ok = false;
  std::thread hog([&] {
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(cpu, &set);
    sched_param sp{};
    sp.sched_priority = 90;
    if (pthread_setaffinity_np(pthread_self(), sizeof set, &set) != 0 ||
        pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp) != 0)
      return;
    ok = true;
    const int64_t end = monotonicNowNs() + static_cast<int64_t>(ms) * 1'000'000;
    while (monotonicNowNs() < end) {
    }
  });
  hog.join();
  return ok;
}

struct HeldRun {
  std::vector<TriggerRecord> records;
  uint64_t missed = 0, standby = 0;
  bool held = false;
};

enum class Hold { kTriggerThreadsCpu, kEveryCpu };

// 50 Hz for 60 pulses; 0.4 s in, a CPU (or all) held for 150 ms: 7 deadlines.
HeldRun runHeld(Hold what) {
  NullLine line;
  Recorder rec;
  TriggerScheduler s(&line, &rec);
  TriggerPlan plan;
  plan.rate_hz = 50;
  plan.count = 60;
  s.start(plan);
  std::this_thread::sleep_for(std::chrono::milliseconds(400));
  HeldRun r;
  if (what == Hold::kTriggerThreadsCpu) {
    if (s.primaryCpu() >= 0) r.held = holdCpu(s.primaryCpu(), 150);
  } else {
    std::vector<std::thread> hogs;
    std::vector<char> held(std::thread::hardware_concurrency(), 0);
    for (size_t c = 0; c < held.size(); ++c)
      hogs.emplace_back([&, c] { held[c] = holdCpu(static_cast<int>(c), 150); });
    for (auto& h : hogs)
      h.join();
    r.held = std::all_of(held.begin(), held.end(), [](char x) { return x != 0; });
  }
  s.waitFinished();
  s.stop();
  r.records = rec.records();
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
  NullLine line;
  Recorder rec;
  TriggerScheduler s(&line, &rec);
  TriggerPlan plan;
  plan.rate_hz = 500;
  plan.count = 1000;
  s.start(plan);
  s.waitFinished();
  s.stop();
  const auto records = rec.records();
  ASSERT_EQ(records.size(), 1000u);
  EXPECT_EQ(s.pulses(), 1000u);
  expectOnePulsePerDeadline(records, 2'000'000);
  std::printf("500 Hz: %llu fired by the standby, %llu missed\n",
              static_cast<unsigned long long>(s.standbyFired()),
              static_cast<unsigned long long>(s.missed()));
}

}  // namespace
}  // namespace handscan
