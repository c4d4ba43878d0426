// The storage root's own sequential write bandwidth: the anchor a store write rate is compared
// with (`handscan bench record`). One file per root, one thread per root, blocks of a given
// size (one record's, to compare like with like) written back to back from one aligned buffer
// with O_DIRECT, then fdatasync, timed from the first write to the end of the sync; the file is
// deleted afterwards. Where the filesystem refuses O_DIRECT (tmpfs, some network filesystems:
// open() or the first write() fails with EINVAL) the same writes go through the page cache and
// the final fdatasync makes them count; the result says which was used.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace handscan::store {

struct DiskBandwidthOptions {
  std::filesystem::path dir;        // the folder to write in (a storage root); must exist
  uint64_t bytes = 2ull << 30;      // written in all, rounded up to whole blocks
  uint64_t block_bytes = 4u << 20;  // bytes per write(), rounded up to 4 KiB
  bool direct_io = true;            // try O_DIRECT first
  // Contents of each block, repeated (e.g. a frame, so that nothing below us sees zeros);
  // empty: a fixed pseudo-random pattern.
  std::vector<uint8_t> pattern;
};

struct DiskBandwidth {
  std::filesystem::path dir;
  bool direct_io = false;
  std::string fallback;  // why O_DIRECT was not used (empty when it was, or not asked for)
  uint64_t bytes = 0;
  uint64_t block_bytes = 0;
  double seconds = 0;  // first write to the end of fdatasync

  double mbPerSecond() const {
    return seconds > 0 ? static_cast<double>(bytes) / seconds / 1e6 : 0;
  }
};

// Writes, syncs, times and deletes a temporary file `.handscan-disk-bandwidth-PID-N` in
// options.dir. Throws StoreError naming the file and the call that failed (ENOSPC included);
// the file is deleted in every case.
// \context Thread-safe (each call has its own file).
DiskBandwidth measureDiskBandwidth(const DiskBandwidthOptions& options);

// All roots at once, one thread each, as the store writes to them; seconds of each is its own.
// The aggregate is sum(bytes) / max(seconds).
std::vector<DiskBandwidth> measureDiskBandwidth(const std::vector<DiskBandwidthOptions>& roots);
double aggregateMbPerSecond(const std::vector<DiskBandwidth>& roots);

// Free bytes for an unprivileged writer on the filesystem of `dir` (statvfs f_bavail); throws
// StoreError naming the folder.
uint64_t availableBytes(const std::filesystem::path& dir);

}  // namespace handscan::store
