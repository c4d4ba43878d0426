// Reading a recorded session's frames: the commit log gives the recorded sets, each record is
// checked (header CRC, payload CRC) as it is read, and the segments can be walked header by
// header to rebuild what the log lost (docs/session-format.md).
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "store/layout.h"

namespace handscan::store {

// A decoded frame.
struct StoredFrame {
  RecordHeader header;
  std::vector<uint8_t> pixels;  // header.raw_bytes: width × height × bytes per pixel
};

struct DroppedSet {
  uint64_t seq = 0;
  std::string cause;
};

// \context Const functions are thread-safe (each read opens its own file descriptor).
class SessionReader {
 public:
  // Reads store.json and sets.jsonl; throws StoreError naming the file when the session has
  // no store or its layout is bad. A torn last line of the log is skipped and reported.
  explicit SessionReader(const std::filesystem::path& session);

  const std::filesystem::path& session() const { return session_; }
  const StoreLayout& layout() const { return layout_; }
  // Recorded sets in seq order; records[] holds the cameras present, in camera order.
  const std::vector<SetLine>& sets() const { return sets_; }
  const std::vector<DroppedSet>& dropped() const { return dropped_; }
  // Log lines that could not be read (a torn tail after kill -9, say), each with why.
  const std::vector<std::string>& problems() const { return problems_; }

  // Reads camera `camera` of set `set` (an entry of sets()). False when the set has no record
  // of it; throws StoreError naming the file, the offset and what is wrong when the record is
  // torn or corrupt.
  bool read(const SetLine& set, size_t camera, StoredFrame* frame) const;
  // The path and offset of a record, for messages and for mapping raw records.
  std::filesystem::path segmentPath(size_t camera, uint32_t segment) const;

 private:
  std::filesystem::path session_;
  StoreLayout layout_;
  std::vector<SetLine> sets_;
  std::vector<DroppedSet> dropped_;
  std::vector<std::string> problems_;
};

// One record found by walking a segment.
struct ScannedRecord {
  RecordHeader header;
  RecordRef ref;
  bool payload_ok = true;  // payload CRC checked and good (or not checked)
};

struct SegmentScan {
  std::vector<ScannedRecord> records;
  std::vector<std::string> problems;  // "FILE @ OFFSET: what" for each skipped stretch
};

// Walks every segment of every camera, header by header. A record whose header is bad is
// skipped by searching forward, 4 KiB at a time, for the next good header; zeros or a short
// record at the end of a file are a torn tail. `verify_payload` also checks the payload CRCs.
SegmentScan scanSegments(const std::filesystem::path& session, const StoreLayout& layout,
                         bool verify_payload,
                         const std::function<void(size_t done, size_t total)>& progress = {});

struct RepairReport {
  size_t committed = 0;    // sets the log already held
  size_t recovered = 0;    // sets whose records were all written but had no line: now committed
  size_t incomplete = 0;   // uncommitted sets with some records missing: left out (records kept)
  size_t bad_records = 0;  // records skipped for a bad CRC or a torn tail
  bool log_rewritten = false;
  uint64_t released_bytes = 0;  // reserved past the segments' ends by the killed writer, freed
  std::string previous_state;   // the manifest's state before repair
  std::vector<std::string> problems;
};

// Rebuilds sets.jsonl from the segments where it lacks sets (keeps every committed line), and
// marks a session that never finished as `interrupted` in its manifest. Idempotent. Throws
// StoreError when the folder is not a session with a store.
RepairReport repairSession(const std::filesystem::path& session,
                           const std::function<void(size_t done, size_t total)>& progress = {});

}  // namespace handscan::store
