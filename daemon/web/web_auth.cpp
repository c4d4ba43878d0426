#include "daemon/web/web_auth.h"

#include <sys/random.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <stdexcept>

namespace handscan::web {

std::string randomHex32() {
  unsigned char bytes[32];
  size_t got = 0;
  while (got < sizeof bytes) {
    const ssize_t n = ::getrandom(bytes + got, sizeof bytes - got, 0);
    if (n < 0) {
      if (errno == EINTR) continue;
      throw std::runtime_error(std::string("getrandom: ") + std::strerror(errno));
    }
    got += static_cast<size_t>(n);
  }
  static const char kHex[] = "0123456789abcdef";
  std::string s(64, '0');
  for (size_t i = 0; i < sizeof bytes; ++i) {
    s[2 * i] = kHex[bytes[i] >> 4];
    s[2 * i + 1] = kHex[bytes[i] & 15];
  }
  return s;
}

bool equalConstantTime(const std::string& a, const std::string& b) {
  if (a.size() != b.size()) return false;
  unsigned char d = 0;
  for (size_t i = 0; i < a.size(); ++i)
    d |= static_cast<unsigned char>(a[i]) ^ static_cast<unsigned char>(b[i]);
  return d == 0;
}

std::string cookieValue(const std::string& header, const std::string& name) {
  size_t i = 0;
  while (i < header.size()) {
    while (i < header.size() && (header[i] == ' ' || header[i] == ';'))
      ++i;
    const size_t end = std::min(header.find(';', i), header.size());
    const std::string item = header.substr(i, end - i);
    const size_t eq = item.find('=');
    if (eq != std::string::npos && item.compare(0, eq, name) == 0 && eq == name.size())
      return item.substr(eq + 1);
    i = end + 1;
  }
  return {};
}

std::string WebSessions::open(const service::Caller& who, const std::string& token,
                              Clock::time_point now) {
  std::string id = randomHex32();
  MutexLock lock(mutex_);
  while (entries_.size() >= kMaxSessions) {
    auto oldest = std::min_element(
        entries_.begin(), entries_.end(),
        [](const auto& a, const auto& b) { return a.second.used < b.second.used; });
    entries_.erase(oldest);
  }
  entries_[id] = Entry{SignedIn{who, token, randomHex32()}, now};
  return id;
}

std::optional<SignedIn> WebSessions::find(const std::string& id, Clock::time_point now) {
  if (id.size() != 64) return std::nullopt;
  MutexLock lock(mutex_);
  const auto it = entries_.find(id);
  if (it == entries_.end()) return std::nullopt;
  if (now - it->second.used > kIdle) {
    entries_.erase(it);
    return std::nullopt;
  }
  it->second.used = now;
  return it->second.who;
}

void WebSessions::close(const std::string& id) {
  MutexLock lock(mutex_);
  entries_.erase(id);
}

size_t WebSessions::size() const {
  MutexLock lock(mutex_);
  return entries_.size();
}

SignInBrake::Clock::duration SignInBrake::delay(const std::string& address,
                                                Clock::time_point now) const {
  MutexLock lock(mutex_);
  const auto it = entries_.find(address);
  if (it == entries_.end() || now - it->second.last > kForget) return Clock::duration::zero();
  return it->second.failures >= kFree ? Clock::duration(kDelay) : Clock::duration::zero();
}

void SignInBrake::failed(const std::string& address, Clock::time_point now) {
  MutexLock lock(mutex_);
  auto it = entries_.find(address);
  if (it == entries_.end()) {
    while (entries_.size() >= kMaxAddresses) {
      auto oldest = std::min_element(
          entries_.begin(), entries_.end(),
          [](const auto& a, const auto& b) { return a.second.last < b.second.last; });
      entries_.erase(oldest);
    }
    it = entries_.emplace(address, Entry{}).first;
  } else if (now - it->second.last > kForget) {
    it->second.failures = 0;
  }
  ++it->second.failures;
  it->second.last = now;
}

void SignInBrake::succeeded(const std::string& address) {
  MutexLock lock(mutex_);
  entries_.erase(address);
}

}  // namespace handscan::web
