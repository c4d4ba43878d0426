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
#include <system_error>

#include "core/enum_names.h"
#include "core/frame.h"

namespace handscan {
namespace {
constexpr size_t kHistogramBins = 100000;       // 1 µs each
constexpr int64_t kSleepSliceNs = 20'000'000;   // stop and manual triggers are seen within this
constexpr int64_t kStandbyGraceNs = 2'000'000;  // the standby fires this long after a deadline
constexpr int kTriggerPriority = 80;            // SCHED_FIFO, both threads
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
  primary_done_ = false;
  armed_ns_ = 0;
  claimed_ns_ = 0;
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

bool TriggerScheduler::claim(int64_t planned) {
  int64_t c = claimed_ns_.load();
  while (c < planned)
    if (claimed_ns_.compare_exchange_weak(c, planned)) return true;
  return false;
}

uint64_t TriggerScheduler::skip(int64_t from, int64_t period, int64_t now) {
  // From `from` to the first deadline no more than half a period gone (at least `from`).
  const int64_t n = std::max<int64_t>(1, (now - period / 2 - from + period - 1) / period);
  const int64_t through = from + (n - 1) * period;
  int64_t c = claimed_ns_.load();
  if (c >= from || !claimed_ns_.compare_exchange_strong(c, through)) return 0;
  MutexLock lock(fire_mutex_);  // one writer of the miss record at a time
  missed_ += static_cast<uint64_t>(n);
  const int64_t held = now - from;
  miss_version_.fetch_add(1, std::memory_order_acq_rel);
  miss_count_.store(missed_.load(), std::memory_order_relaxed);
  miss_seen_ns_.store(now, std::memory_order_relaxed);
  miss_held_ns_.store(held, std::memory_order_relaxed);
  miss_version_.fetch_add(1, std::memory_order_release);
  if (held > longest_hold_ns_.load()) longest_hold_ns_ = held;
  return static_cast<uint64_t>(n);
}

bool TriggerScheduler::fire(int64_t planned) {
  MutexLock lock(fire_mutex_);
  const uint64_t seq = pulses_.load(std::memory_order_relaxed);
  const uint64_t n = count_.load();
  if (n > 0 && seq >= n) return false;  // the other thread sent the plan's last pulse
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
  return true;
}

namespace {
bool setFifo() {
  sched_param sp{};
  sp.sched_priority = kTriggerPriority;
  return pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp) == 0;
}

bool pinTo(int cpu) {
  cpu_set_t set;
  CPU_ZERO(&set);
  CPU_SET(cpu, &set);
  return pthread_setaffinity_np(pthread_self(), sizeof set, &set) == 0;
}

void sleepUntil(int64_t t) {
  timespec ts{static_cast<time_t>(t / 1000000000), static_cast<long>(t % 1000000000)};
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
  }
}
}  // namespace

void TriggerScheduler::startStandby() {
  cpu_set_t allowed;
  CPU_ZERO(&allowed);
  if (sched_getaffinity(0, sizeof allowed, &allowed) != 0 || CPU_COUNT(&allowed) < 2) return;
  // This thread stays on the CPU it runs on (if it may); the standby takes the first other one.
  int here = sched_getcpu();
  if (here < 0 || here >= CPU_SETSIZE || !CPU_ISSET(here, &allowed)) here = -1;
  int other = -1;
  for (int c = 0; c < CPU_SETSIZE && other < 0; ++c)
    if (CPU_ISSET(c, &allowed)) {
      if (here < 0)
        here = c;
      else if (c != here)
        other = c;
    }
  if (other < 0 || !pinTo(here)) return;
  primary_cpu_ = here;
  standby_cpu_ = other;
  try {
    standby_ = std::thread([this] { runStandby(); });
  } catch (const std::system_error& e) {
    spdlog::warn("trigger: no standby thread ({}); pulses from one thread", e.what());
    standby_cpu_ = -1;
  }
}

