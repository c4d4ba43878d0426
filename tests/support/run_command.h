// Runs a command line through the shell for the CLI tests: its exit status and what it printed
// on stdout and on stderr, each kept apart.
#pragma once

#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace handscan::testing {

struct Printed {
  int status = -1;
  std::string out, err;
};

inline std::string readAll(const std::filesystem::path& p) {
  std::ifstream f(p);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

inline Printed run(const std::string& cmd) {
  namespace fs = std::filesystem;
  const fs::path base = fs::temp_directory_path() / ("run_command_" + std::to_string(::getpid()));
  const fs::path out = base.string() + ".out", err = base.string() + ".err";
  const int s = std::system((cmd + " >" + out.string() + " 2>" + err.string()).c_str());
  Printed p{WIFEXITED(s) ? WEXITSTATUS(s) : -1, readAll(out), readAll(err)};
  fs::remove(out);
  fs::remove(err);
  return p;
}

}  // namespace handscan::testing
