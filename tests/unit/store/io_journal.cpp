#include "tests/unit/store/io_journal.h"

#include <dlfcn.h>
#include <fcntl.h>
#include <limits.h>
#include <sys/syscall.h>
#include <sys/uio.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstdarg>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <mutex>
#include <optional>

namespace handscan::testing::io_journal {
namespace detail {

// \context the interposers below, from any thread, while start() .. stop() records.
struct Recorder {
  std::atomic<bool> on{false};
  std::string root;  // the folder journaled, absolute, no trailing '/'
  std::mutex mu;
  std::vector<Op> ops;
  std::map<std::string, int> ids;  // the file each path names now
  int next_id = 0;
};

Recorder& recorder() {
  static Recorder* r = new Recorder;  // never destroyed: libc calls may come at exit
  return *r;
}

template <typename F>
F realFunction(const char* name) {
  void* f = ::dlsym(RTLD_NEXT, name);
  if (!f) {
    static const char msg[] = "io_journal: dlsym(RTLD_NEXT) found no libc function\n";
    ::syscall(SYS_write, 2, msg, sizeof msg - 1);
    ::abort();
  }
  return reinterpret_cast<F>(f);
}
#define REAL(name, type) \
  static const auto real = ::handscan::testing::io_journal::detail::realFunction<type>(name)

int tid() {
  return static_cast<int>(::syscall(SYS_gettid));
}

std::string pathOfFd(int fd) {
  char link[64], target[PATH_MAX];
  std::snprintf(link, sizeof link, "/proc/self/fd/%d", fd);
  const ssize_t n = ::readlink(link, target, sizeof target - 1);
  return n > 0 ? std::string(target, static_cast<size_t>(n)) : std::string();
}

std::string absolutePath(int dirfd, const char* path) {
  if (!path) return {};
  std::filesystem::path p(path);
  if (p.is_relative()) {
    std::string base;
    if (dirfd == AT_FDCWD) {
      char cwd[PATH_MAX];
      if (::getcwd(cwd, sizeof cwd)) base = cwd;
    } else {
      base = pathOfFd(dirfd);
    }
    p = std::filesystem::path(base) / p;
  }
  std::string s = p.lexically_normal().string();
  while (s.size() > 1 && s.back() == '/')
    s.pop_back();
  return s;
}

// The path relative to the folder journaled, or nothing when outside it.
std::optional<std::string> watched(const std::string& abs) {
  const Recorder& r = recorder();
  if (abs.size() <= r.root.size() + 1 || abs.compare(0, r.root.size(), r.root) != 0 ||
      abs[r.root.size()] != '/')
    return std::nullopt;
  return abs.substr(r.root.size() + 1);
}

bool recording() {
  return recorder().on.load(std::memory_order_acquire);
}

// The file a path names, made known by a kCreate when first seen. \context under mu.
int fileIdLocked(const std::string& rel, const char* call) {
  Recorder& r = recorder();
  const auto it = r.ids.find(rel);
  if (it != r.ids.end()) return it->second;
  Op op;
  op.kind = Kind::kCreate;
  op.file = r.next_id++;
  op.tid = tid();
  op.call = std::string(call) + " (first seen)";
  op.path = rel;
  r.ops.push_back(std::move(op));
  r.ids[rel] = r.ops.back().file;
  return r.ops.back().file;
}

void push(Op op, const std::string& rel) {
  Recorder& r = recorder();
  std::lock_guard lock(r.mu);
  op.file = fileIdLocked(rel, op.call.c_str());
  op.path = rel;
  op.tid = tid();
  r.ops.push_back(std::move(op));
}

void noteOpen(int fd, const char* call, const std::string& abs, int flags, bool existed) {
  if (fd < 0) return;
  const auto rel = watched(abs);
  if (!rel) return;
  Recorder& r = recorder();
  std::lock_guard lock(r.mu);
  if (!existed || !r.ids.count(*rel)) {
    // A new file (or one that existed before the recording: the same to a crash state).
    r.ids.erase(*rel);
    Op op;
    op.kind = Kind::kCreate;
    op.file = r.next_id++;
    op.tid = tid();
    op.flags = flags;
    op.call = call;
    op.path = *rel;
    r.ids[*rel] = op.file;
    r.ops.push_back(std::move(op));
  } else if (flags & O_TRUNC) {
    Op op;
    op.kind = Kind::kTruncate;
    op.file = r.ids[*rel];
    op.tid = tid();
    op.call = call;
    op.path = *rel;
    r.ops.push_back(std::move(op));
  }
}

int openAt(const char* call, int dirfd, const char* path, int flags, mode_t mode) {
  REAL("openat", int (*)(int, const char*, int, ...));
  if (!recording()) return real(dirfd, path, flags, mode);
  const bool existed = !(flags & O_CREAT) || ::faccessat(dirfd, path, F_OK, 0) == 0;
  const int fd = real(dirfd, path, flags, mode);
  const int e = errno;
  noteOpen(fd, call, absolutePath(dirfd, path), flags, existed);
  errno = e;
  return fd;
}

void noteWrite(const char* call, int fd, const iovec* iov, int count, ssize_t n,
               std::optional<uint64_t> offset) {
  if (n <= 0 || !recording()) return;
  const auto rel = watched(pathOfFd(fd));
  if (!rel) return;
  Op op;
  op.kind = Kind::kWrite;
  op.call = call;
  // write() and writev() leave the file offset past the bytes written (O_APPEND too).
  op.offset =
      offset ? *offset : static_cast<uint64_t>(::lseek(fd, 0, SEEK_CUR)) - static_cast<uint64_t>(n);
  op.bytes.reserve(static_cast<size_t>(n));
  size_t left = static_cast<size_t>(n);
  for (int i = 0; i < count && left > 0; ++i) {
    const size_t take = std::min(left, iov[i].iov_len);
    const auto* p = static_cast<const uint8_t*>(iov[i].iov_base);
    op.bytes.insert(op.bytes.end(), p, p + take);
    left -= take;
  }
  push(std::move(op), *rel);
}

void noteFd(Kind kind, const char* call, int fd, uint64_t offset = 0, uint64_t length = 0,
            int flags = 0) {
  if (!recording()) return;
  const auto rel = watched(pathOfFd(fd));
  if (!rel) return;
  Op op;
  op.kind = kind;
  op.call = call;
  op.offset = offset;
  op.length = length;
  op.flags = flags;
  push(std::move(op), *rel);
}

template <typename Sync>
int syncFd(const char* call, int fd, Sync real) {
  const std::optional<std::string> rel =
      recording() ? watched(pathOfFd(fd)) : std::optional<std::string>();
  if (!rel) return real(fd);
  int begin = -1;
  {
    Recorder& r = recorder();
    std::lock_guard lock(r.mu);
    Op op;
    op.kind = Kind::kSyncBegin;
    op.call = call;
    op.path = *rel;
    op.tid = tid();
    op.file = fileIdLocked(*rel, call);
    begin = static_cast<int>(r.ops.size());
    r.ops.push_back(std::move(op));
  }
  const int rc = real(fd);
  const int e = errno;
  if (rc == 0) {
    Recorder& r = recorder();
    std::lock_guard lock(r.mu);
    Op op;
    op.kind = Kind::kSyncEnd;
    op.call = call;
    op.path = *rel;
    op.tid = tid();
    op.file = r.ops[static_cast<size_t>(begin)].file;
    op.begin = begin;
    r.ops.push_back(std::move(op));
  }
  errno = e;
  return rc;
}

void noteNamespace(Kind kind, const char* call, const std::string& from,
                   const std::string& to = {}) {
  if (!recording()) return;
  const auto a = watched(from);
  const auto b = kind == Kind::kRename ? watched(to) : std::nullopt;
  if (!a && !b) return;
  Recorder& r = recorder();
  std::lock_guard lock(r.mu);
  Op op;
  op.kind = kind;
  op.call = call;
  op.tid = tid();
  op.path = a.value_or("");
  if (kind == Kind::kRename) {
    op.path2 = b.value_or("");
    if (!a || !b) {  // into or out of the folder journaled: not modelled
      op.kind = Kind::kUnsupported;
    } else {
      const auto it = r.ids.find(*a);
      op.file = it != r.ids.end() ? it->second : r.next_id++;
      r.ids.erase(*a);
      r.ids[*b] = op.file;
    }
  } else if (kind == Kind::kUnlink) {
    const auto it = r.ids.find(*a);
    if (it != r.ids.end()) {
      op.file = it->second;
      r.ids.erase(it);
    }
  }
  r.ops.push_back(std::move(op));
}

void noteUnsupported(const char* call, const std::string& what) {
  if (!recording()) return;
  Recorder& r = recorder();
  std::lock_guard lock(r.mu);
  Op op;
  op.kind = Kind::kUnsupported;
  op.call = call;
  op.path = what;
  op.tid = tid();
  r.ops.push_back(std::move(op));
}

}  // namespace detail

void start(const std::filesystem::path& folder) {
  detail::Recorder& r = detail::recorder();
  std::lock_guard lock(r.mu);
  r.root = detail::absolutePath(AT_FDCWD, folder.c_str());
  r.ops.clear();
  r.ids.clear();
  r.next_id = 0;
  r.on.store(true, std::memory_order_release);
}

std::vector<Op> stop() {
  detail::Recorder& r = detail::recorder();
  r.on.store(false, std::memory_order_release);
  std::lock_guard lock(r.mu);
  return std::move(r.ops);
}

}  // namespace handscan::testing::io_journal

