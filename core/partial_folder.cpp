#include "core/partial_folder.h"

#include <fcntl.h>
#include <signal.h>
#include <unistd.h>

#include <cerrno>
#include <mutex>
#include <stdexcept>
#include <thread>
#include <vector>

namespace handscan {
namespace fs = std::filesystem;
namespace {

// The live partial folders of this process and the SIGINT/SIGTERM watcher. The handler only
// writes the signal number to a pipe (async-signal-safe); the watcher thread does the removal.
struct Watcher {
  std::mutex mutex;
  std::vector<fs::path> live;
  pid_t owner = 0;  // the process whose watcher thread runs (a forked child starts its own)
  int users = 0;
  struct sigaction old_int {
  }, old_term{};
  bool int_installed = false, term_installed = false;
};

Watcher& watcher() {
  static Watcher* w = new Watcher;  // never destroyed: the watcher thread outlives main()
  return *w;
}

int g_signal_pipe[2] = {-1, -1};

extern "C" void onTerminatingSignal(int sig) {
  const unsigned char b = static_cast<unsigned char>(sig);
  [[maybe_unused]] const ssize_t n = ::write(g_signal_pipe[1], &b, 1);
}

void watchSignals() {
  for (;;) {
    unsigned char sig = 0;
    const ssize_t n = ::read(g_signal_pipe[0], &sig, 1);
    if (n < 0 && errno == EINTR) continue;
    if (n != 1) return;
    Watcher& w = watcher();
    std::vector<fs::path> live;
    {
      std::lock_guard<std::mutex> lock(w.mutex);
      live = w.live;
    }
    // Twice: a writer thread may have created a file between the walk and the rmdir.
    for (int pass = 0; pass < 2; ++pass)
      for (const auto& p : live) {
        std::error_code ec;
        fs::remove_all(p, ec);
      }
    ::signal(sig, SIG_DFL);
    ::raise(sig);
    ::_exit(128 + sig);
  }
}

void install(int sig, struct sigaction* old, bool* installed) {
  struct sigaction now {};
  ::sigaction(sig, nullptr, old);
  if (old->sa_handler == SIG_IGN) return;  // e.g. started with nohup: stay ignored
  now.sa_handler = onTerminatingSignal;
  sigemptyset(&now.sa_mask);
  ::sigaction(sig, &now, nullptr);
  *installed = true;
}

void enlist(const fs::path& p) {
  Watcher& w = watcher();
  std::lock_guard<std::mutex> lock(w.mutex);
  if (w.owner != ::getpid()) {
    // First use, or a child forked after it: fork copies no thread, so it needs its own.
    if (w.owner != 0) {
      ::close(g_signal_pipe[0]);
      ::close(g_signal_pipe[1]);
      w.users = 0;
      w.live.clear();
    }
    if (::pipe2(g_signal_pipe, O_CLOEXEC) != 0)
      throw std::runtime_error("cannot create the signal pipe for " + p.string());
    std::thread(watchSignals).detach();
    w.owner = ::getpid();
  }
  if (w.users++ == 0) {
    install(SIGINT, &w.old_int, &w.int_installed);
    install(SIGTERM, &w.old_term, &w.term_installed);
  }
  w.live.push_back(p);
}

void discharge(const fs::path& p) {
  Watcher& w = watcher();
  std::lock_guard<std::mutex> lock(w.mutex);
  std::erase(w.live, p);
  if (--w.users == 0) {
    if (w.int_installed) ::sigaction(SIGINT, &w.old_int, nullptr);
    if (w.term_installed) ::sigaction(SIGTERM, &w.old_term, nullptr);
    w.int_installed = w.term_installed = false;
  }
}

// `out` without a trailing separator; rejects names that cannot have a sibling.
fs::path normalised(const fs::path& out, const std::string& option) {
  fs::path o = out.lexically_normal();
  if (!o.has_filename()) o = o.parent_path();
  const std::string name = o.filename().string();
  if (name.empty() || name == "." || name == "..")
    throw std::invalid_argument(option + ": expected a folder name (got '" + out.string() + "')");
  return o;
}

}  // namespace

fs::path PartialFolder::partialPath(const fs::path& out, long pid) {
  const fs::path o = normalised(out, "folder");
  return o.parent_path() / (o.filename().string() + ".partial-" + std::to_string(pid));
}

int PartialFolder::removeStale(const fs::path& out) {
  const fs::path o = normalised(out, "folder");
  const fs::path parent = o.parent_path().empty() ? fs::path(".") : o.parent_path();
  const std::string prefix = o.filename().string() + ".partial-";
  std::error_code ec;
  if (!fs::is_directory(parent, ec)) return 0;
  int removed = 0;
  for (const auto& e : fs::directory_iterator(parent, ec)) {
    const std::string name = e.path().filename().string();
    if (name.size() <= prefix.size() || name.compare(0, prefix.size(), prefix) != 0) continue;
    const std::string digits = name.substr(prefix.size());
    if (digits.find_first_not_of("0123456789") != std::string::npos || digits.size() > 9) continue;
    const long pid = std::stol(digits);
    // Our own pid: a folder of an earlier process that had it. ESRCH: nobody has it now.
    const bool dead =
        pid == ::getpid() || (::kill(static_cast<pid_t>(pid), 0) != 0 && errno == ESRCH);
    if (!dead) continue;
    std::error_code rm;
    fs::remove_all(e.path(), rm);
    removed += !rm;
  }
  return removed;
}

PartialFolder::PartialFolder(fs::path out, bool force, std::string option)
    : out_(normalised(out, option)), force_(force) {
  if (fs::exists(out_) && !force_)
    throw std::invalid_argument(option + ": " + out_.string() +
                                " exists; choose another folder or pass --force to replace it");
  removeStale(out_);
  partial_ = partialPath(out_, ::getpid());
  std::error_code ec;
  fs::remove_all(partial_, ec);
  fs::create_directories(partial_, ec);
  if (ec) throw std::runtime_error(partial_.string() + ": cannot create (" + ec.message() + ")");
  enlist(partial_);
}

PartialFolder::~PartialFolder() {
  if (committed_) return;
  std::error_code ec;
  fs::remove_all(partial_, ec);
  discharge(partial_);
}

void PartialFolder::commit() {
  if (committed_) return;
  if (fs::exists(out_)) {
    if (!force_)
      throw std::runtime_error(out_.string() + ": appeared while writing; the result stays in " +
                               partial_.string());
    fs::remove_all(out_);
  }
  fs::rename(partial_, out_);
  committed_ = true;
  discharge(partial_);
}

}  // namespace handscan
