// Ctrl-C (SIGINT) and SIGTERM while a command waits on the daemon: the live views end cleanly
// and waits stop, instead of the process dying mid-line.
#pragma once

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <thread>

namespace handscan::ctl {

// Catches SIGINT and SIGTERM while it lives, restoring the previous handlers after.
// \context The main thread; interrupted() is async-signal-safe to set and thread-safe to read.
class InterruptGuard {
 public:
  InterruptGuard();
  ~InterruptGuard();
  InterruptGuard(const InterruptGuard&) = delete;
  InterruptGuard& operator=(const InterruptGuard&) = delete;

  static bool interrupted();
};

// Sleeps up to `seconds`, returning early (false) when interrupted.
bool sleepUnlessInterrupted(double seconds);

// Cancels a stream's context on an interrupt or after `duration_s` (0: none), so that a
// blocking Read returns. \context Owns one watcher thread; the context must outlive it.
class StreamCanceller {
 public:
  StreamCanceller(grpc::ClientContext* ctx, double duration_s);
  ~StreamCanceller();
  StreamCanceller(const StreamCanceller&) = delete;
  StreamCanceller& operator=(const StreamCanceller&) = delete;

  // Why the stream ended early, if it did.
  bool byInterrupt() const { return by_interrupt_.load(); }
  bool byDuration() const { return by_duration_.load(); }

 private:
  std::atomic<bool> by_interrupt_{false}, by_duration_{false};
  std::jthread watcher_;
};

}  // namespace handscan::ctl
