// The session store's writer: every frame set the assembler emits goes to it, and each one is
// either recorded whole or dropped whole and counted with its cause (docs/session-format.md).
//
// Path of a set:
//   submit() [assembler thread]: the set's frames are held by reference (no copy) while they
//     wait. When holding them would pass the memory budget the set is dropped (store_backlog),
//     never half of it; after a root failed every set is dropped (storage_failed).
//   compression [a pool of `compress_threads`, lz4 only]: each frame encoded apart.
//   `writers_per_root` writer threads per storage root (each owns a share of the root's
//     cameras): header + payload copied into an aligned block, its CRC taken, and written at
//     the end of the camera's segment (O_DIRECT where the filesystem takes it, buffered
//     otherwise), the frame let go, its bytes given back to the budget. Several writers keep
//     writes in flight while the others prepare their next records.
//   commit: when the set's last record is written, its line goes to sets.jsonl with one
//     write(): a set is recorded when its line is there and its records' CRCs hold.
//
// Lock: the store holds an exclusive flock on <session>/session.lock while it is open (the
// kernel lets go when the process dies), so repair never touches a session being recorded.
//
// Durability: kill -9 of the process keeps whatever write() took (the page cache belongs to the
// kernel). Power loss keeps what was synced: every `sync_interval_ms` one writer fdatasyncs
// every open segment of every writer and then the commit log, while lines with records wait, so
// a synced line's records were synced before it (tests/unit/store/power_cut_test.cpp); a segment
// is synced before it closes; `finish()` syncs everything. The assembler's thread never waits
// for a sync: the lines it commits (sets dropped, sets without frames) have no records. A full disk
// fails its root: the records in flight there and every later set are dropped and counted, and
// failure() names the root.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "core/frame.h"
#include "core/mutex.h"
#include "store/layout.h"

namespace handscan::store {

struct StoreOptions {
  std::filesystem::path session;  // the session folder (root 0); must exist
  // Further storage roots: frames of camera c go to root c % (1 + extra_roots.size()), as
  // <root>/sessions/<session name>/frames.
  std::vector<std::filesystem::path> extra_roots;
  std::vector<std::string> cameras;
  Codec codec = Codec::kRaw;
  uint64_t segment_bytes = 1ull << 30;
  uint64_t budget_bytes = 2ull << 30;  // frame bytes held waiting for compression and the disks
  int compress_threads = 0;            // lz4: 0 = one per core
  bool direct_io = true;               // O_DIRECT where the filesystem allows it
  int sync_interval_ms = 1000;         // 0: sync only at finish()
  int writers_per_root = 4;            // threads writing to each root
  uint64_t preallocate_bytes = 64ull << 20;  // fallocate ahead of the write position
};

struct RootStats {
  std::filesystem::path path;  // the folder holding frames/
  bool direct_io = false;      // whether O_DIRECT is in use there
  uint64_t bytes_written = 0;
  uint64_t free_bytes = 0;
  std::string failure;
};

struct StoreStats {
  uint64_t submitted = 0, recorded = 0;
  uint64_t dropped_backlog = 0, dropped_failed = 0, dropped_write = 0;
  uint64_t frames_written = 0;
  uint64_t raw_bytes = 0;      // pixels of the recorded frames
  uint64_t payload_bytes = 0;  // as stored (after the codec)
  uint64_t disk_bytes = 0;     // records with headers and padding
  uint64_t held_bytes = 0, held_peak_bytes = 0;
  uint64_t queued_sets = 0, queued_peak_sets = 0;
  double compress_cpu_s = 0, write_cpu_s = 0;  // thread CPU of the codec pool and the writers
  double seconds = 0;                          // since the store opened
  std::vector<RootStats> roots;
  std::string failure;  // the first root failure, or empty

  uint64_t dropped() const { return dropped_backlog + dropped_failed + dropped_write; }
};

// What became of one set.
struct SetFate {
  bool known = false;
  bool recorded = false;
  std::string cause;  // when dropped
};

// \context submit() from one thread (the assembler's); stats(), fate(), failure() are
// thread-safe; finish() from the control thread, once.
class SessionStore {
 public:
  // Creates store.json and the frames/ folders; throws StoreError naming the folder.
  explicit SessionStore(StoreOptions options);
  ~SessionStore();
  SessionStore(const SessionStore&) = delete;
  SessionStore& operator=(const SessionStore&) = delete;

