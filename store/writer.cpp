#include "store/writer.h"

#include <fcntl.h>
#include <pthread.h>
#include <sys/file.h>
#include <sys/statvfs.h>
#include <time.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>

namespace handscan::store {
namespace fs = std::filesystem;

namespace {

int64_t threadCpuNs() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1000000000 + ts.tv_nsec;
}

std::string errnoText(int e) {
  return std::string(std::strerror(e)) + (e == ENOSPC ? " (the storage root is full)" : "");
}

uint64_t freeBytes(const fs::path& p) {
  struct statvfs v {};
  if (::statvfs(p.c_str(), &v) != 0) return 0;
  return static_cast<uint64_t>(v.f_bavail) * v.f_frsize;
}

void atomicMax(std::atomic<uint64_t>& a, uint64_t v) {
  uint64_t cur = a.load(std::memory_order_relaxed);
  while (v > cur && !a.compare_exchange_weak(cur, v, std::memory_order_relaxed)) {
  }
}

}  // namespace

// One camera's open segment file on its root. \context its root's writer thread only.
struct SessionStore::Segment {
  int fd = -1;
  uint32_t index = 0;
  uint64_t size = 0;       // bytes written
  uint64_t allocated = 0;  // bytes preallocated
  bool direct = false;
  fs::path path;
};

struct SessionStore::Root {
  int index = 0;
  fs::path dir;  // holds frames/
  bool direct_io = true;
  uint64_t preallocate = 0;  // bytes reserved ahead per segment (0: none)
  std::thread thread;
  Mutex mutex;
  std::condition_variable ready;
  std::deque<Item> queue ABSL_GUARDED_BY(mutex);
  bool closing ABSL_GUARDED_BY(mutex) = false;
  // Writer-thread state.
  std::map<size_t, Segment> segments;  // the open segment per camera
  uint8_t* block = nullptr;            // aligned staging for one record
  size_t block_bytes = 0;
  // Shared.
  std::atomic<uint64_t> bytes_written{0};
  std::atomic<bool> failed{false};
  std::atomic<bool> direct_in_use{false};
  std::string failure;  // under commit_mutex_

  ~Root() { std::free(block); }
};

struct SessionStore::SetJob {
  SetLine line;
  FrameSet set;  // borrows the frames until each is written
  std::vector<RecordRef> refs;
  std::atomic<int> remaining{0};
  std::atomic<bool> failed{false};
};

uint64_t SessionStore::setBytes(const FrameSet& set) {
  uint64_t bytes = 0;
  for (const auto& f : set.frames)
    if (f.buffer) bytes += f.buffer->size;
  return bytes;
}

