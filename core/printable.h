// A string from outside (an RPC field, a file name, metadata) as an error message or a terminal
// may show it: control bytes and non-ASCII bytes as \xNN, cut after `max` bytes with the full
// length said, so that an echoed value can neither clear the reader's screen nor flood the log.
#pragma once

#include <cstdio>
#include <string>

namespace handscan {

inline std::string printable(const std::string& s, size_t max = 80) {
  std::string out;
  for (size_t i = 0; i < s.size() && i < max; ++i) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    if (c >= 0x20 && c < 0x7f && c != '\\') {
      out += static_cast<char>(c);
    } else {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\x%02x", c);
      out += buf;
    }
  }
  if (s.size() > max) out += "... (" + std::to_string(s.size()) + " bytes)";
  return out;
}

}  // namespace handscan
