#include "daemon/trigger_scheduler.h"

#include <pthread.h>
#include <sched.h>
#include <spdlog/spdlog.h>
#include <sys/mman.h>
#include <time.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>

#include "core/enum_names.h"
#include "core/frame.h"

namespace handscan {
namespace {
constexpr size_t kHistogramBins = 100000;      // 1 µs each
constexpr int64_t kSleepSliceNs = 20'000'000;  // stop and manual triggers are seen within this
constexpr EnumName<ProjectorMode> kProjectorModeNames[] = {{ProjectorMode::kOff, "off"},
                                                           {ProjectorMode::kAlways, "always"},
                                                           {ProjectorMode::kStrobed, "strobed"},
                                                           {ProjectorMode::kEveryNth, "every_nth"}};
}  // namespace

const char* toString(ProjectorMode m) {
  return nameIn(kProjectorModeNames, m);
}

bool parseProjectorMode(const std::string& name, ProjectorMode* m) {
  return parseByName(name, kProjectorModeNames, m);
}

TriggerScheduler::TriggerScheduler(TriggerLine* line, TriggerListener* listener)
    : line_(line), listener_(listener), histogram_(kHistogramBins + 1) {}

TriggerScheduler::~TriggerScheduler() {
  stop();
}

void TriggerScheduler::start(const TriggerPlan& plan) {
  if (thread_.joinable()) throw std::logic_error("TriggerScheduler::start: already running");
  plan_ = plan;
  count_ = plan.count;
  stop_ = false;
  finished_ = false;
  thread_ = std::thread([this] { run(); });
}

void TriggerScheduler::trigger() {
  manual_++;
  wake_.notify_all();
}

void TriggerScheduler::setRate(double hz) {
  new_period_ns_ = hz > 0 ? static_cast<int64_t>(std::llround(1e9 / hz)) : 0;
  wake_.notify_all();
}

void TriggerScheduler::stop() {
  stop_ = true;
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
  finished_ = true;
  wake_.notify_all();
}

void TriggerScheduler::waitFinished() {
  MutexLock lock(mutex_);
  while (!finished_.load())
    lock.waitFor(wake_, std::chrono::milliseconds(50));
}

void TriggerScheduler::fire(int64_t planned) {
  const uint64_t seq = pulses_.load(std::memory_order_relaxed);
  bool lit = false;
  switch (plan_.projector) {
    case ProjectorMode::kOff:
      lit = false;
      break;
    case ProjectorMode::kAlways:
    case ProjectorMode::kStrobed:
      lit = true;
      break;
    case ProjectorMode::kEveryNth:
      lit = seq % static_cast<uint64_t>(std::max(plan_.projector_every, 1)) == 0;
      break;
  }
  const int64_t actual = monotonicNowNs();
  const TriggerRecord rec{seq, planned ? planned : actual, actual, lit};
  // The log first, so the assembler knows the trigger before any frame of it can arrive.
  listener_->onTrigger(rec);
  line_->pulse({seq, actual, lit});
  pulses_.store(seq + 1, std::memory_order_release);
  const int64_t late = std::max<int64_t>(0, actual - rec.planned_ns);
  histogram_[std::min<size_t>(static_cast<size_t>(late / 1000), kHistogramBins)]++;
  int64_t prev = max_lateness_ns_.load();
  while (late > prev && !max_lateness_ns_.compare_exchange_weak(prev, late)) {
  }
}

void TriggerScheduler::run() {
  if (plan_.realtime) {
    sched_param sp{};
    sp.sched_priority = 80;
    const int rc = pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp);
    // The pages the process has touched stay in memory, and so do those it touches later, as
    // they are touched (MCL_ONFAULT): without it every thread's whole 8 MB stack, and every
    // mapping, would be made resident and locked at once (8 MB for each open stream's thread).
    const int ml = mlockall(MCL_CURRENT | MCL_FUTURE | MCL_ONFAULT);
    realtime_ = rc == 0;
    if (rc != 0)
      spdlog::info("trigger: SCHED_FIFO not permitted ({}); timing with SCHED_OTHER",
                   std::strerror(rc));
    if (ml != 0) spdlog::info("trigger: mlockall not permitted ({})", std::strerror(errno));
  }
  bool timed = plan_.rate_hz > 0;
  int64_t period = timed ? static_cast<int64_t>(std::llround(1e9 / plan_.rate_hz)) : 0;
  // The first pulse leaves a little after start, so every camera is ready for it.
  int64_t t0 = monotonicNowNs() + plan_.arm_ns;
  int64_t last_planned = 0;
  uint64_t k = 0;
  auto done = [&] {
    const uint64_t n = count_.load();
    return n > 0 && pulses_.load() >= n;
  };
  while (!stop_ && !done()) {
    if (const int64_t p = new_period_ns_.exchange(-1); p >= 0) {
      // A new rate: its first pulse one new period after the last timed one (or from now).
      period = p;
      timed = p > 0;
      const int64_t now = monotonicNowNs();
      t0 = std::max(now, last_planned ? last_planned + p : now + p);
      k = 0;
    }
    if (manual_.load() > 0) {
      manual_--;
      fire(0);
      continue;
    }
    if (!timed) {
      // An armed session that sees no trigger for minutes is a normal state.
      MutexLock lock(mutex_);
      lock.waitFor(wake_, std::chrono::milliseconds(200), [this] {
        return stop_.load() || manual_.load() > 0 || new_period_ns_.load() >= 0;
      });
      continue;
    }
    const int64_t planned = t0 + static_cast<int64_t>(k) * period;
    const int64_t now = monotonicNowNs();
    if (now - planned > period / 2) {
      // Held past the deadline: skip to the first deadline no more than half a period gone.
      const uint64_t next = static_cast<uint64_t>((now - period / 2 - t0 + period - 1) / period);
      const uint64_t skipped = std::max<uint64_t>(1, next - k);
      missed_ += skipped;
      k += skipped;
      continue;
    }
    if (planned - now > kSleepSliceNs) {
      const int64_t until = now + kSleepSliceNs;
      timespec ts{static_cast<time_t>(until / 1000000000), static_cast<long>(until % 1000000000)};
      clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr);
      continue;
    }
    timespec ts{static_cast<time_t>(planned / 1000000000), static_cast<long>(planned % 1000000000)};
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
    }
    if (monotonicNowNs() - planned > period / 2) continue;  // stopped in the sleep: skipped above
    fire(planned);
    last_planned = planned;
    ++k;
  }
  finished_ = true;
  wake_.notify_all();
}

LatenessStats TriggerScheduler::lateness() const {
  LatenessStats s;
  std::vector<uint64_t> h(histogram_.size());
  for (size_t i = 0; i < h.size(); ++i)
    s.count += h[i] = histogram_[i].load();
  if (s.count == 0) return s;
  auto pct = [&](double q) {
    const uint64_t want = static_cast<uint64_t>(std::ceil(q * static_cast<double>(s.count)));
    uint64_t acc = 0;
    for (size_t i = 0; i < h.size(); ++i)
      if ((acc += h[i]) >= want) return static_cast<double>(i) + 0.5;
    return static_cast<double>(h.size());
  };
  // Percentiles come from 1 µs bins (their middles); none may pass the exact maximum.
  s.max_us = static_cast<double>(max_lateness_ns_.load()) / 1e3;
  s.p50_us = std::min(pct(0.5), s.max_us);
  s.p99_us = std::min(pct(0.99), s.max_us);
  return s;
}

}  // namespace handscan
