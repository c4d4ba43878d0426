#include "daemon/ops/systemd_notify.h"

#include <spdlog/spdlog.h>
#include <systemd/sd-daemon.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>

namespace handscan::ops {
namespace {

// One STATUS= assignment per line: a newline in the text would start a new (bogus) one.
std::string oneLine(std::string s) {
  for (char& c : s)
    if (c == '\n' || c == '\r') c = ' ';
  return s;
}

}  // namespace

bool SystemdNotifier::enabled() const {
  const char* socket = std::getenv("NOTIFY_SOCKET");
  return socket != nullptr && socket[0] != '\0';
}

void SystemdNotifier::ready(const std::string& status) {
  send("READY=1\nSTATUS=" + oneLine(status));
}

void SystemdNotifier::status(const std::string& status) {
  send("STATUS=" + oneLine(status));
}

void SystemdNotifier::stopping() {
  send("STOPPING=1");
}

void SystemdNotifier::watchdog() {
  send("WATCHDOG=1");
}

std::chrono::microseconds SystemdNotifier::watchdogInterval() const {
  uint64_t usec = 0;
  if (sd_watchdog_enabled(0, &usec) <= 0) return std::chrono::microseconds(0);
  return std::chrono::microseconds(static_cast<int64_t>(usec));
}

void SystemdNotifier::send(const std::string& message) {
  if (!enabled()) return;
  const int r = sd_notify(0, message.c_str());
  if (r < 0 && !failure_logged_.exchange(true))
    spdlog::warn("systemd: cannot notify NOTIFY_SOCKET={}: {} (further failures not logged)",
                 std::getenv("NOTIFY_SOCKET"), std::strerror(-r));
}

WatchdogFeeder::WatchdogFeeder(SystemdNotifier* notifier, std::function<bool()> healthy)
    : WatchdogFeeder(notifier, notifier->watchdogInterval(), std::move(healthy)) {}

WatchdogFeeder::WatchdogFeeder(SystemdNotifier* notifier, std::chrono::microseconds interval,
                               std::function<bool()> healthy)
    : notifier_(notifier), interval_(interval), healthy_(std::move(healthy)) {
  if (interval_.count() <= 0) return;
  feeding_ = true;
  thread_ = std::thread([this] { run(); });
}

WatchdogFeeder::~WatchdogFeeder() {
  stop();
}

void WatchdogFeeder::stop() {
  {
    MutexLock lock(mutex_);
    stop_ = true;
  }
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
  feeding_ = false;
}

void WatchdogFeeder::run() {
  const auto period = interval_ / 2;
  MutexLock lock(mutex_);
  while (!stop_) {
    lock.unlock();
    const bool ok = healthy_();
    if (!ok) {
      feeding_ = false;
      spdlog::error(
          "systemd: the capture path is not healthy: no more watchdog pings, systemd restarts "
          "the daemon within {} ms",
          std::chrono::duration_cast<std::chrono::milliseconds>(interval_).count());
      notifier_->status("unhealthy: watchdog pings stopped");
      return;
    }
    notifier_->watchdog();
    pings_.fetch_add(1);
    lock.lock();
    lock.waitFor(wake_, period, [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex_) { return stop_; });
  }
}

}  // namespace handscan::ops
