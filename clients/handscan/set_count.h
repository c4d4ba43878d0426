// What the commands that read a recording share: the `--sets N` option, 0 (all) or more (a
// negative count is a usage error, not "all"), a set without frames noted, and their exit status
// on a recording that is not whole.
#pragma once

#include <CLI/CLI.hpp>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>
#include <vector>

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

// A set the recording holds no frames of: listed in `without` as {seq, cause} and said on
// stderr (after a \r over the progress line when stderr is a tty).
inline void noteSetWithoutFrames(const char* command, uint64_t seq, const std::string& cause,
                                 bool tty, nlohmann::json& without) {
  without.push_back({{"seq", seq}, {"cause", cause}});
  std::fprintf(stderr, "%s%s: set %llu has no frames (%s)\n", tty ? "\r" : "", command,
               static_cast<unsigned long long>(seq), cause.c_str());
}

// After the outputs are written: a recording with sets not whole (store::incompleteness) says
// how many and why on stderr and ends the command with exit status 1.
inline void throwIfIncomplete(const char* command, const std::filesystem::path& input,
                              const std::vector<std::string>& incomplete) {
  if (incomplete.empty()) return;
  for (const auto& why : incomplete)
    std::fprintf(stderr, "%s: incomplete: %s\n", command, why.c_str());
  throw std::runtime_error(
      input.string() + ": the recording is incomplete (" + std::to_string(incomplete.size()) +
      (incomplete.size() == 1 ? " cause" : " causes") + " above); what it holds was written");
}

}  // namespace handscan::cli
