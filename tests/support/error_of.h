// Refusals as tests read them: the message of the `Error` that a loader throws for a file (the
// file removed after), and a call expected to throw an `Error` whose message holds a part.
#pragma once

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <string>

namespace handscan::testing {

// The message of the `Error` that `load(path)` throws, "" when it loads; the file at `path` is
// removed either way (another exception passes through).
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

// Expects f() to throw an `Error` whose message holds `part`; a failure saying `accepted` when
// it throws nothing (the failures name this file: the caller's test names the case).
template <typename Error, typename F>
void expectThrowsWith(F&& f, const std::string& part, const std::string& accepted) {
  try {
    f();
    ADD_FAILURE() << accepted;
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), ::testing::HasSubstr(part));
  }
}

}  // namespace handscan::testing
