// Where a session's records live and how its set commit log reads (docs/session-format.md).
//
//   <session>/store.json              the layout: format, codec, cameras, storage roots, segment
//   size <session>/sets.jsonl              the set commit log: one JSON line per frame set,
//   appended in
//                                     the order sets finish (sort by seq to read in trigger order)
//   <root>/frames/<camera>/seg_NNNNNN.hsr   segment files of records (record.h), per camera
//
// Root 0 is the session folder itself; further roots (other disks) hold
// `<root>/sessions/<name>/frames/...`, named by absolute path in store.json. Camera c writes to
// root c % roots.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "store/record.h"

namespace handscan::store {

struct StoreLayout {
  Codec codec = Codec::kRaw;
  uint64_t segment_bytes = 1ull << 30;  // a segment rolls over once it holds this much
  std::vector<std::string> cameras;     // rig order
  // Folders that hold `frames/` (root 0: the session folder; relative paths are relative to it).
  std::vector<std::filesystem::path> roots;

  int rootOf(size_t camera) const { return static_cast<int>(camera % roots.size()); }
  std::filesystem::path rootDir(const std::filesystem::path& session, int root) const;
  std::filesystem::path segmentPath(const std::filesystem::path& session, size_t camera,
                                    uint32_t segment) const;
};

// store.json. load() throws StoreError("FILE: field: expected X (got 'Y')").
void saveLayout(const std::filesystem::path& session, const StoreLayout& layout);

// Replaces `path` with `text` atomically: written to path.tmp, fsynced, renamed. Throws
// StoreError naming the file and the errno when it cannot (a full disk): the temporary file is
// gone and the previous file stays whole. The store's log repair and the session's manifest
// both write through it.
void writeFileAtomic(const std::filesystem::path& path, const std::string& text);
StoreLayout loadLayout(const std::filesystem::path& session);

// Where one camera's record of a set is.
struct RecordRef {
  int camera = -1;
  uint32_t segment = 0;
  uint64_t offset = 0;  // bytes from the start of the segment file
};

// One line of the commit log: a recorded set (records of its present cameras) or a dropped one.
struct SetLine {
  uint64_t seq = 0;
  std::string outcome;  // complete | partial (what the assembler made of the trigger)
  int64_t trigger_ns = 0;
  std::vector<RecordRef> records;  // recorded sets: one per camera present, camera order
  std::string dropped;             // non-empty: the set was not recorded, and why
  bool recovered = false;          // written by repair from the segment headers
};

std::string encodeSetLine(const SetLine& line);
// Parses one line; returns nothing for a line that is not a whole, valid set line (a torn tail).
std::optional<SetLine> decodeSetLine(const std::string& text, std::string* why = nullptr);

// Drop causes, as they appear in the commit log, framesets.csv and manifest.json.
inline constexpr const char* kDropBacklog = "store_backlog";  // disks behind, memory budget full
inline constexpr const char* kDropFailed = "storage_failed";  // a storage root failed earlier
inline constexpr const char* kDropWrite = "write_failed";     // accepted, but its write failed

}  // namespace handscan::store
