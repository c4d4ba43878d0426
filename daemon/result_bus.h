// Fan-out of results to subscribers (the recorder, gRPC streams, metrics). Each subscriber
// has a bounded queue that loses its oldest item when full, and counts what it lost: one slow
// subscriber never slows the publisher.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <vector>

#include "core/mutex.h"
#include "daemon/frame_set_result.h"

namespace handscan {

using ResultPtr = std::shared_ptr<const FrameSetResult>;

// \context push() from the publisher; pop()/dropped() from the subscriber's thread.
class Subscription {
 public:
  explicit Subscription(size_t capacity) : capacity_(capacity) {}
  void push(const ResultPtr& r);
  // Waits up to `timeout` for the next result; false on timeout or when closed and empty.
  bool pop(ResultPtr* out, std::chrono::milliseconds timeout);
  void close();
  uint64_t dropped() const;
  bool closed() const;

 private:
  const size_t capacity_;
  mutable Mutex mutex_;
  std::condition_variable ready_;
  std::deque<ResultPtr> queue_ ABSL_GUARDED_BY(mutex_);
  uint64_t dropped_ ABSL_GUARDED_BY(mutex_) = 0;
  bool closed_ ABSL_GUARDED_BY(mutex_) = false;
};

// \context publish() from one thread (the graph's output node); subscribe/unsubscribe from
// any thread.
class ResultBus {
 public:
  std::shared_ptr<Subscription> subscribe(size_t capacity);
  void unsubscribe(const std::shared_ptr<Subscription>& s);
  void publish(const ResultPtr& r);
  void closeAll();
  size_t subscribers() const;
  // Results the subscribers lost, those gone included.
  uint64_t dropped() const;

 private:
  mutable Mutex mutex_;
  std::vector<std::shared_ptr<Subscription>> subs_ ABSL_GUARDED_BY(mutex_);
  uint64_t dropped_gone_ ABSL_GUARDED_BY(mutex_) = 0;
};

}  // namespace handscan
