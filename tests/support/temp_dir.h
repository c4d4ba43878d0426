// A temporary folder that removes itself: `/tmp/<name>_<pid>_<n>`, empty when made (a folder
// left by an earlier process of the same pid is removed first), removed with all it holds when
// the object goes. And a suite's folder, `/tmp/<name>_<pid>`, that its cases share and its
// TearDownTestSuite removes.
#pragma once

#include <unistd.h>

#include <atomic>
#include <filesystem>
#include <string>
#include <system_error>

namespace handscan::testing {

inline std::filesystem::path emptyPidDir(const std::string& name) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / (name + "_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

class TempDir {
 public:
  explicit TempDir(const std::string& name) {
    static std::atomic<int> n{0};
    path_ = std::filesystem::temp_directory_path() /
            (name + "_" + std::to_string(::getpid()) + "_" + std::to_string(n++));
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;  // a test that failed half-way may have left a read-only file
    std::filesystem::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;

  const std::filesystem::path& path() const { return path_; }
  std::filesystem::path operator/(const std::string& child) const { return path_ / child; }
  operator const std::filesystem::path&() const { return path_; }  // NOLINT: reads as a path

 private:
  std::filesystem::path path_;
};

}  // namespace handscan::testing
