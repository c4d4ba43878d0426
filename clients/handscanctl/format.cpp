#include "clients/handscanctl/format.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <ctime>

namespace handscan::ctl {
namespace {

bool isNumber(const std::string& s) {
  if (s.empty() || s == "-") return true;
  char* end = nullptr;
  std::strtod(s.c_str(), &end);
  // A unit after the number (12.3 ms, 4/5) still reads as a number column.
  return end != s.c_str() && (*end == 0 || *end == ' ' || *end == '/' || *end == '%');
}

std::string lowerSuffix(const std::string& full, const std::string& prefix) {
  std::string s = full.rfind(prefix, 0) == 0 ? full.substr(prefix.size()) : full;
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) {
    return c == '_' ? '-' : static_cast<char>(std::tolower(c));
  });
  return s.empty() ? "?" : s;
}

}  // namespace

std::string Table::render(int indent) const {
  const size_t n = header_.size();
  std::vector<size_t> width(n, 0);
  std::vector<bool> right(n, true);
  for (size_t c = 0; c < n; ++c)
    width[c] = header_[c].size();
  for (const auto& r : rows_)
    for (size_t c = 0; c < n && c < r.size(); ++c) {
      width[c] = std::max(width[c], r[c].size());
      if (!isNumber(r[c])) right[c] = false;
    }
  if (rows_.empty()) std::fill(right.begin(), right.end(), false);
  std::string out;
  auto line = [&](const std::vector<std::string>& cells) {
    std::string l(static_cast<size_t>(indent), ' ');
    for (size_t c = 0; c < n; ++c) {
      const std::string cell = c < cells.size() ? cells[c] : "";
      const std::string pad(width[c] - std::min(width[c], cell.size()), ' ');
      if (c > 0) l += "  ";
      l += right[c] ? pad + cell : (c + 1 == n ? cell : cell + pad);
    }
    out += l + "\n";
  };
  line(header_);
  for (const auto& r : rows_)
    line(r);
  return out;
}

std::string fixed(double v, int decimals) {
  char b[64];
  std::snprintf(b, sizeof b, "%.*f", decimals, v);
  return b;
}

std::string number(uint64_t v) {
  return std::to_string(v);
}

std::string durationText(double s) {
  char b[64];
  if (s < 60) {
    std::snprintf(b, sizeof b, "%.1f s", s);
  } else if (s < 3600) {
    const long t = std::lround(s);
    std::snprintf(b, sizeof b, "%ld min %02ld s", t / 60, t % 60);
  } else {
    const long t = std::lround(s / 60);
    std::snprintf(b, sizeof b, "%ld h %02ld min", t / 60, t % 60);
  }
  return b;
}

std::string localTime(int64_t unix_ns) {
  if (unix_ns <= 0) return "-";
  const std::time_t t = static_cast<std::time_t>(unix_ns / 1000000000);
  std::tm tm{};
  localtime_r(&t, &tm);
  char b[32];
  std::strftime(b, sizeof b, "%Y-%m-%d %H:%M:%S", &tm);
  return b;
}

std::string roleName(v1::CameraRole r) {
  return lowerSuffix(v1::CameraRole_Name(r), "CAMERA_ROLE_");
}
std::string cameraStateName(v1::CameraState s) {
  return lowerSuffix(v1::CameraState_Name(s), "CAMERA_STATE_");
}
std::string sessionStateName(v1::SessionState s) {
  return lowerSuffix(v1::SessionState_Name(s), "SESSION_STATE_");
}
std::string codecName(v1::Codec c) {
  return lowerSuffix(v1::Codec_Name(c), "CODEC_");
}
std::string checkLevelName(v1::CheckLevel l) {
  if (l == v1::CHECK_LEVEL_FAIL) return "FAIL";
  return lowerSuffix(v1::CheckLevel_Name(l), "CHECK_LEVEL_");
}
std::string outcomeName(v1::Outcome o) {
  return lowerSuffix(v1::Outcome_Name(o), "OUTCOME_");
}

bool sessionEnded(v1::SessionState s) {
  return s == v1::SESSION_STATE_FINISHED || s == v1::SESSION_STATE_FAILED ||
         s == v1::SESSION_STATE_INTERRUPTED;
}

std::string join(const std::vector<std::string>& parts, const std::string& sep) {
  std::string s;
  for (size_t i = 0; i < parts.size(); ++i)
    s += (i ? sep : "") + parts[i];
  return s;
}

}  // namespace handscan::ctl
