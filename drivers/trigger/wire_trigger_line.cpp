#include "drivers/trigger/wire_trigger_line.h"

#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <stdexcept>

namespace handscan {

WireTriggerLine::WireTriggerLine(std::string path) : path_(std::move(path)) {
  if (path_.size() >= sizeof(sockaddr_un::sun_path))
    throw std::runtime_error("trigger.socket: path too long: " + path_);
  fd_ = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
  if (fd_ < 0)
    throw std::runtime_error(std::string("trigger wire: socket: ") + std::strerror(errno));
}

WireTriggerLine::~WireTriggerLine() {
  if (fd_ >= 0) ::close(fd_);
}

std::string WireTriggerLine::unready() const {
  struct stat st {};
  if (::stat(path_.c_str(), &st) != 0)
    return "trigger.socket: " + path_ + ": " + std::strerror(errno) +
           " (is `handscan simrig` running?)";
  if (!S_ISSOCK(st.st_mode)) return "trigger.socket: " + path_ + ": not a socket";
  return "";
}

void WireTriggerLine::pulse(const TriggerPulse& p) {
  WirePulse w;
  w.projector = p.projector ? 1 : 0;
  w.seq = p.seq;
  w.time_ns = p.time_ns;
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  std::memcpy(addr.sun_path, path_.c_str(), path_.size() + 1);
  if (::sendto(fd_, &w, sizeof w, MSG_DONTWAIT, reinterpret_cast<sockaddr*>(&addr), sizeof addr) !=
      static_cast<ssize_t>(sizeof w))
    ++failed_;
}

}  // namespace handscan
