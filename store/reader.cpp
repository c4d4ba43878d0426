#include "store/reader.h"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <ctime>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "store/manifest.h"

namespace handscan::store {
namespace fs = std::filesystem;

namespace {

// A file descriptor closed on scope exit.
struct Fd {
  int fd = -1;
  explicit Fd(const fs::path& p) : fd(::open(p.c_str(), O_RDONLY | O_CLOEXEC)) {}
  ~Fd() {
    if (fd >= 0) ::close(fd);
  }
  Fd(const Fd&) = delete;
  Fd& operator=(const Fd&) = delete;
};

bool preadAll(int fd, uint8_t* out, size_t bytes, uint64_t offset) {
  size_t done = 0;
  while (done < bytes) {
    const ssize_t n = ::pread(fd, out + done, bytes - done, static_cast<off_t>(offset + done));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return false;
    done += static_cast<size_t>(n);
  }
  return true;
}

std::string where(const fs::path& p, uint64_t offset) {
  return p.string() + " @ " + std::to_string(offset);
}

// The commit log's lines: whole valid ones, their text, and the problems.
struct LogRead {
  std::vector<std::pair<SetLine, std::string>> lines;
  std::vector<std::string> problems;
  bool clean_end = true;  // the file ends with a newline (or is empty)
};

LogRead readLog(const fs::path& session) {
  LogRead r;
  const fs::path p = session / "sets.jsonl";
  std::error_code ec;
  if (fs::is_directory(p, ec)) {
    r.problems.push_back(p.string() + ": a folder, not the commit log (no set can be read)");
    return r;
  }
  std::ifstream f(p, std::ios::binary);
  if (!f) {
    r.problems.push_back(p.string() + ": missing (no set was committed)");
    return r;
  }
  std::stringstream ss;
  ss << f.rdbuf();
  const std::string all = ss.str();
  r.clean_end = all.empty() || all.back() == '\n';
  size_t start = 0, n = 0;
  while (start < all.size()) {
    size_t end = all.find('\n', start);
    const bool last = end == std::string::npos;
    if (last) end = all.size();
    const std::string text = all.substr(start, end - start);
    ++n;
    std::string why;
    if (auto line = decodeSetLine(text, &why)) {
      if (last)  // no newline after it: the write may have been cut even if it parses
        r.problems.push_back(p.string() + " line " + std::to_string(n) +
                             ": no newline at the end (kept: it is a whole line)");
      r.lines.emplace_back(*line, text);
    } else if (!text.empty()) {
      r.problems.push_back(p.string() + " line " + std::to_string(n) + ": " + why +
                           (last ? " (a torn tail: skipped)" : " (skipped)"));
    }
    start = end + 1;
  }
  return r;
}

bool verifyPayload(const fs::path& path, const ScannedRecord& r, std::string* why) {
  Fd fd(path);
  std::vector<uint8_t> payload(r.header.payload_bytes);
  if (fd.fd < 0 || !preadAll(fd.fd, payload.data(), payload.size(), r.ref.offset + kHeaderBytes)) {
    *why = "payload cannot be read";
    return false;
  }
  if (crc32c(payload.data(), payload.size()) != r.header.payload_crc) {
    *why = "payload CRC mismatch";
    return false;
  }
  return true;
}

}  // namespace

SessionReader::SessionReader(const fs::path& session) : session_(session) {
  layout_ = loadLayout(session);
  LogRead log = readLog(session);
  problems_ = std::move(log.problems);
  std::set<uint64_t> seen;
  for (auto& [line, text] : log.lines) {
    if (!seen.insert(line.seq).second) continue;  // a later repeat of a seq adds nothing
    if (!line.dropped.empty()) {
      dropped_.push_back({line.seq, line.dropped});
      continue;
    }
    bool ok = true;
    for (const auto& r : line.records)
      if (r.camera < 0 || static_cast<size_t>(r.camera) >= layout_.cameras.size()) ok = false;
    if (!ok) {
      problems_.push_back("sets.jsonl: set " + std::to_string(line.seq) +
                          ": a record names a camera the layout does not have (skipped)");
      continue;
    }
    sets_.push_back(std::move(line));
  }
  std::sort(sets_.begin(), sets_.end(),
            [](const SetLine& a, const SetLine& b) { return a.seq < b.seq; });
  std::sort(dropped_.begin(), dropped_.end(),
            [](const DroppedSet& a, const DroppedSet& b) { return a.seq < b.seq; });
}

fs::path SessionReader::segmentPath(size_t camera, uint32_t segment) const {
  return layout_.segmentPath(session_, camera, segment);
}

bool SessionReader::read(const SetLine& set, size_t camera, StoredFrame* frame) const {
  const auto it = std::find_if(set.records.begin(), set.records.end(), [&](const RecordRef& r) {
    return r.camera == static_cast<int>(camera);
  });
  if (it == set.records.end()) return false;
  const fs::path path = segmentPath(camera, it->segment);
  Fd fd(path);
  if (fd.fd < 0) throw StoreError(path.string() + ": cannot open: " + std::strerror(errno));
  uint8_t head[kHeaderBytes];
  if (!preadAll(fd.fd, head, kHeaderBytes, it->offset))
    throw StoreError(where(path, it->offset) + ": torn record: the header is cut off");
  std::string why;
  if (decodeHeader(head, &frame->header, &why) != HeaderCheck::kOk)
    throw StoreError(where(path, it->offset) + ": bad record header: " + why);
  const RecordHeader& h = frame->header;
  if (h.seq != set.seq || h.camera != camera)
    throw StoreError(where(path, it->offset) + ": the record is of set " + std::to_string(h.seq) +
                     " camera " + std::to_string(h.camera) + ", the log says set " +
                     std::to_string(set.seq) + " camera " + std::to_string(camera));
  // Before anything is allocated for it: the record must fit in its file.
  struct stat st {};
  if (::fstat(fd.fd, &st) != 0 ||
      it->offset + kHeaderBytes + h.payload_bytes > static_cast<uint64_t>(st.st_size))
    throw StoreError(where(path, it->offset) + ": torn record: the payload (" +
                     std::to_string(h.payload_bytes) + " bytes) runs past the end of the file");
  std::vector<uint8_t> stored;
  frame->pixels.resize(h.raw_bytes);
  uint8_t* dst = h.codec == Codec::kRaw ? frame->pixels.data()
                                        : (stored.resize(h.payload_bytes), stored.data());
  if (!preadAll(fd.fd, dst, h.payload_bytes, it->offset + kHeaderBytes))
    throw StoreError(where(path, it->offset) + ": torn record: the payload is cut off");
  if (crc32c(dst, h.payload_bytes) != h.payload_crc)
    throw StoreError(where(path, it->offset) + ": payload CRC mismatch (the record is corrupt)");
  if (h.codec != Codec::kRaw) {
    try {
      decodePayload(h, stored.data(), frame->pixels.data());
    } catch (const StoreError& e) {
      throw StoreError(where(path, it->offset) + ": " + e.what());
    }
  }
  return true;
}

SegmentScan scanSegments(const fs::path& session, const StoreLayout& layout, bool verify_payload,
                         const std::function<void(size_t, size_t)>& progress) {
  SegmentScan out;
  const size_t cams = layout.cameras.size();
  for (size_t c = 0; c < cams; ++c) {
    for (uint32_t seg = 0;; ++seg) {
      const fs::path path = layout.segmentPath(session, c, seg);
      std::error_code ec;
      const uint64_t size = fs::file_size(path, ec);
      if (ec) break;
      Fd fd(path);
      if (fd.fd < 0) {
        out.problems.push_back(path.string() + ": cannot open: " + std::strerror(errno));
        break;
      }
      uint64_t offset = 0;
      uint8_t head[kHeaderBytes];
      while (offset + kHeaderBytes <= size) {
        ScannedRecord r;
        std::string why;
        const bool read = preadAll(fd.fd, head, kHeaderBytes, offset);
        if (read && decodeHeader(head, &r.header, &why) == HeaderCheck::kOk &&
            offset + r.header.record_bytes <= size) {
          // A record of another camera where the layout puts this one's (store.json's cameras
          // changed or reordered): not this camera's frame, and no index of the layout's.
          if (r.header.camera != c) {
            out.problems.push_back(where(path, offset) + ": set " + std::to_string(r.header.seq) +
                                   ": a record of camera " + std::to_string(r.header.camera) +
                                   " in " + layout.cameras[c] + "'s segments (skipped)");
            offset += r.header.record_bytes;
            continue;
          }
          r.ref = {static_cast<int>(c), seg, offset};
          if (verify_payload && !verifyPayload(path, r, &why)) {
            r.payload_ok = false;
            out.problems.push_back(where(path, offset) + ": set " + std::to_string(r.header.seq) +
                                   ": " + why + " (skipped)");
          }
          out.records.push_back(r);
          offset += r.header.record_bytes;
          continue;
        }
        if (read && why.empty()) why = "the record runs past the end of the file";
        // Search forward for the next good header, one 4 KiB block at a time.
        const uint64_t bad = offset;
        uint64_t next = offset + kRecordAlign;
        RecordHeader probe;
        for (; next + kHeaderBytes <= size; next += kRecordAlign)
          if (preadAll(fd.fd, head, kHeaderBytes, next) &&
              decodeHeader(head, &probe) == HeaderCheck::kOk)
            break;
        const bool tail = next + kHeaderBytes > size;
        out.problems.push_back(
            where(path, bad) + ": " + why +
            (tail ? " (a torn tail: " + std::to_string(size - bad) + " bytes skipped)"
                  : " (" + std::to_string(next - bad) + " bytes skipped to the next good record)"));
        offset = tail ? size : next;
      }
      if (offset < size && offset + kHeaderBytes > size)
        out.problems.push_back(where(path, offset) + ": a torn tail: " +
                               std::to_string(size - offset) + " bytes, less than a header");
    }
    if (progress) progress(c + 1, cams);
  }
  return out;
}

namespace {
// Truncates `file` to its length when more than two pages are allocated past its end (a
// killed writer's fallocate KEEP_SIZE reservation); returns the bytes given back.
uint64_t releaseReservation(const fs::path& file) {
  const int fd = ::open(file.c_str(), O_WRONLY | O_CLOEXEC);
  if (fd < 0) return 0;
  uint64_t released = 0;
  struct stat st {};
  if (::fstat(fd, &st) == 0 &&
      static_cast<uint64_t>(st.st_blocks) * 512 > static_cast<uint64_t>(st.st_size) + 4096 * 2) {
    if (::ftruncate(fd, st.st_size) == 0)
      released = static_cast<uint64_t>(st.st_blocks) * 512 - static_cast<uint64_t>(st.st_size);
  }
  ::close(fd);
  return released;
}
}  // namespace

RepairReport repairSession(const fs::path& session,
                           const std::function<void(size_t, size_t)>& progress) {
  RepairReport rep;
  const StoreLayout layout = loadLayout(session);
  // A session still being recorded holds its lock (writer.h): never repair under a writer.
  Fd lock(session / "session.lock");
  if (lock.fd >= 0 && ::flock(lock.fd, LOCK_SH | LOCK_NB) != 0)
    throw StoreError(session.string() + ": a running process is recording this session");
  LogRead log = readLog(session);
  rep.problems = log.problems;
  std::set<uint64_t> committed;
  for (const auto& [line, text] : log.lines)
    committed.insert(line.seq);
  rep.committed = committed.size();

  const SegmentScan scan = scanSegments(session, layout, false, progress);
  for (const auto& p : scan.problems)
    rep.problems.push_back(p);
  rep.bad_records = scan.problems.size();
  std::map<uint64_t, std::vector<const ScannedRecord*>> pending;
  for (const auto& r : scan.records)
    if (!committed.count(r.header.seq)) pending[r.header.seq].push_back(&r);

  // How many cameras the set had, where framesets.csv says (a partial set is whole without them).
  std::map<uint64_t, size_t> present;
  if (std::ifstream f(session / "framesets.csv"); f) {
    std::string row;
    std::getline(f, row);
    while (std::getline(f, row)) {
      std::stringstream s(row);
      std::string seq, outcome, n;
      if (std::getline(s, seq, ',') && std::getline(s, outcome, ',') && std::getline(s, n, ','))
        try {
          present[std::stoull(seq)] = std::stoull(n);
        } catch (const std::exception&) {
        }
    }
  }
  std::string added;
  for (auto& [seq, recs] : pending) {
    std::sort(recs.begin(), recs.end(), [](const ScannedRecord* a, const ScannedRecord* b) {
      return a->header.camera < b->header.camera;
    });
    bool ok = true;
    for (const ScannedRecord* r : recs) {
      std::string why;
      if (!verifyPayload(layout.segmentPath(session, r->header.camera, r->ref.segment), *r, &why)) {
        rep.problems.push_back(
            where(layout.segmentPath(session, r->header.camera, r->ref.segment), r->ref.offset) +
            ": set " + std::to_string(seq) + ": " + why);
        ++rep.bad_records;
        ok = false;
      }
    }
    const auto known = present.find(seq);
    const size_t expected = known != present.end() ? known->second : layout.cameras.size();
    if (!ok || recs.size() != expected) {
      ++rep.incomplete;
      rep.problems.push_back("set " + std::to_string(seq) + ": " + std::to_string(recs.size()) +
                             " of " + std::to_string(expected) +
                             " records written before the process stopped: not committed "
                             "(its records stay in the segments)");
      continue;
    }
    SetLine line;
    line.seq = seq;
    line.outcome = recs.size() == layout.cameras.size() ? "complete" : "partial";
    line.trigger_ns = recs.front()->header.trigger_ns;
    line.recovered = true;
    for (const ScannedRecord* r : recs)
      line.records.push_back(r->ref);
    added += encodeSetLine(line);
    ++rep.recovered;
  }
  // The space a killed daemon held back for its last writes (session_recorder.h).
  {
    std::error_code ec;
    const uint64_t held = fs::file_size(session / "reserve.bin", ec);
    if (!ec && fs::remove(session / "reserve.bin", ec)) rep.released_bytes += held;
  }
  // A killed writer left its segments' and its log's reservations (fallocate KEEP_SIZE)
  // allocated past their ends: a truncate to each one's length gives them back to the disk.
  for (size_t c = 0; c < layout.cameras.size(); ++c)
    for (uint32_t k = 0;; ++k) {
      const fs::path seg = layout.segmentPath(session, c, k);
      if (!fs::exists(seg)) break;
      rep.released_bytes += releaseReservation(seg);
    }
  if (!added.empty() || !log.clean_end) {
    std::string text;
    for (const auto& [line, t] : log.lines)
      text += t + "\n";
    writeFileAtomic(session / "sets.jsonl", text + added);
    rep.log_rewritten = true;
  } else {
    rep.released_bytes += releaseReservation(session / "sets.jsonl");
  }

  std::optional<SessionManifest> manifest;
  try {
    manifest = SessionManifest::read(session);
  } catch (const ManifestError& e) {
    // The log is repaired all the same; the manifest is left as it is, and said so.
    rep.problems.push_back(e.path().string() + ": unreadable, left as it is: " + e.why());
    return rep;
  }
  const bool had_manifest = manifest.has_value();
  if (!manifest) {
    // Killed while the session started: its store was open, its first manifest not yet
    // written. It gets one, so that it is listed, read and never taken for a live session.
    nlohmann::json doc = {{"name", session.filename().string()},
                          {"state", "starting"},
                          {"note",
                           "the recording process stopped before it wrote this session's "
                           "manifest; repair wrote this one"}};
    manifest.emplace(std::move(doc));
  }
  {
    nlohmann::json& m = manifest->json();
    rep.previous_state = had_manifest ? manifest->stateName() : "no manifest";
    const bool unfinished = isUnfinished(manifest->state());
    if (unfinished || rep.log_rewritten) {
      if (unfinished) manifest->setState(ManifestState::kInterrupted);
      // The counts the killed daemon last wrote lag behind its log: the log's count now.
      if (m.contains("store") && m["store"].is_object()) {
        size_t recorded = rep.recovered;
        for (const auto& [line, t] : log.lines)
          recorded += line.dropped.empty() ? 1 : 0;
        m["store"]["sets_recorded"] = recorded;
      }
      const std::time_t now = std::time(nullptr);
      char buf[32];
      std::strftime(buf, sizeof buf, "%FT%TZ", std::gmtime(&now));
      m["repair"] = {{"when_utc", buf},
                     {"previous_state", rep.previous_state},
                     {"committed", rep.committed},
                     {"recovered", rep.recovered},
                     {"incomplete", rep.incomplete},
                     {"bad_records", rep.bad_records}};
      manifest->write(session);
    }
  }
  return rep;
}

}  // namespace handscan::store
