#include "daemon/result_bus.h"

#include <algorithm>

namespace handscan {

void Subscription::push(const ResultPtr& r) {
  {
    MutexLock lock(mutex_);
    if (closed_) return;
    if (queue_.size() >= capacity_) {
      queue_.pop_front();
      ++dropped_;
    }
    queue_.push_back(r);
  }
  ready_.notify_one();
}

bool Subscription::pop(ResultPtr* out, std::chrono::milliseconds timeout) {
  MutexLock lock(mutex_);
  if (!lock.waitFor(ready_, timeout, [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex_) {
        return !queue_.empty() || closed_;
      }))
    return false;
  if (queue_.empty()) return false;
  *out = std::move(queue_.front());
  queue_.pop_front();
  return true;
}

void Subscription::close() {
  {
    MutexLock lock(mutex_);
    closed_ = true;
  }
  ready_.notify_all();
}

uint64_t Subscription::dropped() const {
  MutexLock lock(mutex_);
  return dropped_;
}

bool Subscription::closed() const {
  MutexLock lock(mutex_);
  return closed_;
}

std::shared_ptr<Subscription> ResultBus::subscribe(size_t capacity) {
  auto s = std::make_shared<Subscription>(capacity);
  MutexLock lock(mutex_);
  subs_.push_back(s);
  return s;
}

void ResultBus::unsubscribe(const std::shared_ptr<Subscription>& s) {
  MutexLock lock(mutex_);
  const auto it = std::remove(subs_.begin(), subs_.end(), s);
  if (it != subs_.end()) dropped_gone_ += s->dropped();
  subs_.erase(it, subs_.end());
}

uint64_t ResultBus::dropped() const {
  MutexLock lock(mutex_);
  uint64_t n = dropped_gone_;
  for (const auto& s : subs_)
    n += s->dropped();
  return n;
}

void ResultBus::publish(const ResultPtr& r) {
  std::vector<std::shared_ptr<Subscription>> subs;
  {
    MutexLock lock(mutex_);
    subs = subs_;
  }
  for (auto& s : subs)
    s->push(r);
}

void ResultBus::closeAll() {
  MutexLock lock(mutex_);
  for (auto& s : subs_)
    s->close();
}

size_t ResultBus::subscribers() const {
  MutexLock lock(mutex_);
  return subs_.size();
}

}  // namespace handscan
