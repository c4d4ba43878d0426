// Runs a command line through the shell for the CLI tests: its exit status and what it printed
// on stdout and on stderr, each kept apart. And a forked child's exec of a program's argv.
#pragma once

#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

namespace handscan::testing {

// In a forked child: becomes argv[0] run with argv; never returns (exit status 127 when the
// program cannot be run).
[[noreturn]] inline void execArgv(const std::vector<std::string>& argv) {
  std::vector<char*> args;
  for (const auto& a : argv)
    args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  execv(args[0], args.data());
  _exit(127);
}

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

// A program started in the background (no shell), its stdout and stderr each to a file, for
// tests that signal it while it runs.
class Child {
 public:
  explicit Child(const std::vector<std::string>& argv) {
    namespace fs = std::filesystem;
    static int n = 0;
    const fs::path base = fs::temp_directory_path() /
                          ("child_" + std::to_string(::getpid()) + "_" + std::to_string(n++));
    out_ = base.string() + ".out";
    err_ = base.string() + ".err";
    pid_ = ::fork();
    if (pid_ == 0) {
      const int o = ::open(out_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      const int e = ::open(err_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      ::dup2(o, 1);
      ::dup2(e, 2);
      std::vector<char*> args;
      for (const auto& a : argv)
        args.push_back(const_cast<char*>(a.c_str()));
      args.push_back(nullptr);
      ::execv(args[0], args.data());
      ::_exit(127);
    }
  }
  ~Child() {
    if (pid_ > 0 && !waited_) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, nullptr, 0);
    }
    std::error_code ec;
    std::filesystem::remove(out_, ec);
    std::filesystem::remove(err_, ec);
  }
  Child(const Child&) = delete;
  Child& operator=(const Child&) = delete;

  pid_t pid() const { return pid_; }
  void signal(int sig) const { ::kill(pid_, sig); }
  // What stderr holds so far.
  std::string err() const { return readAll(err_); }
  // Waits for it to end: its exit status (128 + the signal when a signal ended it), stdout and
  // stderr. One that runs past `timeout_s` is killed and gives 124 (as timeout(1)): a test of a
  // program that should have ended fails, never hangs.
  Printed wait(int timeout_s = 120) {
    int s = 0;
    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(timeout_s);
    while (::waitpid(pid_, &s, WNOHANG) == 0) {
      if (std::chrono::steady_clock::now() > until) {
        ::kill(pid_, SIGKILL);
        ::waitpid(pid_, &s, 0);
        waited_ = true;
        return {124, readAll(out_),
                readAll(err_) + "\n(killed after " + std::to_string(timeout_s) + " s)"};
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    waited_ = true;
    return {WIFEXITED(s) ? WEXITSTATUS(s) : 128 + WTERMSIG(s), readAll(out_), readAll(err_)};
  }

 private:
  pid_t pid_ = -1;
  bool waited_ = false;
  std::filesystem::path out_, err_;
};

}  // namespace handscan::testing
