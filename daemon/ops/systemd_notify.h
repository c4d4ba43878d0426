// What handscand tells systemd (sd_notify(3)): READY=1 once the rig is open and the service
// listens, STATUS= lines for `systemctl status`, STOPPING=1 when a signal starts the drain,
// and WATCHDOG=1 pings while the capture path is healthy.
//
// The unit (systemd/handscand.service) is Type=notify with WatchdogSec=10: systemd passes
// NOTIFY_SOCKET, WATCHDOG_USEC and WATCHDOG_PID, and restarts the daemon when no ping arrives
// for 10 s. The WatchdogFeeder pings every interval/2 for as long as its `healthy` callback
// says so; once the callback says no it stops for good, so that a wedged daemon (a trigger
// thread that no longer runs, an assembler that no longer drains) is restarted instead of
// reporting itself alive from a thread that still runs.
//
// Outside systemd (NOTIFY_SOCKET unset: a shell, the tests, `make demo`) every call is a no-op
// and watchdogInterval() is 0, so the feeder starts no thread.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <mutex>
#include <string>
#include <thread>

#include "core/mutex.h"

namespace handscan::ops {

// \context This class is \threadsafe: sd_notify opens its own socket for each message.
class SystemdNotifier {
 public:
  // True when systemd waits for our notifications (NOTIFY_SOCKET is set and not empty).
  bool enabled() const;
  // READY=1 with a STATUS= line: the service is up (configuration read, rig open, listening).
  void ready(const std::string& status);
  void status(const std::string& status);
  // STOPPING=1: the drain has begun (the session finishes within TimeoutStopSec).
  void stopping();
  // The watchdog period systemd expects pings within (WATCHDOG_USEC, for this process only:
  // WATCHDOG_PID must be ours); 0 when the watchdog is off.
  std::chrono::microseconds watchdogInterval() const;
  void watchdog();

 private:
  // Sends one notification; logs the first failure only (a full or missing socket must not
  // flood the journal every 5 s).
  void send(const std::string& message);
  std::atomic<bool> failure_logged_{false};
};

// Pings the watchdog every interval/2 from its own thread while `healthy()` returns true.
//
// \context Construct and destroy from one thread. `healthy` is called on the feeder's thread,
// once per ping; it must be quick and thread-safe. pings() and feeding() are \threadsafe.
class WatchdogFeeder {
 public:
  // The interval is the notifier's watchdogInterval(); no thread when the watchdog is off.
  WatchdogFeeder(SystemdNotifier* notifier, std::function<bool()> healthy);
  // With an explicit interval (tests); no thread when `interval` is 0. The notifier is a
  // borrow for the feeder's lifetime.
  WatchdogFeeder(SystemdNotifier* notifier, std::chrono::microseconds interval,
                 std::function<bool()> healthy);
  ~WatchdogFeeder();
  WatchdogFeeder(const WatchdogFeeder&) = delete;
  WatchdogFeeder& operator=(const WatchdogFeeder&) = delete;

  // True while the thread runs and pings; false when the watchdog is off, after `healthy()`
  // returned false (the feeder stops for good: systemd restarts us) and after stop().
  bool feeding() const { return feeding_.load(); }
  uint64_t pings() const { return pings_.load(); }
  // Stops pinging and joins the thread. Idempotent; the destructor calls it.
  void stop();

 private:
  void run();

  SystemdNotifier* notifier_;
  std::chrono::microseconds interval_;
  std::function<bool()> healthy_;
  std::atomic<bool> feeding_{false};
  std::atomic<uint64_t> pings_{0};
  Mutex mutex_;
  std::condition_variable wake_;
  bool stop_ ABSL_GUARDED_BY(mutex_) = false;
  std::thread thread_;
};

}  // namespace handscan::ops
