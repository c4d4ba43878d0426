// A journal of the file I/O of this process, for crash tests (power_cut_test.cpp): while it
// records, every libc call that changes a file under one folder is appended to it, with the bytes
// written, the offsets, each sync's begin and end, truncations, creations and renames.
//
// How: io_journal.cpp defines open, open64, openat, openat64, creat, write, pwrite, pwrite64,
// writev, pwritev, pwritev64, pwritev2, pwritev64v2, ftruncate, ftruncate64, fallocate,
// fallocate64, fsync, fdatasync, rename, renameat, renameat2, mkdir, mkdirat, unlink and unlinkat
// in the test executable, each forwarding to libc's through dlsym(RTLD_NEXT, ...). Static
// libraries linked into the executable bind to these at link time, and shared ones (libstdc++'s
// std::ofstream and std::filesystem) through the executable's dynamic symbols, so no LD_PRELOAD
// is needed. sync, syncfs, truncate, posix_fallocate, renameat2 with flags and the removal of a
// folder are journaled as kUnsupported: a test refuses a recording that holds one. Writes through
// mmap are not seen. Link io_journal.cpp into the test executable itself (SOURCES), never into a
// library.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace handscan::testing::io_journal {

enum class Kind : uint8_t {
  kMkdir,
  kCreate,  // a new file: open O_CREAT of a missing path, or the first write to an unseen file
  kRename,  // path -> path2; `file` moves with it
  kUnlink,
  kWrite,
  kTruncate,  // `offset`: the new length
  kFallocate,
  kSyncBegin,
  kSyncEnd,  // a sync that succeeded; `begin`: the index of its kSyncBegin
  kUnsupported,
};

// One call. Ops are in the order their calls returned, but a sync's kSyncBegin is taken before
// the call: a write journaled before a kSyncBegin returned before that sync began.
struct Op {
  Kind kind = Kind::kWrite;
  int file = -1;  // which file (ids follow creations and renames), -1 for folders
  int begin = -1;
  int tid = 0;              // the calling thread
  int flags = 0;            // kCreate: the open flags; kFallocate: the mode
  uint64_t offset = 0;      // kWrite: file offset; kTruncate: length; kFallocate: offset
  uint64_t length = 0;      // kFallocate
  std::string call;         // the libc function
  std::string path, path2;  // relative to the folder journaled
  std::vector<uint8_t> bytes;
};

// Journals the calls on files under `folder` (absolute) from now on, from every thread.
// \context one recording at a time per process; start() and stop() from one thread.
void start(const std::filesystem::path& folder);
// Stops journaling and returns the ops since start().
std::vector<Op> stop();

}  // namespace handscan::testing::io_journal
