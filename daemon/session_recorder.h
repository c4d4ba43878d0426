// Writes a session folder: the trigger log, per-frame-set status, per-camera frame statistics,
// raw frames when asked, and the manifest (atomically). Lines are flushed as they are written,
// so a session killed mid-way stays readable up to its last frame set.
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

#include "daemon/result_bus.h"

namespace handscan {

struct RecorderOptions {
  std::filesystem::path dir;
  std::vector<std::string> camera_names;
  bool raw_frames = false;
  size_t raw_queue =
      8;  // frame sets with pixels waiting for the disk; beyond it pixels are skipped
};

// \context record() from the graph's output node; writeManifest() from the control thread.
class SessionRecorder {
 public:
  explicit SessionRecorder(RecorderOptions options);
  ~SessionRecorder();

  void record(const ResultPtr& result);
  // Waits until every recorded result is on disk, then closes the files.
  void finish();
  // Replaces manifest.json atomically (write to a temporary file, fsync, rename).
  void writeManifest(const nlohmann::json& manifest);

  uint64_t written() const { return written_.load(); }
  uint64_t rawSkipped() const { return raw_skipped_.load(); }
  uint64_t rawWritten() const { return raw_written_.load(); }

 private:
  void run();
  void write(const FrameSetResult& r);

  RecorderOptions options_;
  FILE* triggers_ = nullptr;
  FILE* sets_ = nullptr;
  FILE* stats_ = nullptr;
  FILE* segments_ = nullptr;  // results/segments.csv, opened with the first marker result
  FILE* oneshot_ = nullptr;   // results/oneshot.csv, opened with the first one-shot result
  std::mutex mutex_;
  std::condition_variable ready_;
  std::deque<ResultPtr> queue_;
  size_t raw_pending_ = 0;
  bool closing_ = false;
  std::thread thread_;
  std::atomic<uint64_t> written_{0}, raw_skipped_{0}, raw_written_{0};
};

}  // namespace handscan
