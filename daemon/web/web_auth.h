// Who may see the web page and who may drive the rig from it (docs/web.md): the sign-in
// sessions behind the page's cookie and the brake on repeated wrong tokens. Pure bookkeeping,
// no HTTP: WebPage calls it, tests/unit/web tests it.
//
// A sign-in gives a random session id (the cookie's value, 32 bytes as hex) and a random CSRF
// token that every POST must send back in X-CSRF-Token. The session keeps the token it was opened
// with, so a token revoked from service.tokens ends its sessions at their next request.
#pragma once

#include <chrono>
#include <cstdint>
#include <map>
#include <optional>
#include <string>

#include "core/mutex.h"
#include "daemon/service/tokens.h"

namespace handscan::web {

// 32 random bytes from the kernel, as 64 hex characters.
std::string randomHex32();

// A's and B's equality in a time that does not depend on where they differ.
bool equalConstantTime(const std::string& a, const std::string& b);

// The value of cookie `name` in a Cookie header ("a=1; b=2"), empty when absent.
std::string cookieValue(const std::string& header, const std::string& name);

struct SignedIn {
  service::Caller caller;
  std::string token;  // what the caller signed in with (empty without tokens)
  std::string csrf;
};

// \context \threadsafe: one mutex over the table.
class WebSessions {
 public:
  using Clock = std::chrono::steady_clock;
  static constexpr auto kIdle = std::chrono::hours(12);  // a session unused this long ends
  static constexpr size_t kMaxSessions = 1024;           // the oldest ends beyond this

  // Opens a session for `who`; returns its id.
  std::string open(const service::Caller& who, const std::string& token, Clock::time_point now);
  // The session of `id`, refreshed; nullopt when unknown or idle too long.
  std::optional<SignedIn> find(const std::string& id, Clock::time_point now);
  void close(const std::string& id);
  size_t size() const;

 private:
  struct Entry {
    SignedIn who;
    Clock::time_point used;
  };
  mutable Mutex mutex_;
  std::map<std::string, Entry> entries_ ABSL_GUARDED_BY(mutex_);
};

// Wrong tokens from one address: the first kFree failures are answered at once; after that each
// sign-in from the address waits kDelay before it is answered, until kForget passes without a
// failure. Addresses are forgotten beyond kMaxAddresses (the oldest failure first).
// \context \threadsafe.
class SignInBrake {
 public:
  using Clock = std::chrono::steady_clock;
  static constexpr int kFree = 5;
  static constexpr auto kDelay = std::chrono::seconds(2);
  static constexpr auto kForget = std::chrono::minutes(10);
  static constexpr size_t kMaxAddresses = 4096;

  // How long a sign-in from `address` waits now before it is answered.
  Clock::duration delay(const std::string& address, Clock::time_point now) const;
  void failed(const std::string& address, Clock::time_point now);
  void succeeded(const std::string& address);

 private:
  struct Entry {
    int failures = 0;
    Clock::time_point last;
  };
  mutable Mutex mutex_;
  std::map<std::string, Entry> entries_ ABSL_GUARDED_BY(mutex_);
};

}  // namespace handscan::web
