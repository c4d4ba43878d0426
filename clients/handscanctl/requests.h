// What the command lines become: the requests, checked before anything is sent (a rejected
// command line sends nothing). Errors are std::invalid_argument naming the option and the
// value.
#pragma once

#include <CLI/CLI.hpp>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "handscan/v1/control.pb.h"
#include "handscan/v1/results.pb.h"

namespace handscan::ctl {

inline constexpr double kUnset = std::numeric_limits<double>::quiet_NaN();

// A number >= 0 ("expected a number >= 0 (got '-1')").
CLI::Validator nonNegative();
// A finite number ("expected a number (got 'x')").
CLI::Validator finite();

struct SessionStartArgs {
  std::string name;
  double rate_hz = kUnset;  // --rate
  bool manual = false;
  uint64_t frames = 0;
  double duration_s = 0;
  bool raw = false;
  std::string codec;  // raw | lz4, empty: the configuration's
  std::vector<std::string> stages;
  std::string projector;          // off | always | strobed | every:N
  std::vector<std::string> meta;  // KEY=VALUE
  std::string purpose, subject, notes;
};
v1::StartSessionRequest startSessionRequest(const SessionStartArgs& a);

// "every:4" -> PROJECTOR_MODE_EVERY_NTH, 4.
void parseProjector(const std::string& text, v1::StartSessionRequest* req);

struct SettingsArgs {
  double exposure_us = kUnset, gain_db = kUnset, wb_red = kUnset, wb_blue = kUnset;
  std::string role;  // marker | scanner, empty: any
  std::vector<std::string> cameras;
};
v1::SetCameraSettingsRequest settingsRequest(const SettingsArgs& a);

// markers, segments, oneshot, cameras.
std::vector<v1::Component> parseComponents(const std::vector<std::string>& names);

}  // namespace handscan::ctl
