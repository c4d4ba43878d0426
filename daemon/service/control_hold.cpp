#include "daemon/service/control_hold.h"

#include "daemon/service/requests.h"

namespace handscan::service {

void ControlHold::set(const std::string& who, bool explicit_hold, int64_t now_unix_ns) {
  if (who != holder_) since_unix_ns_ = who.empty() ? 0 : now_unix_ns;
  holder_ = who;
  explicit_ = explicit_hold;
}

void ControlHold::require(const std::string& who, int64_t now_unix_ns) {
  if (holder_.empty()) {
    set(who, false, now_unix_ns);
    return;
  }
  if (holder_ != who)
    throw ServiceError(ErrorCode::kFailedPrecondition,
                       "control is held by " + holder_ +
                           "; they can release it (handscanctl control release), or take it "
                           "with force (handscanctl control take --force)");
}

std::string ControlHold::take(const std::string& who, bool force, int64_t now_unix_ns) {
  std::string from;
  if (!holder_.empty() && holder_ != who) {
    if (!force)
      throw ServiceError(ErrorCode::kFailedPrecondition,
                         "control is held by " + holder_ + "; take it with force to override");
    from = holder_;
  }
  set(who, true, now_unix_ns);
  return from;
}

void ControlHold::checkRelease(const std::string& who) const {
  if (!holder_.empty() && holder_ != who)
    throw ServiceError(ErrorCode::kFailedPrecondition,
                       "control is held by " + holder_ + ", not by " + who);
}

void ControlHold::endImplicit(int64_t now_unix_ns) {
  if (!explicit_) set("", false, now_unix_ns);
}

}  // namespace handscan::service
