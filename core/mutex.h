// A mutex the compiler can reason about. Clang's thread-safety analysis (-Wthread-safety, an
// error in the clang builds: make tsan, make asan, make fuzz) checks that state marked
// ABSL_GUARDED_BY(m) is touched only with m held, and that a function marked
// ABSL_EXCLUSIVE_LOCKS_REQUIRED(m) is called with it held (Abseil's annotation macros, from
// gRPC's own dependency). libstdc++'s std::mutex carries no annotations, so the daemon, the
// service and the store use handscan::Mutex and MutexLock. Other compilers see std::mutex.
//
// The analysis does not see into a condition variable's wait: a predicate that reads guarded
// state is written `[&]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(m) { ... }`; MutexLock::wait holds m
// around it, as std::condition_variable does.
#pragma once

#include <absl/base/thread_annotations.h>

#include <chrono>
#include <condition_variable>
#include <mutex>

namespace handscan {

class ABSL_LOCKABLE Mutex {
 public:
  void lock() ABSL_EXCLUSIVE_LOCK_FUNCTION() { m_.lock(); }
  void unlock() ABSL_UNLOCK_FUNCTION() { m_.unlock(); }
  bool try_lock() ABSL_EXCLUSIVE_TRYLOCK_FUNCTION(true) { return m_.try_lock(); }
  // For std::condition_variable (through MutexLock).
  std::mutex& native() { return m_; }

 private:
  std::mutex m_;
};

// Holds a Mutex for its scope (std::unique_lock underneath, so that it can wait on a
// std::condition_variable, and be released early).
class ABSL_SCOPED_LOCKABLE MutexLock {
 public:
  explicit MutexLock(Mutex& m) ABSL_EXCLUSIVE_LOCK_FUNCTION(m) : lock_(m.native()) {}
  // Takes over a mutex already held (after a successful try_lock()).
  MutexLock(Mutex& m, std::adopt_lock_t) ABSL_EXCLUSIVE_LOCKS_REQUIRED(m)
      : lock_(m.native(), std::adopt_lock) {}
  ~MutexLock() ABSL_UNLOCK_FUNCTION() {}
  MutexLock(const MutexLock&) = delete;
  MutexLock& operator=(const MutexLock&) = delete;

  void unlock() ABSL_UNLOCK_FUNCTION() { lock_.unlock(); }
  void lock() ABSL_EXCLUSIVE_LOCK_FUNCTION() { lock_.lock(); }

  // The mutex is released while waiting and held again when these return.
  template <class Predicate>
  void wait(std::condition_variable& cv, Predicate pred) {
    cv.wait(lock_, pred);
  }
  template <class Rep, class Period, class Predicate>
  bool waitFor(std::condition_variable& cv, const std::chrono::duration<Rep, Period>& d,
               Predicate pred) {
    return cv.wait_for(lock_, d, pred);
  }
  template <class Rep, class Period>
  std::cv_status waitFor(std::condition_variable& cv, const std::chrono::duration<Rep, Period>& d) {
    return cv.wait_for(lock_, d);
  }

 private:
  std::unique_lock<std::mutex> lock_;
};

}  // namespace handscan
