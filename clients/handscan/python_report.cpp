#include "clients/handscan/python_report.h"

#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>

namespace handscan::cli {

namespace fs = std::filesystem;

fs::path reportPackageDir() {
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    // Installed (cmake --install, any prefix or DESTDIR): <prefix>/bin/handscan beside
    // <prefix>/share/handscan/python/handscan.
    const fs::path installed = exe.parent_path().parent_path() / "share" / "handscan" / "python";
    if (fs::exists(installed / "handscan" / "__init__.py", ec)) return installed;
  }
#ifdef HANDSCAN_PYTHON_SOURCE_DIR
  if (fs::exists(fs::path(HANDSCAN_PYTHON_SOURCE_DIR) / "handscan" / "__init__.py", ec))
    return HANDSCAN_PYTHON_SOURCE_DIR;
#endif
  return {};
}

int runPythonReport(const std::string& module, const std::filesystem::path& arg, bool quiet) {
  std::string pythonpath = reportPackageDir().string();
  if (const char* env = std::getenv("PYTHONPATH"); env && *env) {
    if (!pythonpath.empty()) pythonpath += ':';
    pythonpath += env;
  }
  const pid_t pid = ::fork();
  if (pid < 0) return -1;
  if (pid == 0) {
    if (!pythonpath.empty()) ::setenv("PYTHONPATH", pythonpath.c_str(), 1);
    if (quiet) ::dup2(STDERR_FILENO, STDOUT_FILENO);
    // argv[0] the whole path: from a bare "python3" Python finds its prefix by searching PATH,
    // and a pyenv or venv python3 first on PATH gave Debian's interpreter that one's
    // site-packages, without numpy.
    ::execl("/usr/bin/python3", "/usr/bin/python3", "-m", module.c_str(), arg.c_str(),
            static_cast<char*>(nullptr));
    std::perror("/usr/bin/python3");
    ::_exit(127);
  }
  int status = 0;
  ::waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128;
}

}  // namespace handscan::cli
