// Option checks for the command lines of handscand and handscan (CLI11), whose messages name
// the value as given: CLI11's own PositiveNumber prints its range up to DBL_MAX, 300 digits.
// Exit codes of every program: 0 done, 1 failed, 2 bad usage or input.
#pragma once

#include <CLI/CLI.hpp>
#include <cmath>
#include <string>

namespace handscan::cli {

inline constexpr int kExitFailed = 1;
inline constexpr int kExitUsage = 2;

// A number above 0 ("expected a number > 0 (got '0')").
inline CLI::Validator positive() {
  return CLI::Validator(
      [](std::string& s) -> std::string {
        try {
          size_t used = 0;
          const double v = std::stod(s, &used);
          if (used == s.size() && std::isfinite(v) && v > 0) return "";
        } catch (const std::exception&) {
        }
        return "expected a number > 0 (got '" + s + "')";
      },
      "> 0");
}

// A whole number >= 0 ("expected a whole number >= 0 (got '-5')").
inline CLI::Validator count() {
  return CLI::Validator(
      [](std::string& s) -> std::string {
        const bool digits = !s.empty() && s.find_first_not_of("0123456789") == std::string::npos;
        return digits ? "" : "expected a whole number >= 0 (got '" + s + "')";
      },
      ">= 0");
}

// CLI11's usage errors (parse and validation) as exit code 2, its help as 0.
inline int exitCode(const CLI::App& app, const CLI::Error& e) {
  const int code = app.exit(e);
  return code == 0 ? 0 : kExitUsage;
}

}  // namespace handscan::cli
