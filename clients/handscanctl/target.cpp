#include "clients/handscanctl/target.h"

#include <stdexcept>

namespace handscan::ctl {
namespace {

[[noreturn]] void bad(const std::string& text, const std::string& why) {
  throw std::invalid_argument("--target: " + why + " (got '" + text + "')");
}

int parsePort(const std::string& text, const std::string& port) {
  if (port.empty()) bad(text, "expected HOST:PORT, the port is missing");
  if (port.size() > 5 || port.find_first_not_of("0123456789") != std::string::npos)
    bad(text, "expected a port 1..65535 after the last ':'");
  const int p = std::stoi(port);
  if (p < 1 || p > 65535) bad(text, "expected a port 1..65535 after the last ':'");
  return p;
}

bool isHostName(const std::string& host) {
  if (host.empty() || host.size() > 253) return false;
  for (char c : host) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                    c == '-' || c == '.' || c == '_';
    if (!ok) return false;
  }
  return true;
}

}  // namespace

std::string Target::grpcAddress() const {
  if (kind == Kind::kUnix) return "unix:" + path;
  if (host.find(':') != std::string::npos) return "ipv6:[" + host + "]:" + std::to_string(port);
  return "dns:///" + host + ":" + std::to_string(port);
}

Target parseTarget(const std::string& text) {
  Target t;
  t.text = text;
  if (text.empty()) bad(text, "expected unix:PATH or HOST:PORT");
  if (text.rfind("unix:", 0) == 0) {
    t.kind = Target::Kind::kUnix;
    t.path = text.substr(5);
    // unix:///run/x.sock is gRPC's spelling of unix:/run/x.sock.
    if (t.path.rfind("//", 0) == 0) {
      t.path = t.path.substr(2);
      if (t.path.empty() || t.path[0] != '/') bad(text, "expected unix:///ABSOLUTE/PATH");
    }
    if (t.path.empty()) bad(text, "expected unix:PATH, the path is missing");
    return t;
  }
  if (text[0] == '/' || text[0] == '.')
    bad(text, "expected unix:PATH or HOST:PORT; a socket path needs unix: (unix:" + text + ")");
  if (text.find("://") != std::string::npos)
    bad(text, "expected unix:PATH or HOST:PORT, no scheme (TCP targets are always TLS)");
  t.kind = Target::Kind::kTcp;
  if (text[0] == '[') {
    const auto close = text.find(']');
    if (close == std::string::npos) bad(text, "expected [IPV6]:PORT, the ']' is missing");
    t.host = text.substr(1, close - 1);
    if (t.host.empty() ||
        t.host.find_first_not_of("0123456789abcdefABCDEF:.") != std::string::npos ||
        t.host.find(':') == std::string::npos)
      bad(text, "expected an IPv6 address between '[' and ']'");
    if (close + 1 >= text.size() || text[close + 1] != ':')
      bad(text, "expected [IPV6]:PORT, the port is missing");
    t.port = parsePort(text, text.substr(close + 2));
    return t;
  }
  const auto colon = text.rfind(':');
  if (colon == std::string::npos) bad(text, "expected HOST:PORT, the port is missing");
  if (text.find(':') != colon)
    bad(text, "expected HOST:PORT; an IPv6 address needs brackets, [::1]:PORT");
  t.host = text.substr(0, colon);
  if (!isHostName(t.host)) bad(text, "expected a host name or address before ':'");
  t.port = parsePort(text, text.substr(colon + 1));
  return t;
}

}  // namespace handscan::ctl
