// A loader's rejection as a test reads it: the message of the `Error` that `load(path)` throws,
// "" when it loads; the file at `path` is removed either way (another exception passes through).
#pragma once

#include <filesystem>
#include <string>

namespace handscan::testing {

template <typename Error, typename Load>
std::string errorOf(const std::filesystem::path& path, Load load) {
  std::string message;
  try {
    load(path);
  } catch (const Error& e) {
    message = e.what();
  }
  std::filesystem::remove(path);
  return message;
}

}  // namespace handscan::testing
