#include "store/disk_bandwidth.h"

#include <fcntl.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <memory>
#include <thread>

#include "store/record.h"

namespace handscan::store {
namespace {

namespace fs = std::filesystem;

std::string errorText(const fs::path& file, const char* call, int err) {
  return file.string() + ": " + call + ": " + std::strerror(err);
}

struct AlignedFree {
  void operator()(uint8_t* p) const { std::free(p); }
};

// Closes and deletes the file however the measurement ends.
struct TempFile {
  fs::path path;
  int fd = -1;
  ~TempFile() { drop(); }
  void drop() {
    if (fd >= 0) ::close(fd);
    fd = -1;
    if (!path.empty()) ::unlink(path.c_str());
  }
};

int openFile(const fs::path& path, bool direct) {
  int flags = O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC;
  if (direct) flags |= O_DIRECT;
  return ::open(path.c_str(), flags, 0644);
}

}  // namespace

DiskBandwidth measureDiskBandwidth(const DiskBandwidthOptions& o) {
  static std::atomic<int> counter{0};
  DiskBandwidth r;
  r.dir = o.dir;
  r.block_bytes = std::max<uint64_t>(
      kRecordAlign, (o.block_bytes + kRecordAlign - 1) / kRecordAlign * kRecordAlign);
  const uint64_t blocks = std::max<uint64_t>(1, (o.bytes + r.block_bytes - 1) / r.block_bytes);

  uint8_t* raw = nullptr;
  if (posix_memalign(reinterpret_cast<void**>(&raw), kRecordAlign, r.block_bytes) != 0)
    throw StoreError(o.dir.string() + ": cannot allocate a " + std::to_string(r.block_bytes) +
                     "-byte aligned block");
  std::unique_ptr<uint8_t, AlignedFree> block(raw);
  if (o.pattern.empty()) {
    uint64_t x = 0x9E3779B97F4A7C15ull;  // xorshift64: incompressible, not zeros
    for (uint64_t i = 0; i + 8 <= r.block_bytes; i += 8) {
      x ^= x << 13;
      x ^= x >> 7;
      x ^= x << 17;
      std::memcpy(raw + i, &x, 8);
    }
  } else {
    for (uint64_t i = 0; i < r.block_bytes; i += o.pattern.size())
      std::memcpy(raw + i, o.pattern.data(),
                  std::min<uint64_t>(o.pattern.size(), r.block_bytes - i));
  }

  TempFile file;
  file.path = o.dir / (".handscan-disk-bandwidth-" + std::to_string(::getpid()) + "-" +
                       std::to_string(counter++));
  r.direct_io = o.direct_io;
  file.fd = openFile(file.path, r.direct_io);
  if (file.fd < 0 && r.direct_io && errno == EINVAL) {
    r.direct_io = false;
    r.fallback = "open(O_DIRECT): " + std::string(std::strerror(EINVAL));
    file.fd = openFile(file.path, false);
  }
  if (file.fd < 0) {
    const int err = errno;
    file.path.clear();  // not ours: O_EXCL refused or the folder is not writable
    throw StoreError(errorText(o.dir / ".handscan-disk-bandwidth-*", "open", err));
  }

  auto t0 = std::chrono::steady_clock::now();
  for (uint64_t i = 0; i < blocks;) {
    const ssize_t n = ::write(file.fd, raw, r.block_bytes);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0 && errno == EINVAL && r.direct_io && i == 0) {
      // The filesystem took O_DIRECT at open but refuses the writes: start again buffered.
      ::close(file.fd);
      ::unlink(file.path.c_str());
      r.direct_io = false;
      r.fallback = "write(O_DIRECT): " + std::string(std::strerror(EINVAL));
      file.fd = openFile(file.path, false);
      if (file.fd < 0) throw StoreError(errorText(file.path, "open", errno));
      t0 = std::chrono::steady_clock::now();
      continue;
    }
    if (n < 0) throw StoreError(errorText(file.path, "write", errno));
    if (static_cast<uint64_t>(n) != r.block_bytes)
      throw StoreError(file.path.string() + ": write: " + std::to_string(n) + " of " +
                       std::to_string(r.block_bytes) + " bytes (disk full?)");
    ++i;
  }
  if (::fdatasync(file.fd) != 0) throw StoreError(errorText(file.path, "fdatasync", errno));
  r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  r.bytes = blocks * r.block_bytes;
  return r;
}

std::vector<DiskBandwidth> measureDiskBandwidth(const std::vector<DiskBandwidthOptions>& roots) {
  std::vector<DiskBandwidth> out(roots.size());
  std::vector<std::exception_ptr> errors(roots.size());
  std::vector<std::thread> threads;
  for (size_t i = 0; i < roots.size(); ++i)
    threads.emplace_back([&, i] {
      try {
        out[i] = measureDiskBandwidth(roots[i]);
      } catch (...) {
        errors[i] = std::current_exception();
      }
    });
  for (auto& t : threads)
    t.join();
  for (const auto& e : errors)
    if (e) std::rethrow_exception(e);
  return out;
}

double aggregateMbPerSecond(const std::vector<DiskBandwidth>& roots) {
  uint64_t bytes = 0;
  double seconds = 0;
  for (const auto& r : roots) {
    bytes += r.bytes;
    seconds = std::max(seconds, r.seconds);
  }
  return seconds > 0 ? static_cast<double>(bytes) / seconds / 1e6 : 0;
}

uint64_t availableBytes(const fs::path& dir) {
  struct statvfs s {};
  if (::statvfs(dir.c_str(), &s) != 0) throw StoreError(errorText(dir, "statvfs", errno));
  return static_cast<uint64_t>(s.f_bavail) * s.f_frsize;
}

}  // namespace handscan::store
