// The `--sets N` option of the commands that read a recording: 0 (all) or more. A negative
// count is a usage error, not "all".
#pragma once

#include <CLI/CLI.hpp>
#include <string>

namespace handscan::cli {

inline CLI::Validator setCount() {
  return CLI::Validator(
      [](std::string& v) {
        return !v.empty() && v.find_first_not_of("0123456789") == std::string::npos
                   ? std::string()
                   : "expected a count of sets >= 0, 0 for all (got '" + v + "')";
      },
      "N>=0");
}

}  // namespace handscan::cli