  // Takes the set or drops it whole; returns false when dropped (the cause is its fate).
  bool submit(const FrameSet& set);
  // Writes what is queued, syncs and closes; afterwards every submitted set has its fate.
  void finish();

  // Waits up to `timeout_ms` for set `seq`'s fate; takes it (a second call knows nothing).
  SetFate takeFate(uint64_t seq, int timeout_ms);
  StoreStats stats() const;
  std::string failure() const;
  const StoreLayout& layout() const { return layout_; }
  // Bytes one set of these frames needs, for sizing budgets.
  static uint64_t setBytes(const FrameSet& set);

 private:
  struct SetJob;
  struct Item {
    std::shared_ptr<SetJob> job;
    size_t camera = 0;
    std::vector<uint8_t> payload;  // lz4: the encoded frame; raw: empty (the frame's pixels)
  };
  struct Segment;
  struct Root;

  void compressLoop();
  void writeLoop(Root& root);
  void writeItem(Root& root, Item& item);
  void recordDone(const std::shared_ptr<SetJob>& job, bool ok);
  // Appends the set's line; false when the log could not take it (the set is then not
  // recorded: its fate says write_failed).
  bool commit(const SetLine& line, bool recorded, const std::string& cause);
  void reserveLog() ABSL_EXCLUSIVE_LOCKS_REQUIRED(commit_mutex_);
  void failRoot(Root& root, const std::string& why);
  // The store-wide sync, when `sync_interval_ms` has passed since the last one.
  void syncIfDue();
  // A segment's fd joins or leaves the set the store-wide sync covers (leave before close()).
  void trackSegment(int fd);
  void untrackSegment(int fd);
  Root& writerOf(size_t camera);  // the writer thread of a camera
  void release(uint64_t bytes);

  StoreOptions options_;
  StoreLayout layout_;
  std::vector<std::unique_ptr<Root>> roots_;  // writers: root r's are [r * lanes_, (r+1) * lanes_)
  size_t lanes_ = 1;
  int64_t opened_ns_ = 0;

  // The codec pool's queue.
  Mutex compress_mutex_;
  std::condition_variable compress_ready_;
  std::deque<Item> compress_queue_ ABSL_GUARDED_BY(compress_mutex_);
  std::vector<std::thread> compressors_;
  bool closing_ ABSL_GUARDED_BY(compress_mutex_) = false;

  std::atomic<uint64_t> held_bytes_{0}, held_peak_{0};
  std::atomic<uint64_t> queued_sets_{0}, queued_peak_{0};
  std::atomic<uint64_t> submitted_{0}, recorded_{0}, dropped_backlog_{0}, dropped_failed_{0},
      dropped_write_{0}, frames_written_{0}, raw_bytes_{0}, payload_bytes_{0}, disk_bytes_{0};
  std::atomic<int64_t> compress_cpu_ns_{0}, write_cpu_ns_{0};
  std::atomic<bool> failed_{false};

  // The commit log and the fates.
  mutable Mutex commit_mutex_;
  std::condition_variable fate_ready_;
  int log_fd_ ABSL_GUARDED_BY(commit_mutex_) = -1;
  uint64_t log_size_ ABSL_GUARDED_BY(commit_mutex_) = 0;      // bytes of whole lines in the log
  uint64_t log_reserved_ ABSL_GUARDED_BY(commit_mutex_) = 0;  // fallocated for it (KEEP_SIZE)
  static constexpr uint64_t kLogReserveBytes = 4ull << 20;
  int lock_fd_ ABSL_GUARDED_BY(commit_mutex_) = -1;
  std::map<uint64_t, SetFate> fates_ ABSL_GUARDED_BY(commit_mutex_);
  std::string failure_ ABSL_GUARDED_BY(commit_mutex_);
  bool finished_ ABSL_GUARDED_BY(commit_mutex_) = false;
  // The store-wide sync, and every open segment of every writer, which it flushes before the
  // log. Taken before commit_mutex_, never after it.
  Mutex sync_mutex_;
  std::set<int> segment_fds_ ABSL_GUARDED_BY(sync_mutex_);
  std::atomic<int64_t> last_sync_ns_{0};
};

}  // namespace handscan::store