SessionStore::SessionStore(StoreOptions options) : options_(std::move(options)) {
  if (options_.cameras.empty()) throw StoreError("store: cameras: none given");
  if (!fs::is_directory(options_.session))
    throw StoreError(options_.session.string() + ": the session folder does not exist");
  const fs::path lock = options_.session / "session.lock";
  lock_fd_ = ::open(lock.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (lock_fd_ < 0 || ::flock(lock_fd_, LOCK_EX | LOCK_NB) != 0) {
    if (lock_fd_ >= 0) ::close(lock_fd_);
    throw StoreError(lock.string() + ": cannot lock (is another process recording it?)");
  }
  layout_.codec = options_.codec;
  layout_.segment_bytes = options_.segment_bytes;
  layout_.cameras = options_.cameras;
  layout_.roots.push_back(".");
  for (const auto& r : options_.extra_roots) {
    if (!fs::is_directory(r)) throw StoreError("store.roots: '" + r.string() + "' is not a folder");
    layout_.roots.push_back(fs::absolute(r) / "sessions" / options_.session.filename());
  }
  lanes_ = static_cast<size_t>(std::max(1, options_.writers_per_root));
  for (size_t i = 0; i < layout_.roots.size() * lanes_; ++i) {
    auto root = std::make_unique<Root>();
    root->index = static_cast<int>(i / lanes_);
    root->dir = layout_.rootDir(options_.session, root->index);
    root->direct_io = options_.direct_io;
    // Reserved ahead in all, at most an eighth of the free space: on a nearly full disk the
    // reservations of some cameras must not starve the writes of others.
    const uint64_t cams =
        (layout_.cameras.size() + layout_.roots.size() - 1) / layout_.roots.size();
    const uint64_t share = freeBytes(fs::is_directory(root->dir) ? root->dir : options_.session) /
                           (8 * std::max<uint64_t>(1, cams));
    root->preallocate = std::min(options_.preallocate_bytes, share) / kRecordAlign * kRecordAlign;
    roots_.push_back(std::move(root));
  }
  std::error_code ec;
  for (size_t c = 0; c < layout_.cameras.size(); ++c) {
    const fs::path d = layout_.segmentPath(options_.session, c, 0).parent_path();
    if (fs::exists(d))
      throw StoreError(d.string() + ": exists already; a store never writes over frames");
    fs::create_directories(d, ec);
    if (ec) throw StoreError(d.string() + ": cannot create: " + ec.message());
  }
  saveLayout(options_.session, layout_);
  const fs::path log = options_.session / "sets.jsonl";
  log_fd_ = ::open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (log_fd_ < 0) throw StoreError(log.string() + ": cannot create: " + errnoText(errno));
  reserveLog();
  opened_ns_ = monotonicNowNs();
  last_sync_ns_ = opened_ns_;
  for (auto& r : roots_) {
    Root* root = r.get();
    root->thread = std::thread([this, root] {
      pthread_setname_np(pthread_self(), ("store-w" + std::to_string(root->index)).c_str());
      writeLoop(*root);
    });
  }
  if (options_.codec == Codec::kLz4) {
    int n = options_.compress_threads;
    if (n <= 0) n = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
    for (int i = 0; i < n; ++i)
      compressors_.emplace_back([this] {
        pthread_setname_np(pthread_self(), "store-lz4");
        compressLoop();
      });
  }
}

SessionStore::~SessionStore() {
  finish();
}

bool SessionStore::submit(const FrameSet& set) {
  submitted_++;
  SetLine line;
  line.seq = set.seq;
  if (failed_.load()) {
    dropped_failed_++;
    line.dropped = kDropFailed;
    commit(line, false, kDropFailed);
    return false;
  }
  // A frame whose buffer is not its header's size would be written unreadable: the assembler
  // refuses such frames, and should one come here all the same the set is dropped and counted
  // (its records could not be read back), never recorded at the wrong size.
  for (const FrameRef& f : set.frames)
    if (const PooledBuffer* b = f.buffer.get();
        b && b->size != static_cast<size_t>(b->width) * static_cast<size_t>(b->height) *
                            static_cast<size_t>(bytesPerPixel(b->format))) {
      dropped_write_++;
      line.dropped = kDropWrite;
      commit(line, false, kDropWrite);
      return false;
    }
  const uint64_t bytes = setBytes(set);
  const uint64_t held = held_bytes_.load();
  if (held + bytes > options_.budget_bytes && held > 0) {
    dropped_backlog_++;
    line.dropped = kDropBacklog;
    commit(line, false, kDropBacklog);
    return false;
  }
  held_bytes_ += bytes;
  atomicMax(held_peak_, held + bytes);
  atomicMax(queued_peak_, ++queued_sets_);
  auto job = std::make_shared<SetJob>();
  job->line.seq = set.seq;
  job->line.outcome = set.complete() ? "complete" : "partial";
  job->line.trigger_ns = set.trigger_ns;
  job->set = set;  // shares the buffers
  job->refs.assign(set.frames.size(), RecordRef{});
  std::vector<size_t> present;
  for (size_t c = 0; c < set.frames.size(); ++c)
    if (set.frames[c].buffer) present.push_back(c);
  if (present.empty()) {  // a set with no frames at all is recorded as such
    job->remaining = 1;
    recordDone(job, true);
    return true;
  }
  job->remaining = static_cast<int>(present.size());
  if (options_.codec == Codec::kLz4) {
    {
      MutexLock lock(compress_mutex_);
      for (size_t c : present)
        compress_queue_.push_back(Item{job, c, {}});
    }
    compress_ready_.notify_all();
  } else {
    for (size_t c : present) {
      Root& root = writerOf(c);
      {
        MutexLock lock(root.mutex);
        root.queue.push_back(Item{job, c, {}});
      }
      root.ready.notify_one();
    }
  }
  return true;
}

void SessionStore::compressLoop() {
  for (;;) {
    Item item;
    {
      MutexLock lock(compress_mutex_);
      lock.wait(compress_ready_, [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(compress_mutex_) {
        return !compress_queue_.empty() || closing_;
      });
      if (compress_queue_.empty()) return;
      item = std::move(compress_queue_.front());
      compress_queue_.pop_front();
    }
    const int64_t t0 = threadCpuNs();
    FrameRef& f = item.job->set.frames[item.camera];
    const PooledBuffer& b = *f.buffer.get();
    item.payload.reserve(b.size / 2);
    encodePayload(Codec::kLz4, b.format, b.width, b.height, b.data, b.size, &item.payload);
    compress_cpu_ns_ += threadCpuNs() - t0;
    Root& root = writerOf(item.camera);
    {
      MutexLock lock(root.mutex);
      root.queue.push_back(std::move(item));
    }
    root.ready.notify_one();
  }
}

void SessionStore::writeLoop(Root& root) {
  for (;;) {
    Item item;
    {
      MutexLock lock(root.mutex);
      lock.wait(root.ready, [&]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(root.mutex) {
        return !root.queue.empty() || root.closing;
      });
      if (root.queue.empty()) break;
      item = std::move(root.queue.front());
      root.queue.pop_front();
    }
    const int64_t t0 = threadCpuNs();
    writeItem(root, item);
    if (!root.failed) syncIfDue();
    write_cpu_ns_ += threadCpuNs() - t0;
  }
  for (auto& [c, s] : root.segments) {
    // Blocks preallocated past the end go back; then the data reaches the disk.
    if (::ftruncate(s.fd, static_cast<off_t>(s.size)) != 0 && !root.failed)
      failRoot(root, s.path.string() + ": truncate: " + errnoText(errno));
    ::fdatasync(s.fd);
    untrackSegment(s.fd);
    ::close(s.fd);
  }
  root.segments.clear();
}

void SessionStore::syncIfDue() {
  if (options_.sync_interval_ms <= 0) return;
  const int64_t period = static_cast<int64_t>(options_.sync_interval_ms) * 1000000;
  if (monotonicNowNs() - last_sync_ns_.load() <= period) return;
  // Under the sync lock, which a line with records takes to join the log (recordDone): none
  // joins between the segments' sync and the log's, and every record of a line already there
  // was written before it, to a segment in segment_fds_ or to one synced when it closed. Lines
  // without records (sets dropped, sets without frames) join meanwhile: the assembler's thread,
  // which commits them, never waits for a sync. Another writer may have synced meanwhile.
  MutexLock lock(sync_mutex_);
  const int64_t now = monotonicNowNs();
  if (now - last_sync_ns_.load() <= period) return;
  for (const int fd : segment_fds_)
    ::fdatasync(fd);
  int log = -1;
  {
    MutexLock c(commit_mutex_);
    log = log_fd_;  // closed only by finish(), once the writers (who sync) have ended
  }
  if (log >= 0) ::fdatasync(log);
  last_sync_ns_ = now;
}

void SessionStore::trackSegment(int fd) {
  MutexLock lock(sync_mutex_);
  segment_fds_.insert(fd);
}

void SessionStore::untrackSegment(int fd) {
  MutexLock lock(sync_mutex_);
  segment_fds_.erase(fd);
}

void SessionStore::writeItem(Root& root, Item& item) {
  SetJob& job = *item.job;
  FrameRef& f = job.set.frames[item.camera];
  auto done = [&](bool ok) {
    const uint64_t raw = f.buffer ? f.buffer->size : item.payload.size();
    f.buffer.reset();  // back to the camera's pool
    item.payload = {};
    release(raw);
    recordDone(item.job, ok);
  };
  if (root.failed) return done(false);
  const PooledBuffer& b = *f.buffer.get();
  const uint8_t* payload = item.payload.empty() ? b.data : item.payload.data();
  const size_t payload_bytes = item.payload.empty() ? b.size : item.payload.size();
  RecordHeader h;
  h.seq = job.set.seq;
  h.camera = static_cast<uint32_t>(item.camera);
  h.status = f.status;
  h.frame_id = f.frame_id;
  h.camera_timestamp_ns = f.camera_timestamp_ns;
  h.host_timestamp_ns = f.host_timestamp_ns;
  h.trigger_ns = job.set.trigger_ns;
  h.format = b.format;
  h.width = static_cast<uint32_t>(b.width);
  h.height = static_cast<uint32_t>(b.height);
  h.codec = item.payload.empty() ? Codec::kRaw : Codec::kLz4;
  h.payload_bytes = payload_bytes;
  h.raw_bytes = b.size;
  h.record_bytes = recordBytes(payload_bytes);
  h.camera_name = layout_.cameras[item.camera];
  h.payload_crc = crc32c(payload, payload_bytes);
  const size_t rb = h.record_bytes;
  if (root.block_bytes < rb) {
    std::free(root.block);
    root.block = static_cast<uint8_t*>(std::aligned_alloc(kRecordAlign, rb));
    root.block_bytes = root.block ? rb : 0;
    if (!root.block) {
      failRoot(root, "store: out of memory for a " + std::to_string(rb) + "-byte record");
      return done(false);
    }
  }
  encodeHeader(h, root.block);
  std::memcpy(root.block + kHeaderBytes, payload, payload_bytes);
  std::memset(root.block + kHeaderBytes + payload_bytes, 0, rb - kHeaderBytes - payload_bytes);

  Segment& s = root.segments[item.camera];
  if (s.fd >= 0 && s.size > 0 && s.size + rb > options_.segment_bytes) {
    if (::ftruncate(s.fd, static_cast<off_t>(s.size)) != 0) {
      failRoot(root, s.path.string() + ": truncate: " + errnoText(errno));
      return done(false);
    }
    ::fdatasync(s.fd);
    untrackSegment(s.fd);
    ::close(s.fd);
    const uint32_t next = s.index + 1;
    s = Segment{};
    s.index = next;
  }
  if (s.fd < 0) {
    s.path = layout_.segmentPath(options_.session, item.camera, s.index);
    const int flags = O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC;
    if (root.direct_io) {
      s.fd = ::open(s.path.c_str(), flags | O_DIRECT, 0644);
      s.direct = s.fd >= 0;
      if (s.fd < 0 && errno == EINVAL) root.direct_io = false;  // e.g. tmpfs
    }
    if (s.fd < 0) s.fd = ::open(s.path.c_str(), flags, 0644);
    if (s.fd < 0) {
      failRoot(root, s.path.string() + ": cannot create: " + errnoText(errno));
      return done(false);
    }
    trackSegment(s.fd);
    root.direct_in_use = s.direct;
  }
  if (root.preallocate > 0 && s.size + rb > s.allocated) {
    // KEEP_SIZE: the file's length stays what was written, so a crash leaves no zeros behind.
    // Preallocation only helps: when the disk cannot reserve the chunk ahead the write itself
    // says whether the record fits.
    const uint64_t want = std::max<uint64_t>(root.preallocate, rb);
    if (::fallocate(s.fd, FALLOC_FL_KEEP_SIZE, static_cast<off_t>(s.allocated),
                    static_cast<off_t>(want)) == 0)
      s.allocated += want;
    else if (errno == ENOSPC)
      s.allocated = s.size;  // try again at the next record
    else
      s.allocated = UINT64_MAX;  // not supported here: write without preallocation
  }
  size_t off = 0;
  while (off < rb) {
    const ssize_t n = ::pwrite(s.fd, root.block + off, rb - off, static_cast<off_t>(s.size + off));
    if (n > 0) {
      off += static_cast<size_t>(n);
      continue;
    }
    if (n < 0 && errno == EINTR) continue;
    if (n < 0 && errno == ENOSPC && root.preallocate > 0) {
      // Full, perhaps only of our own reservations: give them back and try once more. This
      // segment is cut to its last whole record too, so the record is written again from its
      // start (the part already written is gone: continuing at `off` would commit a record
      // whose header is a hole of zeros).
      for (auto& [c, other] : root.segments) {
        if (::ftruncate(other.fd, static_cast<off_t>(other.size)) == 0)
          other.allocated = other.size;
      }
      root.preallocate = 0;
      off = 0;
      continue;
    }
    if (n < 0 && errno == EINVAL && s.direct) {
      // The filesystem refused this O_DIRECT write after all: go on buffered.
      const int fd = ::open(s.path.c_str(), O_WRONLY | O_CLOEXEC);
      if (fd >= 0) {
        trackSegment(fd);
        untrackSegment(s.fd);
        ::close(s.fd);
        s.fd = fd;
        s.direct = false;
        root.direct_io = false;
        root.direct_in_use = false;
        continue;
      }
    }
    failRoot(root, s.path.string() + " @ " + std::to_string(s.size) +
                       ": write: " + errnoText(n < 0 ? errno : ENOSPC));
    return done(false);
  }
  job.refs[item.camera] = {static_cast<int>(item.camera), s.index, s.size};
  s.size += rb;
  root.bytes_written += rb;
  frames_written_++;
  raw_bytes_ += b.size;
  payload_bytes_ += payload_bytes;
  disk_bytes_ += rb;
  done(true);
}

void SessionStore::release(uint64_t bytes) {
  held_bytes_ -= bytes;
}

void SessionStore::recordDone(const std::shared_ptr<SetJob>& job, bool ok) {
  if (!ok) job->failed = true;
  if (job->remaining.fetch_sub(1, std::memory_order_acq_rel) != 1) return;
  queued_sets_--;
  if (job->failed) {
    dropped_write_++;
    SetLine line;
    line.seq = job->line.seq;
    line.dropped = kDropWrite;
    commit(line, false, kDropWrite);
    return;
  }
  SetLine& line = job->line;
  for (const auto& r : job->refs)
    if (r.camera >= 0) line.records.push_back(r);
  // Recorded only once its line is in the log: records without one are not a recorded set
  // (repair may still recover them from the segments). A line with records waits for a sync
  // under way (syncIfDue).
  bool committed = false;
  if (line.records.empty()) {
    committed = commit(line, true, "");
  } else {
    MutexLock syncing(sync_mutex_);
    committed = commit(line, true, "");
  }
  if (committed)
    recorded_++;
  else
    dropped_write_++;
}

void SessionStore::reserveLog() {
  // Room for the log's next lines, reserved ahead (the file's length stays what was written):
  // when the segments fill the disk, the lines that say which sets were recorded or dropped
  // still fit. At most 1/64 of the free space, so that a small disk keeps room for frames.
  const uint64_t want =
      std::clamp<uint64_t>(freeBytes(options_.session) / 64 / 4096 * 4096, 4096, kLogReserveBytes);
  if (::fallocate(log_fd_, FALLOC_FL_KEEP_SIZE, static_cast<off_t>(log_reserved_),
                  static_cast<off_t>(want)) == 0)
    log_reserved_ += want;
}

bool SessionStore::commit(const SetLine& line, bool recorded, const std::string& cause) {
  const std::string text = encodeSetLine(line);
  MutexLock lock(commit_mutex_);
  bool written = log_fd_ >= 0;
  if (log_fd_ >= 0) {
    if (log_size_ + text.size() + 2048 > log_reserved_) reserveLog();
    // One write() per line: after kill -9 the log ends on a whole line or a torn one, which
    // readers skip.
    const ssize_t n = ::write(log_fd_, text.data(), text.size());
    if (n == static_cast<ssize_t>(text.size())) {
      log_size_ += text.size();
    } else {
      // A line cut short (disk full) is cut off again: the next line appended to it would
      // merge with it and hide both sets from every reader.
      const int err = n < 0 ? errno : ENOSPC;
      if (n > 0 && ::ftruncate(log_fd_, static_cast<off_t>(log_size_)) != 0 && failure_.empty())
        failure_ = "sets.jsonl: cannot cut back a torn line: " + errnoText(errno);
      if (failure_.empty()) failure_ = "sets.jsonl: write: " + errnoText(err);
      failed_ = true;  // later sets could not be committed either: dropped as storage_failed
      written = false;
    }
  }
  const bool ok = recorded && written;
  fates_[line.seq] = SetFate{true, ok, ok || !recorded ? cause : std::string(kDropWrite)};
  fate_ready_.notify_all();
  return written;
}

void SessionStore::failRoot(Root& root, const std::string& why) {
  root.failed = true;
  failed_ = true;
  MutexLock lock(commit_mutex_);
  if (root.failure.empty()) root.failure = why;
  if (failure_.empty()) failure_ = "storage root " + root.dir.string() + ": " + why;
}

void SessionStore::finish() {
  {
    MutexLock lock(compress_mutex_);
    if (closing_) return;
    closing_ = true;
  }
  compress_ready_.notify_all();
  for (auto& t : compressors_)
    t.join();
  for (auto& r : roots_) {
    {
      MutexLock lock(r->mutex);
      r->closing = true;
    }
    r->ready.notify_all();
  }
  for (auto& r : roots_)
    if (r->thread.joinable()) r->thread.join();
  MutexLock lock(commit_mutex_);
  if (log_fd_ >= 0) {
    // The reservation past the last line goes back (a truncate to the length frees it).
    if (log_reserved_ > log_size_ && ::ftruncate(log_fd_, static_cast<off_t>(log_size_)) != 0 &&
        failure_.empty())
      failure_ = "sets.jsonl: truncate: " + errnoText(errno);
    ::fdatasync(log_fd_);
    ::close(log_fd_);
    log_fd_ = -1;
  }
  if (lock_fd_ >= 0) {
    ::close(lock_fd_);  // lets go of the flock
    lock_fd_ = -1;
  }
  finished_ = true;
  fate_ready_.notify_all();
}

SetFate SessionStore::takeFate(uint64_t seq, int timeout_ms) {
  MutexLock lock(commit_mutex_);
  lock.waitFor(fate_ready_, std::chrono::milliseconds(timeout_ms),
               [&]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(commit_mutex_) {
                 return fates_.count(seq) || finished_;
               });
  const auto it = fates_.find(seq);
  if (it == fates_.end()) return {};
  const SetFate f = it->second;
  fates_.erase(it);
  return f;
}

std::string SessionStore::failure() const {
  MutexLock lock(commit_mutex_);
  return failure_;
}

StoreStats SessionStore::stats() const {
  StoreStats s;
  s.submitted = submitted_;
  s.recorded = recorded_;
  s.dropped_backlog = dropped_backlog_;
  s.dropped_failed = dropped_failed_;
  s.dropped_write = dropped_write_;
  s.frames_written = frames_written_;
  s.raw_bytes = raw_bytes_;
  s.payload_bytes = payload_bytes_;
  s.disk_bytes = disk_bytes_;
  s.held_bytes = held_bytes_;
  s.held_peak_bytes = held_peak_;
  s.queued_sets = queued_sets_;
  s.queued_peak_sets = queued_peak_;
  s.compress_cpu_s = compress_cpu_ns_ / 1e9;
  s.write_cpu_s = write_cpu_ns_ / 1e9;
  s.seconds = (monotonicNowNs() - opened_ns_) / 1e9;
  {
    MutexLock lock(commit_mutex_);  // guards the failure strings
    s.failure = failure_;
    for (size_t i = 0; i < roots_.size(); i += lanes_) {
      RootStats rs{roots_[i]->dir, false, 0, 0, ""};
      for (size_t l = i; l < i + lanes_; ++l) {
        const Root& r = *roots_[l];
        rs.direct_io = rs.direct_io || r.direct_in_use.load();
        rs.bytes_written += r.bytes_written.load();
        if (rs.failure.empty()) rs.failure = r.failure;
      }
      s.roots.push_back(rs);
    }
  }
  // statvfs outside the lock: the writers commit under it.
  for (auto& r : s.roots)
    r.free_bytes = freeBytes(r.path);
  return s;
}

SessionStore::Root& SessionStore::writerOf(size_t camera) {
  const size_t roots = layout_.roots.size();
  return *roots_[static_cast<size_t>(layout_.rootOf(camera)) * lanes_ + (camera / roots) % lanes_];
}

}  // namespace handscan::store
