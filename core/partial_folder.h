// An output folder that appears only when complete: the work goes into `<out>.partial-<pid>`
// beside it, renamed to `<out>` by commit(). Used by every offline writer of a folder
// (`handscan sim generate`, `handscan process`, `handscan export`), so none of them leaves a
// half result under the requested name:
//   * an existing `<out>` is refused (std::invalid_argument naming the option) unless forced,
//     and a forced one is replaced only at commit(), so a failed run keeps it as it was;
//   * `<out>.partial-<pid>` folders whose process is gone (a kill -9, a power cut) are removed
//     when the next run starts;
//   * the partial folder goes when the object is destroyed uncommitted (an exception), and on
//     SIGINT or SIGTERM: the handler only writes to a pipe, a watcher thread removes every live
//     partial folder of the process and then ends it with the signal's default action.
#pragma once

#include <filesystem>
#include <string>

namespace handscan {

// \context Not thread-safe itself; the signal watcher it registers with is.
class PartialFolder {
 public:
  // `option` names the setting in messages ("--out"). Throws std::invalid_argument when `out`
  // exists and `force` is false, std::runtime_error (naming the folder) when the partial folder
  // cannot be created.
  PartialFolder(std::filesystem::path out, bool force, std::string option = "--out");
  ~PartialFolder();
  PartialFolder(const PartialFolder&) = delete;
  PartialFolder& operator=(const PartialFolder&) = delete;

  // Where to write until commit().
  const std::filesystem::path& path() const { return partial_; }
  // The final name.
  const std::filesystem::path& out() const { return out_; }
  // Renames the partial folder to out() (removing a forced, existing out() first).
  void commit();

  // `<out>.partial-<pid>` for `out` (a trailing slash ignored).
  static std::filesystem::path partialPath(const std::filesystem::path& out, long pid);
  // Removes `<out>.partial-<pid>` folders whose process no longer runs; returns how many.
  static int removeStale(const std::filesystem::path& out);

 private:
  std::filesystem::path out_;
  std::filesystem::path partial_;
  bool force_ = false;
  bool committed_ = false;
};

}  // namespace handscan
