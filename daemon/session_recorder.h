// Writes a session folder's tables: the trigger log, per-frame-set status (with what the session
// store made of the set), per-camera frame statistics, the stages' results, and the manifest
// (atomically). The frames themselves go to the session store (store/writer.h), not through
// here. Lines are flushed as they are written, so a session killed mid-way stays readable up to
// its last frame set.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdio>
#include <deque>
#include <filesystem>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "core/mutex.h"
#include "daemon/result_bus.h"
#include "store/writer.h"

namespace handscan {

struct RecorderOptions {
  std::filesystem::path dir;
  std::vector<std::string> camera_names;
  // The store recording the frames, or null: framesets.csv then says frames were not
  // recorded. Borrowed for the recorder's lifetime.
  store::SessionStore* store = nullptr;
};

// \context record() from the graph's output node; writeManifest() from the control thread.
class SessionRecorder {
 public:
  explicit SessionRecorder(RecorderOptions options);
  ~SessionRecorder();

  void record(const ResultPtr& result);
  // Waits until every recorded result is on disk, then closes the files.
  void finish();
  // Replaces manifest.json atomically (write to a temporary file, fsync, rename). Throws
  // std::runtime_error naming the file when it cannot (disk full); the temporary file is gone
  // and the previous manifest stays.
  void writeManifest(const nlohmann::json& manifest);
  // Gives back the space held since the start for the session's last writes (reserve.bin):
  // on a disk the frames filled, the final tables and manifest still fit.
  void releaseReserve();
  static constexpr uint64_t kReserveBytes = 2ull << 20;

  uint64_t written() const { return written_.load(); }

 private:
  void run();
  void write(const FrameSetResult& r);

  RecorderOptions options_;
  FILE* triggers_ = nullptr;
  FILE* sets_ = nullptr;
  FILE* stats_ = nullptr;
  FILE* segments_ = nullptr;  // results/segments.csv, opened with the first marker result
  FILE* oneshot_ = nullptr;   // results/oneshot.csv, opened with the first one-shot result
  Mutex mutex_;
  std::condition_variable ready_;
  std::deque<ResultPtr> queue_ ABSL_GUARDED_BY(mutex_);
  bool closing_ ABSL_GUARDED_BY(mutex_) = false;
  std::thread thread_;
  std::atomic<uint64_t> written_{0};
};

}  // namespace handscan
