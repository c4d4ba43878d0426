// Who may change the rig: control is held by one operator at a time (docs/service.md). The
// first changing call takes it when nobody holds it (an implicit hold, for that call or that
// session); takeControl() takes it explicitly until released; a call from anyone else is
// refused naming the holder. Pure rules, no lock: RigController keeps one under its control
// mutex.
#pragma once

#include <cstdint>
#include <string>

namespace handscan::service {

class ControlHold {
 public:
  const std::string& holder() const { return holder_; }  // "" when nobody holds it
  bool explicitHold() const { return explicit_; }
  int64_t sinceUnixNs() const { return since_unix_ns_; }  // when the holder last changed; 0: none

  // `who` holds it from now on ("": nobody); the time changes only with the holder.
  void set(const std::string& who, bool explicit_hold, int64_t now_unix_ns);
  // Throws ServiceError (failed precondition, naming the holder) unless `who` may change
  // things; takes an implicit hold when nobody holds it.
  void require(const std::string& who, int64_t now_unix_ns);
  // takeControl: an explicit hold; from another holder only with `force`. Returns the holder
  // it was taken from ("" when none, or `who` itself).
  std::string take(const std::string& who, bool force, int64_t now_unix_ns);
  // releaseControl: throws unless nobody or `who` holds it.
  void checkRelease(const std::string& who) const;
  // After a call or a session: an implicit hold ends, an explicit one stays.
  void endImplicit(int64_t now_unix_ns);

 private:
  std::string holder_;
  bool explicit_ = false;
  int64_t since_unix_ns_ = 0;
};

}  // namespace handscan::service