namespace pc = handscan::testing::io_journal::detail;

// The interposers: definitions in the executable take the place of libc's for the static
// libraries linked into it and, through its dynamic symbols, for the shared ones.
extern "C" {

int open(const char* path, int flags, ...) {
  mode_t mode = 0;
  if ((flags & O_CREAT) || (flags & O_TMPFILE) == O_TMPFILE) {
    va_list ap;
    va_start(ap, flags);
    mode = va_arg(ap, mode_t);
    va_end(ap);
  }
  return pc::openAt("open", AT_FDCWD, path, flags, mode);
}

int open64(const char* path, int flags, ...) {
  mode_t mode = 0;
  if ((flags & O_CREAT) || (flags & O_TMPFILE) == O_TMPFILE) {
    va_list ap;
    va_start(ap, flags);
    mode = va_arg(ap, mode_t);
    va_end(ap);
  }
  return pc::openAt("open64", AT_FDCWD, path, flags, mode);
}

int openat(int dirfd, const char* path, int flags, ...) {
  mode_t mode = 0;
  if ((flags & O_CREAT) || (flags & O_TMPFILE) == O_TMPFILE) {
    va_list ap;
    va_start(ap, flags);
    mode = va_arg(ap, mode_t);
    va_end(ap);
  }
  return pc::openAt("openat", dirfd, path, flags, mode);
}

int openat64(int dirfd, const char* path, int flags, ...) {
  mode_t mode = 0;
  if ((flags & O_CREAT) || (flags & O_TMPFILE) == O_TMPFILE) {
    va_list ap;
    va_start(ap, flags);
    mode = va_arg(ap, mode_t);
    va_end(ap);
  }
  return pc::openAt("openat64", dirfd, path, flags, mode);
}

int creat(const char* path, mode_t mode) {
  return pc::openAt("creat", AT_FDCWD, path, O_WRONLY | O_CREAT | O_TRUNC, mode);
}

ssize_t write(int fd, const void* buf, size_t n) {
  REAL("write", ssize_t(*)(int, const void*, size_t));
  const ssize_t rc = real(fd, buf, n);
  const int e = errno;
  const iovec v{const_cast<void*>(buf), n};
  pc::noteWrite("write", fd, &v, 1, rc, std::nullopt);
  errno = e;
  return rc;
}

ssize_t pwrite(int fd, const void* buf, size_t n, off_t offset) {
  REAL("pwrite", ssize_t(*)(int, const void*, size_t, off_t));
  const ssize_t rc = real(fd, buf, n, offset);
  const int e = errno;
  const iovec v{const_cast<void*>(buf), n};
  pc::noteWrite("pwrite", fd, &v, 1, rc, static_cast<uint64_t>(offset));
  errno = e;
  return rc;
}

ssize_t pwrite64(int fd, const void* buf, size_t n, off64_t offset) {
  REAL("pwrite64", ssize_t(*)(int, const void*, size_t, off64_t));
  const ssize_t rc = real(fd, buf, n, offset);
  const int e = errno;
  const iovec v{const_cast<void*>(buf), n};
  pc::noteWrite("pwrite64", fd, &v, 1, rc, static_cast<uint64_t>(offset));
  errno = e;
  return rc;
}

ssize_t writev(int fd, const struct iovec* iov, int count) {
  REAL("writev", ssize_t(*)(int, const struct iovec*, int));
  const ssize_t rc = real(fd, iov, count);
  const int e = errno;
  pc::noteWrite("writev", fd, iov, count, rc, std::nullopt);
  errno = e;
  return rc;
}

ssize_t pwritev(int fd, const struct iovec* iov, int count, off_t offset) {
  REAL("pwritev", ssize_t(*)(int, const struct iovec*, int, off_t));
  const ssize_t rc = real(fd, iov, count, offset);
  const int e = errno;
  pc::noteWrite("pwritev", fd, iov, count, rc, static_cast<uint64_t>(offset));
  errno = e;
  return rc;
}

ssize_t pwritev64(int fd, const struct iovec* iov, int count, off64_t offset) {
  REAL("pwritev64", ssize_t(*)(int, const struct iovec*, int, off64_t));
  const ssize_t rc = real(fd, iov, count, offset);
  const int e = errno;
  pc::noteWrite("pwritev64", fd, iov, count, rc, static_cast<uint64_t>(offset));
  errno = e;
  return rc;
}

ssize_t pwritev2(int fd, const struct iovec* iov, int count, off_t offset, int flags) {
  REAL("pwritev2", ssize_t(*)(int, const struct iovec*, int, off_t, int));
  const ssize_t rc = real(fd, iov, count, offset, flags);
  const int e = errno;
  pc::noteWrite("pwritev2", fd, iov, count, rc,
                offset == -1 ? std::nullopt : std::optional<uint64_t>(offset));
  errno = e;
  return rc;
}

ssize_t pwritev64v2(int fd, const struct iovec* iov, int count, off64_t offset, int flags) {
  REAL("pwritev64v2", ssize_t(*)(int, const struct iovec*, int, off64_t, int));
  const ssize_t rc = real(fd, iov, count, offset, flags);
  const int e = errno;
  pc::noteWrite("pwritev64v2", fd, iov, count, rc,
                offset == -1 ? std::nullopt : std::optional<uint64_t>(offset));
  errno = e;
  return rc;
}

int fsync(int fd) {
  REAL("fsync", int (*)(int));
  return pc::syncFd("fsync", fd, real);
}

int fdatasync(int fd) {
  REAL("fdatasync", int (*)(int));
  return pc::syncFd("fdatasync", fd, real);
}

int ftruncate(int fd, off_t length) noexcept {
  REAL("ftruncate", int (*)(int, off_t));
  const int rc = real(fd, length);
  const int e = errno;
  if (rc == 0)
    pc::noteFd(::handscan::testing::io_journal::Kind::kTruncate, "ftruncate", fd,
               static_cast<uint64_t>(length));
  errno = e;
  return rc;
}

int ftruncate64(int fd, off64_t length) noexcept {
  REAL("ftruncate64", int (*)(int, off64_t));
  const int rc = real(fd, length);
  const int e = errno;
  if (rc == 0)
    pc::noteFd(::handscan::testing::io_journal::Kind::kTruncate, "ftruncate64", fd,
               static_cast<uint64_t>(length));
  errno = e;
  return rc;
}

int fallocate(int fd, int mode, off_t offset, off_t length) {
  REAL("fallocate", int (*)(int, int, off_t, off_t));
  const int rc = real(fd, mode, offset, length);
  const int e = errno;
  if (rc == 0)
    pc::noteFd(::handscan::testing::io_journal::Kind::kFallocate, "fallocate", fd,
               static_cast<uint64_t>(offset), static_cast<uint64_t>(length), mode);
  errno = e;
  return rc;
}

int fallocate64(int fd, int mode, off64_t offset, off64_t length) {
  REAL("fallocate64", int (*)(int, int, off64_t, off64_t));
  const int rc = real(fd, mode, offset, length);
  const int e = errno;
  if (rc == 0)
    pc::noteFd(::handscan::testing::io_journal::Kind::kFallocate, "fallocate64", fd,
               static_cast<uint64_t>(offset), static_cast<uint64_t>(length), mode);
  errno = e;
  return rc;
}

int posix_fallocate(int fd, off_t offset, off_t length) {
  REAL("posix_fallocate", int (*)(int, off_t, off_t));
  pc::noteUnsupported("posix_fallocate", pc::pathOfFd(fd));
  return real(fd, offset, length);
}

int truncate(const char* path, off_t length) noexcept {
  REAL("truncate", int (*)(const char*, off_t));
  pc::noteUnsupported("truncate", path);
  return real(path, length);
}

void sync() noexcept {
  REAL("sync", void (*)());
  pc::noteUnsupported("sync", "");
  real();
}

int syncfs(int fd) noexcept {
  REAL("syncfs", int (*)(int));
  pc::noteUnsupported("syncfs", pc::pathOfFd(fd));
  return real(fd);
}

int rename(const char* from, const char* to) noexcept {
  REAL("rename", int (*)(const char*, const char*));
  const int rc = real(from, to);
  const int e = errno;
  if (rc == 0)
    pc::noteNamespace(::handscan::testing::io_journal::Kind::kRename, "rename",
                      pc::absolutePath(AT_FDCWD, from), pc::absolutePath(AT_FDCWD, to));
  errno = e;
  return rc;
}

int renameat(int fromfd, const char* from, int tofd, const char* to) noexcept {
  REAL("renameat", int (*)(int, const char*, int, const char*));
  const int rc = real(fromfd, from, tofd, to);
  const int e = errno;
  if (rc == 0)
    pc::noteNamespace(::handscan::testing::io_journal::Kind::kRename, "renameat",
                      pc::absolutePath(fromfd, from), pc::absolutePath(tofd, to));
  errno = e;
  return rc;
}

int renameat2(int fromfd, const char* from, int tofd, const char* to, unsigned flags) noexcept {
  REAL("renameat2", int (*)(int, const char*, int, const char*, unsigned));
  const int rc = real(fromfd, from, tofd, to, flags);
  const int e = errno;
  if (rc == 0)
    pc::noteNamespace(flags ? ::handscan::testing::io_journal::Kind::kUnsupported
                            : ::handscan::testing::io_journal::Kind::kRename,
                      "renameat2", pc::absolutePath(fromfd, from), pc::absolutePath(tofd, to));
  errno = e;
  return rc;
}

int mkdir(const char* path, mode_t mode) noexcept {
  REAL("mkdir", int (*)(const char*, mode_t));
  const int rc = real(path, mode);
  const int e = errno;
  if (rc == 0)
    pc::noteNamespace(::handscan::testing::io_journal::Kind::kMkdir, "mkdir",
                      pc::absolutePath(AT_FDCWD, path));
  errno = e;
  return rc;
}

int mkdirat(int dirfd, const char* path, mode_t mode) noexcept {
  REAL("mkdirat", int (*)(int, const char*, mode_t));
  const int rc = real(dirfd, path, mode);
  const int e = errno;
  if (rc == 0)
    pc::noteNamespace(::handscan::testing::io_journal::Kind::kMkdir, "mkdirat",
                      pc::absolutePath(dirfd, path));
  errno = e;
  return rc;
}

int unlink(const char* path) noexcept {
  REAL("unlink", int (*)(const char*));
  const int rc = real(path);
  const int e = errno;
  if (rc == 0)
    pc::noteNamespace(::handscan::testing::io_journal::Kind::kUnlink, "unlink",
                      pc::absolutePath(AT_FDCWD, path));
  errno = e;
  return rc;
}

int unlinkat(int dirfd, const char* path, int flags) noexcept {
  REAL("unlinkat", int (*)(int, const char*, int));
  const int rc = real(dirfd, path, flags);
  const int e = errno;
  if (rc == 0)
    pc::noteNamespace((flags & AT_REMOVEDIR) ? ::handscan::testing::io_journal::Kind::kUnsupported
                                             : ::handscan::testing::io_journal::Kind::kUnlink,
                      "unlinkat", pc::absolutePath(dirfd, path));
  errno = e;
  return rc;
}

}  // extern "C"