void TriggerScheduler::runStandby() {
  if (!pinTo(standby_cpu_.load()) || !setFifo()) {
    spdlog::info("trigger: the standby thread could not take CPU {} with SCHED_FIFO; none runs",
                 standby_cpu_.load());
    standby_cpu_ = -1;
    return;
  }
  while (!stop_.load() && !primary_done_.load()) {
    const int64_t armed = armed_ns_.load(std::memory_order_acquire);
    const int64_t period = armed_period_ns_.load(std::memory_order_acquire);
    const int64_t now = monotonicNowNs();
    if (armed == 0 || period <= 0) {
      sleepUntil(now + kSleepSliceNs);
      continue;
    }
    // The first deadline of the armed grid no thread has taken: a trigger thread held after a
    // pulse has not armed the next one yet.
    int64_t target = armed;
    for (const int64_t c = claimed_ns_.load(); target <= c;)
      target += period;
    const int64_t wake = target + std::min(kStandbyGraceNs, period / 4);
    if (wake - now > kSleepSliceNs) {
      sleepUntil(now + kSleepSliceNs);
      continue;
    }
    if (wake > now) {
      sleepUntil(wake);
      continue;  // look again: the trigger thread has fired it, in the normal case
    }
    if (armed_ns_.load() != armed) continue;  // re-armed meanwhile (a new rate, a new pulse)
    if (now - target > period / 2) {
      skip(target, period, now);  // both threads were held: skipped, as the trigger thread would
      continue;
    }
    if (claim(target) && fire(target)) standby_fired_++;
  }
}

void TriggerScheduler::run() {
  if (plan_.realtime) {
    const bool fifo = setFifo();
    // The pages the process has touched stay in memory, and so do those it touches later, as
    // they are touched (MCL_ONFAULT): without it every thread's whole 8 MB stack, and every
    // mapping, would be made resident and locked at once (8 MB for each open stream's thread).
    const int ml = mlockall(MCL_CURRENT | MCL_FUTURE | MCL_ONFAULT);
    realtime_ = fifo;
    if (!fifo)
      spdlog::info("trigger: SCHED_FIFO not permitted; timing with SCHED_OTHER, no standby");
    if (ml != 0) spdlog::info("trigger: mlockall not permitted ({})", std::strerror(errno));
    if (fifo && plan_.standby) startStandby();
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
      armed_ns_ = 0;
      period = p;
      timed = p > 0;
      const int64_t now = monotonicNowNs();
      last_planned = std::max(last_planned, claimed_ns_.load());
      t0 = std::max(now, last_planned ? last_planned + p : now + p);
      k = 0;
    }
    if (manual_.load() > 0) {
      manual_--;
      fire(0);
      continue;
    }
    if (!timed) {
      armed_ns_ = 0;
      // An armed session that sees no trigger for minutes is a normal state.
      MutexLock lock(mutex_);
      lock.waitFor(wake_, std::chrono::milliseconds(200), [this] {
        return stop_.load() || manual_.load() > 0 || new_period_ns_.load() >= 0;
      });
      continue;
    }
    const int64_t planned = t0 + static_cast<int64_t>(k) * period;
    if (planned <= claimed_ns_.load()) {
      // Fired by the standby while this thread was held (or skipped by it).
      last_planned = planned;
      ++k;
      continue;
    }
    const int64_t now = monotonicNowNs();
    if (now - planned > period / 2) {
      // Held past the deadline: skip to the first deadline no more than half a period gone
      // (none if the standby took one of them meanwhile: looked at again above).
      k += skip(planned, period, now);
      continue;
    }
    armed_period_ns_.store(period, std::memory_order_release);
    armed_ns_.store(planned, std::memory_order_release);
    if (planned - now > kSleepSliceNs) {
      sleepUntil(now + kSleepSliceNs);
      continue;
    }
    sleepUntil(planned);
    if (monotonicNowNs() - planned > period / 2) continue;  // stopped in the sleep: skipped above
    if (!claim(planned) || !fire(planned)) continue;  // the standby's, or the plan's last is out
    last_planned = planned;
    ++k;
  }
  armed_ns_ = 0;
  primary_done_ = true;
  if (standby_.joinable()) standby_.join();
  finished_ = true;
  wake_.notify_all();
}

TriggerMiss TriggerScheduler::lastMiss() const {
  for (;;) {
    const uint32_t v = miss_version_.load(std::memory_order_acquire);
    if (v & 1) continue;
    TriggerMiss m{miss_count_.load(std::memory_order_relaxed),
                  miss_seen_ns_.load(std::memory_order_relaxed),
                  miss_held_ns_.load(std::memory_order_relaxed)};
    std::atomic_thread_fence(std::memory_order_acquire);
    if (miss_version_.load(std::memory_order_relaxed) == v) return m;
  }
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
