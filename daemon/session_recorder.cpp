#include "daemon/session_recorder.h"

#include <fcntl.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <algorithm>
#include <stdexcept>

#include "core/rigid.h"
#include "store/manifest.h"

namespace handscan {
namespace fs = std::filesystem;

SessionRecorder::SessionRecorder(RecorderOptions options) : options_(std::move(options)) {
  fs::create_directories(options_.dir / "results");
  auto open = [&](const fs::path& p, const char* header) {
    FILE* f = std::fopen(p.c_str(), "w");
    if (!f) throw std::runtime_error(p.string() + ": cannot create");
    std::fputs(header, f);
    std::fflush(f);
    return f;
  };
  triggers_ =
      open(options_.dir / "triggers.csv", "seq,planned_ns,actual_ns,lateness_us,projector\n");
  sets_ = open(options_.dir / "framesets.csv",
               "seq,outcome,cameras_present,missing,recorded,drop_cause,processed,trigger_ns,"
               "emitted_ns,processed_ns,latency_ms\n");
  stats_ = open(options_.dir / "results" / "frame_stats.csv",
                "seq,camera,status,mean_level,green_dots\n");
  // Held back from the frames for the last writes (a disk that fills up must still take the
  // final manifest); a disk already too full for it just goes without.
  if (const int fd = ::open((options_.dir / "reserve.bin").c_str(),
                            O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
      fd >= 0) {
    struct statvfs v {};
    const uint64_t free = ::statvfs(options_.dir.c_str(), &v) == 0
                              ? static_cast<uint64_t>(v.f_bavail) * v.f_frsize
                              : 0;
    const uint64_t bytes = std::min<uint64_t>(kReserveBytes, free / 16);
    if (bytes < 4096 || ::fallocate(fd, 0, 0, static_cast<off_t>(bytes)) != 0) {
      ::close(fd);
      fs::remove(options_.dir / "reserve.bin");
    } else {
      ::close(fd);
    }
  }
  thread_ = std::thread([this] { run(); });
}

SessionRecorder::~SessionRecorder() {
  finish();
}

void SessionRecorder::record(const ResultPtr& r) {
  {
    MutexLock lock(mutex_);
    queue_.push_back(r);
  }
  ready_.notify_one();
}

void SessionRecorder::run() {
  for (;;) {
    ResultPtr r;
    {
      MutexLock lock(mutex_);
      lock.wait(ready_, [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex_) {
        return !queue_.empty() || closing_;
      });
      if (queue_.empty()) return;
      r = std::move(queue_.front());
      queue_.pop_front();
    }
    write(*r);
    written_++;
  }
}

void SessionRecorder::write(const FrameSetResult& r) {
  const auto& names = options_.camera_names;
  std::fprintf(triggers_, "%llu,%lld,%lld,%.1f,%d\n", static_cast<unsigned long long>(r.seq),
               static_cast<long long>(r.planned_ns), static_cast<long long>(r.trigger_ns),
               (r.trigger_ns - r.planned_ns) / 1e3, r.projector_lit ? 1 : 0);
  std::string missing;
  size_t present = 0;
  for (size_t c = 0; c < r.missing.size(); ++c) {
    if (r.missing[c])
      missing += (missing.empty() ? "" : ";") + (c < names.size() ? names[c] : std::to_string(c));
    else
      ++present;
  }
  // The store's verdict on the set; it has one within a write of the set (the store drops
  // rather than waits), so this only waits for the disk to take what it accepted.
  const char* recorded = "";  // (not a std::string: GCC 12's -Wrestrict misfires on it)
  std::string cause;
  if (options_.store) {
    const store::SetFate fate = options_.store->takeFate(r.seq, 60000);
    recorded = fate.known && fate.recorded ? "1" : "0";
    if (!fate.known)
      cause = "unknown";
    else
      cause = fate.cause;
  }
  std::fprintf(sets_, "%llu,%s,%zu,%s,%s,%s,%d,%lld,%lld,%lld,%.3f\n",
               static_cast<unsigned long long>(r.seq), toString(r.outcome), present,
               missing.c_str(), recorded, cause.c_str(), r.processed ? 1 : 0,
               static_cast<long long>(r.trigger_ns), static_cast<long long>(r.emitted_ns),
               static_cast<long long>(r.processed_ns), (r.processed_ns - r.trigger_ns) / 1e6);
  if (r.markers) {
    if (!segments_) {
      segments_ = std::fopen((options_.dir / "results" / "segments.csv").c_str(), "w");
      if (segments_) std::fputs("seq,segment,qw,qx,qy,qz,tx,ty,tz,rms_mm,valid\n", segments_);
    }
    const auto& m = *r.markers;
    for (size_t s = 0; segments_ && s < m.segments.size(); ++s) {
      const SegmentMotion& sm = m.segments[s];
      const std::string name = m.segment_names && s < m.segment_names->size()
                                   ? (*m.segment_names)[s]
                                   : std::to_string(s);
      if (!sm.valid) {
        std::fprintf(segments_, "%llu,%s,,,,,,,,,0\n", static_cast<unsigned long long>(r.seq),
                     name.c_str());
        continue;
      }
      const Eigen::Quaterniond q = canonical(Eigen::Quaterniond(sm.world_from_segment.linear()));
      const Eigen::Vector3d& t = sm.world_from_segment.translation();
      std::fprintf(segments_, "%llu,%s,%.9f,%.9f,%.9f,%.9f,%.4f,%.4f,%.4f,%.4f,1\n",
                   static_cast<unsigned long long>(r.seq), name.c_str(), q.w(), q.x(), q.y(), q.z(),
                   t.x(), t.y(), t.z(), sm.rms_mm);
    }
  }
  if (r.oneshot) {
    if (!oneshot_) {
      oneshot_ = std::fopen((options_.dir / "results" / "oneshot.csv").c_str(), "w");
      if (oneshot_) std::fputs("seq,camera,decoded_px,triangles\n", oneshot_);
    }
    for (const auto& v : r.oneshot->views)
      if (oneshot_)
        std::fprintf(oneshot_, "%llu,%s,%d,%zu\n", static_cast<unsigned long long>(r.seq),
                     v.camera >= 0 && static_cast<size_t>(v.camera) < names.size()
                         ? names[static_cast<size_t>(v.camera)].c_str()
                         : "?",
                     v.decoded_px, v.mesh.mesh.triangles.size());
  }
  if (r.processed)
    for (size_t c = 0; c < r.stats.size(); ++c) {
      if (r.missing[c]) continue;
      std::fprintf(stats_, "%llu,%s,%s,%.2f,%d\n", static_cast<unsigned long long>(r.seq),
                   c < names.size() ? names[c].c_str() : "?", toString(r.status[c]),
                   r.stats[c].mean_level, r.stats[c].green_dots);
    }
  // Flushed per frame set: a killed session stays readable up to here.
  std::fflush(triggers_);
  std::fflush(sets_);
  std::fflush(stats_);
  if (segments_) std::fflush(segments_);
  if (oneshot_) std::fflush(oneshot_);
}

void SessionRecorder::finish() {
  {
    MutexLock lock(mutex_);
    closing_ = true;
  }
  ready_.notify_all();
  if (thread_.joinable()) thread_.join();
  for (FILE** f : {&triggers_, &sets_, &stats_, &segments_, &oneshot_})
    if (*f) {
      std::fclose(*f);
      *f = nullptr;
    }
}

void SessionRecorder::releaseReserve() {
  std::error_code ec;
  fs::remove(options_.dir / "reserve.bin", ec);
}

void SessionRecorder::writeManifest(const nlohmann::json& manifest) {
  try {
    store::SessionManifest(manifest).write(options_.dir);
  } catch (const store::StoreError& e) {
    throw std::runtime_error(e.what());
  }
}

}  // namespace handscan
