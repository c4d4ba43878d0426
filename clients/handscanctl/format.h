// Text for the human output: aligned tables, numbers, times and the proto's enum names in
// lower case (CAMERA_STATE_STREAMING -> streaming).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "handscan/v1/control.pb.h"
#include "handscan/v1/results.pb.h"
#include "handscan/v1/rig.pb.h"

namespace handscan::ctl {

// Columns two spaces apart; a column whose cells are all numbers is right-aligned.
class Table {
 public:
  explicit Table(std::vector<std::string> header) : header_(std::move(header)) {}
  void add(std::vector<std::string> row) { rows_.push_back(std::move(row)); }
  // Each line with `indent` spaces before it and a newline after it.
  std::string render(int indent = 0) const;

 private:
  std::vector<std::string> header_;
  std::vector<std::vector<std::string>> rows_;
};

std::string fixed(double v, int decimals);
std::string number(uint64_t v);
// 12.3 s, 4 min 05 s, 2 h 03 min.
std::string durationText(double seconds);
// Local time, YYYY-MM-DD HH:MM:SS; "-" for 0.
std::string localTime(int64_t unix_ns);

std::string roleName(v1::CameraRole r);
std::string cameraStateName(v1::CameraState s);
std::string sessionStateName(v1::SessionState s);
std::string codecName(v1::Codec c);
std::string checkLevelName(v1::CheckLevel l);  // ok, warn, FAIL
std::string outcomeName(v1::Outcome o);

// Ends a session: finished, failed or interrupted.
bool sessionEnded(v1::SessionState s);

std::string join(const std::vector<std::string>& parts, const std::string& sep);

}  // namespace handscan::ctl
