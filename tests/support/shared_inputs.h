// Inputs that every test of a suite reads and none writes (a rendered clip, its processed
// recording), made once per ctest run instead of once per test process.
//
// ctest runs each gtest case in its own process, so a suite's SetUpTestSuite runs once per
// test. `handscan_gtest(... INPUTS <Suite>.Inputs)` (tests/CMakeLists.txt) adds a fixture test
// that runs the suite's `Inputs` case first with HANDSCAN_TEST_INPUTS=<folder> and
// HANDSCAN_TEST_INPUTS_MAKE=1: it makes the inputs there and marks them complete. Every other
// case of the suite requires that fixture and finds them made; ctest's cleanup test removes the
// folder. A case run by hand (no variable), or one whose fixture failed, makes its own copy in a
// temporary folder that it removes at exit, so a failed set-up is never read as a made one.
#pragma once

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <system_error>

namespace handscan::testing {

class SharedInputs {
 public:
  // `name` names the suite's folder under HANDSCAN_TEST_INPUTS (or in /tmp).
  explicit SharedInputs(const std::string& name) : name_(name) {}
  ~SharedInputs() {
    std::error_code ec;
    if (owned_) std::filesystem::remove_all(dir_, ec);
  }
  SharedInputs(const SharedInputs&) = delete;
  SharedInputs& operator=(const SharedInputs&) = delete;

  // Chooses the folder and calls `make(folder)` unless complete inputs are already there. Call
  // from SetUpTestSuite; `make` may use ASSERT_*, and a fatal failure leaves nothing marked
  // complete.
  template <class Make>
  void prepare(Make&& make) {
    namespace fs = std::filesystem;
    const char* shared = std::getenv("HANDSCAN_TEST_INPUTS");
    const bool maker = shared && std::getenv("HANDSCAN_TEST_INPUTS_MAKE");
    if (shared && !maker && fs::exists(fs::path(shared) / name_ / kComplete)) {
      dir_ = fs::path(shared) / name_;
      return;
    }
    if (maker) {
      dir_ = fs::path(shared) / name_;
    } else {
      dir_ = fs::temp_directory_path() / (name_ + "_" + std::to_string(::getpid()));
      owned_ = true;
    }
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    make(dir_);
    if (::testing::Test::HasFatalFailure()) return;
    std::ofstream(dir_ / kComplete) << "complete\n";
  }

  // The folder, valid after prepare().
  const std::filesystem::path& dir() const { return dir_; }
  // Whether prepare() made or found complete inputs (for the suite's `Inputs` case).
  bool complete() const { return std::filesystem::exists(dir_ / kComplete); }

 private:
  static constexpr const char* kComplete = ".complete";
  std::string name_;
  std::filesystem::path dir_;
  bool owned_ = false;
};

}  // namespace handscan::testing
