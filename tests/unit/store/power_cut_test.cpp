// A power cut at the file level, in the manner of SQLite's crash tests and ALICE (Pillai et al.,
// "All File Systems Are Not Created Equal", OSDI 2014): the I/O a real SessionStore does is
// recorded, crash states are built from the record as a power cut could leave the files, and on
// each state the store's durability promise (docs/session-format.md, "Durability") is checked.
//
//   1. Record. A forked child runs a SessionStore (3 cameras, 128×96 Bayer frames, raw and lz4,
//      buffered and O_DIRECT, syncs every 5 or 10 ms, the store's default four writers, segments
//      that roll over) with its file I/O journaled by io_journal.h: libc's file calls interposed
//      by definitions in this executable. `TheStoresIoAllGoesThroughTheJournal` proves that the
//      store's calls all reach it: the journal replayed whole is the child's folder, byte for
//      byte.
//   2. Crash states. A cut k (an op index): ops before k were issued, op k was in flight. For
//      each file, every write issued before the begin of its last sync that ended before k is
//      durable. Each later write is split at 4 KiB file blocks and each block is kept or dropped
//      on its own (so blocks are reordered); op k, if a write, is cut at a random byte. Blocks
//      never written read as zeros, or as garbage in a quarter of the states. Creations, renames
//      and mkdirs are kept like a journaling file system's metadata (ext4, XFS): in order, all
//      of those before the begin of any completed sync, and a random prefix of the rest. (The
//      store never syncs a folder: stricter POSIX would lose even a synced segment's name.)
//      The files are written into a scratch folder, with the manifest.json the session had.
//   3. Checks. Every set whose commit line was durable (a synced line) reads back complete and
//      identical; every other line present reads back identical or throws (is reported); repair
//      succeeds, keeps the synced sets, recovers only sets that read identical, corrects the
//      manifest's count, and a second repair changes nothing.
//
// Seed: printed; HANDSCAN_POWERCUT_SEED replays the crash states of a journal (the journal itself
// depends on thread timing). HANDSCAN_POWERCUT_STATES sets the states per configuration (200),
// HANDSCAN_POWERCUT_KEEP=DIR writes the first violating state there (before repair),
// HANDSCAN_POWERCUT_VERBOSE=1 prints every violation, HANDSCAN_POWERCUT_WRITERS=N records with N
// writers per root (default: the store's own default).
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "store/manifest.h"
#include "store/reader.h"
#include "store/writer.h"
#include "tests/support/frame_maker.h"
#include "tests/support/temp_dir.h"
#include "tests/unit/store/io_journal.h"

// ---------------------------------------------------------------------------------------------

namespace handscan::store {
namespace {

namespace fs = std::filesystem;
using testing::io_journal::Kind;
using testing::io_journal::Op;

using testing::FrameMaker;

constexpr int kCameras = 3;
constexpr int kWidth = 128, kHeight = 96;  // a raw record is 16 KiB: four blocks to tear
constexpr int kSets = 40;
constexpr uint64_t kSegmentRecords = 12;  // raw segments roll over three times per camera
const char* const kManifest = R"({"name": "powercut", "state": "running", "store": {}})";

struct Config {
  Codec codec;
  bool direct_io;
  int sync_interval_ms;
  std::string name() const {
    return std::string(toString(codec)) + (direct_io ? "/direct" : "/buffered") + "/sync " +
           std::to_string(sync_interval_ms) + " ms";
  }
};

struct Journal {
  std::vector<Op> ops;
  bool direct_in_use = false;
  uint64_t recorded = 0;
};

// Journal files: the child writes one for the parent.
void putU64(std::ostream& o, uint64_t v) {
  o.write(reinterpret_cast<const char*>(&v), sizeof v);
}
uint64_t getU64(std::istream& i) {
  uint64_t v = 0;
  i.read(reinterpret_cast<char*>(&v), sizeof v);
  return v;
}
void putText(std::ostream& o, const std::string& s) {
  putU64(o, s.size());
  o.write(s.data(), static_cast<std::streamsize>(s.size()));
}
std::string getText(std::istream& i) {
  std::string s(getU64(i), '\0');
  i.read(s.data(), static_cast<std::streamsize>(s.size()));
  return s;
}

void saveJournal(const fs::path& file, const Journal& j) {
  std::ofstream o(file, std::ios::binary);
  putU64(o, j.direct_in_use);
  putU64(o, j.recorded);
  putU64(o, j.ops.size());
  for (const Op& op : j.ops) {
    putU64(o, static_cast<uint64_t>(op.kind));
    putU64(o, static_cast<uint64_t>(static_cast<int64_t>(op.file)));
    putU64(o, static_cast<uint64_t>(static_cast<int64_t>(op.begin)));
    putU64(o, static_cast<uint64_t>(op.tid));
    putU64(o, static_cast<uint64_t>(static_cast<int64_t>(op.flags)));
    putU64(o, op.offset);
    putU64(o, op.length);
    putText(o, op.call);
    putText(o, op.path);
    putText(o, op.path2);
    putText(o, std::string(op.bytes.begin(), op.bytes.end()));
  }
}

Journal loadJournal(const fs::path& file) {
  std::ifstream i(file, std::ios::binary);
  Journal j;
  j.direct_in_use = getU64(i) != 0;
  j.recorded = getU64(i);
  j.ops.resize(getU64(i));
  for (Op& op : j.ops) {
    op.kind = static_cast<Kind>(getU64(i));
    op.file = static_cast<int>(static_cast<int64_t>(getU64(i)));
    op.begin = static_cast<int>(static_cast<int64_t>(getU64(i)));
    op.tid = static_cast<int>(getU64(i));
    op.flags = static_cast<int>(static_cast<int64_t>(getU64(i)));
    op.offset = getU64(i);
    op.length = getU64(i);
    op.call = getText(i);
    op.path = getText(i);
    op.path2 = getText(i);
    const std::string b = getText(i);
    op.bytes.assign(b.begin(), b.end());
  }
  if (!i) j.ops.clear();
  return j;
}

// Runs a SessionStore in a child process whose file I/O is journaled; the session is left in
// `session`, the journal returned. Empty ops when the child failed.
Journal recordStore(const Config& cfg, const fs::path& session, const fs::path& journal_file) {
  fs::create_directories(session);
  std::ofstream(session / "manifest.json") << kManifest;
  std::fflush(nullptr);  // else the child prints the parent's buffered lines again
  const pid_t pid = ::fork();
  if (pid == 0) {
    int code = 0;
    try {
      FrameMaker maker(kCameras, kWidth, kHeight, kSets + 4);
      StoreOptions o;
      o.session = session;
      for (int c = 0; c < kCameras; ++c)
        o.cameras.push_back("cam_0" + std::to_string(c));
      o.codec = cfg.codec;
      o.direct_io = cfg.direct_io;
      o.sync_interval_ms = cfg.sync_interval_ms;
      o.segment_bytes = kSegmentRecords * recordBytes(kWidth * kHeight);
      o.compress_threads = 2;
      if (const char* w = std::getenv("HANDSCAN_POWERCUT_WRITERS"); w && *w)
        o.writers_per_root = std::atoi(w);
      Journal j;
      testing::io_journal::start(fs::absolute(session));
      {
        SessionStore store(o);
        for (uint64_t s = 0; s < kSets; ++s) {
          store.submit(maker.make(s));
          ::usleep(1500);  // a few sets between two syncs
        }
        store.finish();
        const StoreStats st = store.stats();
        j.direct_in_use = !st.roots.empty() && st.roots[0].direct_io;
        j.recorded = st.recorded;
      }
      j.ops = testing::io_journal::stop();
      saveJournal(journal_file, j);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "power cut child: %s\n", e.what());
      code = 2;
    }
    std::fflush(nullptr);
    ::_exit(code);
  }
  int status = 0;
  ::waitpid(pid, &status, 0);
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) return {};
  return loadJournal(journal_file);
}

// ---------------------------------------------------------------------------------------------
// Crash states.

struct FileImage {
  std::vector<uint8_t> data;
  std::vector<uint8_t> written;  // 1 where a write (or a truncation's zeros) put the byte
  void write(uint64_t offset, const uint8_t* p, size_t n) {
    if (offset + n > data.size()) {
      data.resize(offset + n, 0);
      written.resize(offset + n, 0);
    }
    std::memcpy(data.data() + offset, p, n);
    std::memset(written.data() + offset, 1, n);
  }
  void truncate(uint64_t length) {
    data.resize(length, 0);
    written.resize(length, 1);
  }
};

struct CrashState {
  int cut = 0;           // ops [0, cut) were issued; op `cut`, if a write, was in flight
  double keep = 1.0;     // each block written after its file's last sync is kept with this chance
  bool garbage = false;  // blocks never written hold garbage (else zeros)
};

// What a crash state holds and what it was promised.
struct Built {
  std::vector<SetLine> promised;          // recorded sets whose line was durable
  std::vector<SetLine> promised_dropped;  // dropped ones
  std::map<uint64_t, int> line_op;        // seq -> the op that wrote its line
  std::map<int, int> durable;             // file -> ops before this index are durable
  int log_file = -1;
  int log_sync_end = -1;  // the last completed sync of the log
};

bool isNamespace(Kind k) {
  return k == Kind::kMkdir || k == Kind::kCreate || k == Kind::kRename || k == Kind::kUnlink;
}

class CrashBuilder {
 public:
  explicit CrashBuilder(const Journal& j) : j_(j) {
    for (size_t i = 0; i < j.ops.size(); ++i) {
      const Op& op = j.ops[i];
      if (op.kind == Kind::kCreate && op.path == "sets.jsonl") log_file_ = op.file;
      if (op.kind == Kind::kWrite) write_at_[{op.file, op.offset}] = static_cast<int>(i);
      if (op.kind == Kind::kCreate || op.kind == Kind::kRename)
        path_of_[op.file] = op.kind == Kind::kRename ? op.path2 : op.path;
    }
  }

  int writeAt(int file, uint64_t offset) const {
    const auto it = write_at_.find({file, offset});
    return it == write_at_.end() ? -1 : it->second;
  }
  int fileOf(const std::string& rel) const {
    for (const auto& [f, p] : path_of_)
      if (p == rel) return f;
    return -1;
  }
  // The first sync of `file` that began after op `after`, or -1.
  int nextSyncBegin(int file, int after) const {
    for (size_t i = static_cast<size_t>(after) + 1; i < j_.ops.size(); ++i)
      if (j_.ops[i].kind == Kind::kSyncBegin && j_.ops[i].file == file) return static_cast<int>(i);
    return -1;
  }

  // Writes the crash state into `dir` (emptied first).
  Built build(const CrashState& s, std::mt19937_64& rng, const fs::path& dir) const {
    Built b;
    b.log_file = log_file_;
    const std::vector<Op>& ops = j_.ops;
    const int cut = std::clamp(s.cut, 0, static_cast<int>(ops.size()));
    for (int i = 0; i < cut; ++i)
      if (ops[i].kind == Kind::kSyncEnd) {
        int& d = b.durable[ops[i].file];
        d = std::max(d, ops[i].begin);
        if (ops[i].file == log_file_) b.log_sync_end = i;
      }
    // Metadata as a journaling file system (ext4, XFS) keeps it: in order, and all of it up to
    // the begin of any completed sync (each of the store's syncs follows appends, so it commits
    // the journal: the file's new size, and every creation, rename and mkdir before it); a
    // random prefix of the rest.
    int ns_durable = 0;
    for (const auto& [file, begin] : b.durable)
      ns_durable = std::max(ns_durable, begin);
    std::vector<int> ns_later;
    for (int i = ns_durable; i < cut; ++i)
      if (isNamespace(ops[i].kind)) ns_later.push_back(i);
    const size_t ns_kept = std::uniform_int_distribution<size_t>(0, ns_later.size())(rng);
    const int ns_end = ns_kept == ns_later.size() ? cut : ns_later[ns_kept];

    std::set<std::string> dirs;
    std::map<std::string, int> files;  // path -> file
    for (int i = 0; i < ns_end; ++i) {
      const Op& op = ops[i];
      switch (op.kind) {
        case Kind::kMkdir:
          dirs.insert(op.path);
          break;
        case Kind::kCreate:
          files[op.path] = op.file;
          break;
        case Kind::kRename:
          files.erase(op.path);
          files[op.path2] = op.file;
          break;
        case Kind::kUnlink:
          files.erase(op.path);
          break;
        default:
          break;
      }
    }
    // Data: durable ops whole; later ones block by block, the one in flight cut at a byte.
    std::map<int, FileImage> images;
    std::bernoulli_distribution kept(s.keep);
    const int last = cut < static_cast<int>(ops.size()) ? cut : cut - 1;
    for (int i = 0; i <= last; ++i) {
      const Op& op = ops[i];
      if (op.kind != Kind::kWrite && op.kind != Kind::kTruncate) continue;
      const auto d = b.durable.find(op.file);
      const bool durable = i < cut && d != b.durable.end() && i < d->second;
      FileImage& img = images[op.file];
      if (op.kind == Kind::kTruncate) {
        if (i < cut && (durable || kept(rng))) img.truncate(op.offset);
        continue;
      }
      size_t n = op.bytes.size();
      if (i == cut) n = std::uniform_int_distribution<size_t>(0, n - 1)(rng);
      if (durable) {
        img.write(op.offset, op.bytes.data(), n);
        continue;
      }
      for (size_t at = 0; at < n;) {
        const uint64_t off = op.offset + at;
        const size_t piece = std::min<size_t>(n - at, 4096 - off % 4096);
        if (kept(rng)) img.write(off, op.bytes.data() + at, piece);
        at += piece;
      }
    }
    if (log_file_ >= 0 && b.durable.count(log_file_)) {
      const int end = b.durable[log_file_];
      for (int i = 0; i < end; ++i)
        if (ops[i].kind == Kind::kWrite && ops[i].file == log_file_) {
          std::string text(ops[i].bytes.begin(), ops[i].bytes.end());
          if (!text.empty() && text.back() == '\n') text.pop_back();
          if (auto line = decodeSetLine(text)) {
            b.line_op[line->seq] = i;
            (line->dropped.empty() ? b.promised : b.promised_dropped).push_back(*line);
          }
        }
    }

    fs::remove_all(dir);
    fs::create_directories(dir);
    std::ofstream(dir / "manifest.json") << kManifest;  // written before the store opened
    for (const auto& d : dirs)
      fs::create_directories(dir / d);
    std::uniform_int_distribution<int> byte(0, 255);
    for (const auto& [path, file] : files) {
      FileImage& img = images[file];
      for (size_t k = 0; k < img.data.size(); ++k)
        if (!img.written[k]) img.data[k] = s.garbage ? static_cast<uint8_t>(byte(rng)) : 0;
      fs::create_directories((dir / path).parent_path());
      std::ofstream f(dir / path, std::ios::binary | std::ios::trunc);
      f.write(reinterpret_cast<const char*>(img.data.data()),
              static_cast<std::streamsize>(img.data.size()));
    }
    return b;
  }

 private:
  const Journal& j_;
  std::map<std::pair<int, uint64_t>, int> write_at_;
  std::map<int, std::string> path_of_;
  int log_file_ = -1;
};

CrashState randomState(const Journal& j, std::mt19937_64& rng) {
  CrashState s;
  const int n = static_cast<int>(j.ops.size());
  std::vector<int> sync_ends;
  for (int i = 0; i < n; ++i)
    if (j.ops[i].kind == Kind::kSyncEnd) sync_ends.push_back(i);
  const double pick = std::uniform_real_distribution<double>(0, 1)(rng);
  if (pick < 0.05) {
    s.cut = n;  // after finish(): everything durable
  } else if (pick < 0.45 && !sync_ends.empty()) {
    // Right after a sync ended, or a few ops later: the most that was promised, and the least
    // that followed it.
    const int e = sync_ends[std::uniform_int_distribution<size_t>(0, sync_ends.size() - 1)(rng)];
    s.cut = std::min(n, e + 1 + std::uniform_int_distribution<int>(0, 3)(rng));
  } else {
    s.cut = std::uniform_int_distribution<int>(0, n)(rng);
  }
  const double k = std::uniform_real_distribution<double>(0, 1)(rng);
  s.keep = k < 0.2 ? 0.0 : k < 0.4 ? 1.0 : std::uniform_real_distribution<double>(0, 1)(rng);
  s.garbage = std::bernoulli_distribution(0.25)(rng);
  return s;
}

// ---------------------------------------------------------------------------------------------
// Checks.

struct Tally {
  size_t states = 0, ops = 0;
  size_t promised = 0, promised_bad = 0;
  size_t later_kept = 0, later_reported = 0, silent = 0;
  size_t recovered = 0, refused = 0;
  std::vector<std::string> violations;
};

std::string refText(const RecordRef& r) {
  return "[" + std::to_string(r.camera) + "," + std::to_string(r.segment) + "," +
         std::to_string(r.offset) + "]";
}

class StateChecker {
 public:
  StateChecker(const Journal& j, const CrashBuilder& builder, const FrameMaker& maker)
      : j_(j), builder_(builder), maker_(maker) {}

  void check(const fs::path& dir, const Built& b, int cut, const std::string& where,
             Tally* t) const {
    ++t->states;
    auto violation = [&](const std::string& what) { t->violations.push_back(where + ": " + what); };
    std::map<uint64_t, const SetLine*> promised;
    for (const SetLine& p : b.promised)
      promised[p.seq] = &p;
    t->promised += b.promised.size();

    // 1. The reader, before any repair.
    std::optional<SessionReader> r;
    try {
      r.emplace(dir);
    } catch (const StoreError& e) {
      ++t->refused;
      if (!b.promised.empty())
        violation("the reader refused a session with " + std::to_string(b.promised.size()) +
                  " synced sets: " + e.what());
      else if (std::string(e.what()).find(dir.string()) == std::string::npos)
        violation(std::string("the reader's refusal names no file: ") + e.what());
    } catch (const std::exception& e) {
      violation(std::string("the reader threw something other than a StoreError: ") + e.what());
    }
    if (r) {
      checkPromised(*r, b, cut, "before repair", violation, t);
      for (const SetLine& set : r->sets()) {
        if (promised.count(set.seq)) continue;
        bool reported = false;
        for (const RecordRef& ref : set.records) {
          try {
            StoredFrame f;
            if (!r->read(set, static_cast<size_t>(ref.camera), &f)) {
              reported = true;
            } else if (!maker_.matches(f, set.seq, ref.camera)) {
              ++t->silent;
              violation("set " + std::to_string(set.seq) + " (a later line) camera " +
                        std::to_string(ref.camera) + " reads back wrong pixels without an error: " +
                        r->segmentPath(static_cast<size_t>(ref.camera), ref.segment).string() +
                        " @ " + std::to_string(ref.offset));
            }
          } catch (const StoreError&) {
            reported = true;
          }
        }
        ++(reported ? t->later_reported : t->later_kept);
      }
      for (const SetLine& d : b.promised_dropped)
        if (std::none_of(r->dropped().begin(), r->dropped().end(),
                         [&](const DroppedSet& x) { return x.seq == d.seq; }))
          violation("dropped set " + std::to_string(d.seq) + ": its synced line is not read");
    }

    // 2. Repair, then a second one that changes nothing.
    bool has_layout = true;
    try {
      loadLayout(dir);
    } catch (const StoreError&) {
      has_layout = false;
    }
    RepairReport rep;
    try {
      rep = repairSession(dir);
    } catch (const StoreError& e) {
      if (has_layout)
        violation(std::string("repair failed on a session whose store.json reads: ") + e.what());
      else if (std::string(e.what()).find(dir.string()) == std::string::npos)
        violation(std::string("repair's refusal names no file: ") + e.what());
      return;
    } catch (const std::exception& e) {
      violation(std::string("repair threw something other than a StoreError: ") + e.what());
      return;
    }
    t->recovered += rep.recovered;
    try {
      const SessionReader r2(dir);
      checkPromised(r2, b, cut, "after repair", violation, t);
      for (const SetLine& set : r2.sets()) {
        if (promised.count(set.seq)) continue;
        for (const RecordRef& ref : set.records) {
          bool ok = false;
          std::string why;
          try {
            StoredFrame f;
            ok = r2.read(set, static_cast<size_t>(ref.camera), &f) &&
                 maker_.matches(f, set.seq, ref.camera);
            if (!ok) why = "wrong pixels, no error";
          } catch (const StoreError& e) {
            why = e.what();
          }
          if (!ok && why == "wrong pixels, no error") ++t->silent;
          if (!ok && (set.recovered || why == "wrong pixels, no error"))
            violation("after repair, set " + std::to_string(set.seq) +
                      (set.recovered ? " (recovered by repair)" : "") + " camera " +
                      std::to_string(ref.camera) + ": " + why);
        }
      }
      if (const auto m = SessionManifest::read(dir)) {
        const nlohmann::json& doc = m->json();
        const size_t counted = doc.contains("store") && doc["store"].contains("sets_recorded")
                                   ? doc["store"]["sets_recorded"].get<size_t>()
                                   : SIZE_MAX;
        if (m->stateName() != "interrupted")
          violation("after repair the manifest says '" + m->stateName() + "', not interrupted");
        if (counted != r2.sets().size())
          violation("after repair the manifest counts " + std::to_string(counted) +
                    " recorded sets, the log holds " + std::to_string(r2.sets().size()));
      } else {
        violation("after repair there is no manifest.json");
      }
    } catch (const std::exception& e) {
      violation(std::string("after repair the session cannot be read: ") + e.what());
    }
    try {
      const RepairReport again = repairSession(dir);
      if (again.recovered != 0 || again.log_rewritten)
        violation("a second repair changed the log: recovered " + std::to_string(again.recovered) +
                  ", rewritten " + (again.log_rewritten ? "yes" : "no"));
    } catch (const std::exception& e) {
      violation(std::string("a second repair failed: ") + e.what());
    }
  }

 private:
  // Why the record a synced line names was not durable: the writes and syncs around it.
  std::string diagnose(const Built& b, const RecordRef& ref, uint64_t seq, int cut) const {
    char name[32];
    std::snprintf(name, sizeof name, "seg_%06u.hsr", ref.segment);
    const std::string rel = "frames/cam_0" + std::to_string(ref.camera) + "/" + name;
    const int file = builder_.fileOf(rel);
    const int w = file >= 0 ? builder_.writeAt(file, ref.offset) : -1;
    std::ostringstream o;
    o << rel << " @ " << ref.offset;
    if (w < 0) return o.str() + " (never written)";
    const auto d = b.durable.find(file);
    const int line = b.line_op.count(seq) ? b.line_op.at(seq) : -1;
    const Op* sync_end =
        b.log_sync_end >= 0 ? &j_.ops[static_cast<size_t>(b.log_sync_end)] : nullptr;
    o << ": the record was written at op " << w << " by thread " << j_.ops[w].tid
      << "; its segment's last sync before the cut (op " << cut << ") "
      << (d == b.durable.end() ? std::string("none") : "began at op " + std::to_string(d->second))
      << ", its next one " << builder_.nextSyncBegin(file, w)
      << "; the set's line was written at op " << line << " by thread "
      << (line >= 0 ? j_.ops[line].tid : 0) << " and made durable by thread "
      << (sync_end ? sync_end->tid : 0) << "'s log sync, ops " << (sync_end ? sync_end->begin : -1)
      << "-" << b.log_sync_end;
    return o.str();
  }

  template <typename Violation>
  void checkPromised(const SessionReader& r, const Built& b, int cut, const char* when,
                     Violation&& violation, Tally* t) const {
    std::map<uint64_t, const SetLine*> read;
    for (const SetLine& s : r.sets())
      read[s.seq] = &s;
    for (const SetLine& p : b.promised) {
      const auto it = read.find(p.seq);
      std::string what;
      if (it == read.end()) {
        what = "its synced line is not read" +
               (r.problems().empty() ? std::string() : " (" + r.problems().front() + ")");
      } else {
        const SetLine& s = *it->second;
        bool same = s.records.size() == p.records.size();
        for (size_t k = 0; same && k < p.records.size(); ++k)
          same = refText(s.records[k]) == refText(p.records[k]);
        if (!same) what = "the reader lists other records than its synced line";
        for (size_t k = 0; what.empty() && k < p.records.size(); ++k) {
          const RecordRef& ref = p.records[k];
          try {
            StoredFrame f;
            if (!r.read(s, static_cast<size_t>(ref.camera), &f))
              what = "camera " + std::to_string(ref.camera) + " has no record";
            else if (!maker_.matches(f, p.seq, ref.camera))
              what = "camera " + std::to_string(ref.camera) +
                     " reads back wrong pixels: " + diagnose(b, ref, p.seq, cut);
          } catch (const StoreError& e) {
            what = "camera " + std::to_string(ref.camera) + ": " + e.what() + "; " +
                   diagnose(b, ref, p.seq, cut);
          }
        }
      }
      if (!what.empty()) {
        if (std::string(when) == "before repair") ++t->promised_bad;
        violation(std::string(when) + ", synced set " + std::to_string(p.seq) + ": " + what);
      }
    }
  }

  const Journal& j_;
  const CrashBuilder& builder_;
  const FrameMaker& maker_;
};

uint64_t seedFromEnv() {
  if (const char* s = std::getenv("HANDSCAN_POWERCUT_SEED"); s && *s)
    return std::strtoull(s, nullptr, 0);
  return std::random_device{}() ^ (static_cast<uint64_t>(std::random_device{}()) << 32);
}

int statesFromEnv() {
  if (const char* s = std::getenv("HANDSCAN_POWERCUT_STATES"); s && *s)
    return std::max(1, std::atoi(s));
  return 200;
}

// Whether O_DIRECT opens here (tmpfs refuses it).
bool directIoWorks(const fs::path& dir) {
  const fs::path p = dir / "direct_probe";
  const int fd = ::open(p.c_str(), O_WRONLY | O_CREAT | O_DIRECT, 0644);
  if (fd >= 0) ::close(fd);
  fs::remove(p);
  return fd >= 0;
}

std::string readAll(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

// The store's calls reach the journal: the journal replayed whole (cut after the last op,
// everything kept) is the folder the child left, file for file and byte for byte, and each call
// the store makes is seen.
TEST(PowerCutTest, TheStoresIoAllGoesThroughTheJournal) {
  const testing::TempDir tmp("handscan_powercut");
  const bool direct = directIoWorks(tmp.path());
  for (const Config cfg : {Config{Codec::kRaw, direct, 5}, Config{Codec::kLz4, false, 5}}) {
    SCOPED_TRACE(cfg.name());
    const fs::path session = tmp / ("rec_" + std::string(toString(cfg.codec)));
    const Journal j = recordStore(cfg, session, tmp / "journal.bin");
    ASSERT_FALSE(j.ops.empty()) << "the recording child failed";
    EXPECT_EQ(j.recorded, static_cast<uint64_t>(kSets));
    EXPECT_EQ(j.direct_in_use, cfg.direct_io);
    std::map<std::string, std::set<std::string>> calls;  // call -> the kinds of file it touched
    for (const Op& op : j.ops) {
      if (op.kind == Kind::kCreate && op.path.find(".hsr") != std::string::npos) {
        EXPECT_EQ((op.flags & O_DIRECT) != 0, cfg.direct_io) << op.path << " opened by " << op.call;
      }
      EXPECT_NE(op.kind, Kind::kUnsupported) << op.call << " " << op.path << ": not modelled";
      const std::string what = op.path.rfind("frames/", 0) == 0
                                   ? (op.path.find(".hsr") != std::string::npos ? "segment" : "dir")
                                   : op.path;
      calls[op.call].insert(what);
    }
    std::string seen;
    for (const auto& [c, w] : calls) {
      seen += c + ":";
      for (const auto& x : w)
        seen += " " + x;
      seen += "; ";
    }
    std::printf("power cut: %s: %zu ops; calls seen: %s\n", cfg.name().c_str(), j.ops.size(),
                seen.c_str());
    auto saw = [&](const std::string& call, const std::string& what) {
      return calls.count(call) && calls[call].count(what);
    };
    EXPECT_TRUE(saw("pwrite", "segment") || saw("pwrite64", "segment"));
    EXPECT_TRUE(saw("write", "sets.jsonl"));
    EXPECT_TRUE(saw("fdatasync", "segment"));
    EXPECT_TRUE(saw("fdatasync", "sets.jsonl"));
    EXPECT_TRUE(saw("fallocate", "segment") || saw("fallocate64", "segment"));
    EXPECT_TRUE(saw("ftruncate", "segment") || saw("ftruncate64", "segment"));
    EXPECT_TRUE(saw("fsync", "store.json.tmp")) << "saveLayout's fsync";
    EXPECT_TRUE(saw("write", "store.json.tmp")) << "std::ofstream's writes (libstdc++)";
    EXPECT_TRUE(saw("rename", "store.json.tmp")) << "std::filesystem::rename (libstdc++)";
    EXPECT_TRUE(saw("mkdir", "dir")) << "std::filesystem::create_directories (libstdc++)";

    const CrashBuilder builder(j);
    std::mt19937_64 rng(1);
    const fs::path replay = tmp / "replay";
    builder.build(CrashState{static_cast<int>(j.ops.size()), 1.0, false}, rng, replay);
    std::set<std::string> real_files, replayed_files;
    for (const auto& e : fs::recursive_directory_iterator(session))
      if (e.is_regular_file()) real_files.insert(fs::relative(e.path(), session).string());
    for (const auto& e : fs::recursive_directory_iterator(replay))
      if (e.is_regular_file()) replayed_files.insert(fs::relative(e.path(), replay).string());
    EXPECT_EQ(replayed_files, real_files);
    for (const auto& f : real_files)
      EXPECT_TRUE(readAll(session / f) == readAll(replay / f)) << f << " differs from its replay";
  }
}

// Every set whose line a sync made durable reads back identical after a power cut at any op,
// with the writes since each file's last sync kept, dropped, reordered by 4 KiB block or cut at a
// byte; every other line reads back identical or is reported; repair keeps and recovers only
// what reads identical, and a second repair changes nothing.
TEST(PowerCutTest, EverySetASyncMadeDurableReadsBackIdenticalAfterAPowerCut) {
  const testing::TempDir tmp("handscan_powercut");
  const uint64_t seed = seedFromEnv();
  const int per_config = statesFromEnv();
  std::printf("power cut: seed %llu (replay with HANDSCAN_POWERCUT_SEED=%llu)\n",
              static_cast<unsigned long long>(seed), static_cast<unsigned long long>(seed));
  const bool direct = directIoWorks(tmp.path());
  if (!direct) std::printf("power cut: O_DIRECT is refused here; buffered I/O only\n");
  std::vector<Config> configs = {{Codec::kRaw, false, 5}, {Codec::kLz4, false, 10}};
  if (direct) {
    configs.push_back({Codec::kRaw, true, 10});
    configs.push_back({Codec::kLz4, true, 5});
  }
  // The crash states are many small folders written, read and repaired: in memory where /dev/shm
  // is (its fsyncs cost nothing), else beside the recordings.
  const fs::path state_dir =
      (fs::is_directory("/dev/shm") && ::access("/dev/shm", W_OK) == 0 ? fs::path("/dev/shm")
                                                                       : tmp.path()) /
      ("handscan_powercut_state_" + std::to_string(::getpid()));
  struct Remove {
    fs::path p;
    ~Remove() {
      std::error_code ec;
      fs::remove_all(p, ec);
    }
  } remove_state{state_dir};
  const FrameMaker maker(kCameras, kWidth, kHeight, 1);
  Tally total;
  const char* keep_dir = std::getenv("HANDSCAN_POWERCUT_KEEP");
  bool kept_one = false;
  const auto t0 = std::chrono::steady_clock::now();
  for (size_t ci = 0; ci < configs.size(); ++ci) {
    const Config& cfg = configs[ci];
    const fs::path session = tmp / ("rec_" + std::to_string(ci));
    const Journal j = recordStore(cfg, session, tmp / "journal.bin");
    ASSERT_FALSE(j.ops.empty()) << cfg.name() << ": the recording child failed";
    ASSERT_EQ(j.recorded, static_cast<uint64_t>(kSets)) << cfg.name();
    const CrashBuilder builder(j);
    const StateChecker checker(j, builder, maker);
    std::mt19937_64 rng(seed + ci);
    Tally t;
    for (int n = 0; n < per_config; ++n) {
      const CrashState s = randomState(j, rng);
      const fs::path& dir = state_dir;
      const std::mt19937_64 before_build = rng;  // to build the state again, unrepaired
      const Built b = builder.build(s, rng, dir);
      std::ostringstream where;
      where << "seed " << seed << ", " << cfg.name() << ", state " << n << " (cut at op " << s.cut
            << " of " << j.ops.size() << ", keep " << s.keep
            << (s.garbage ? ", garbage" : ", zeros") << ")";
      const size_t before = t.violations.size();
      checker.check(dir, b, s.cut, where.str(), &t);
      if (t.violations.size() > before && keep_dir && !kept_one) {
        std::mt19937_64 again = before_build;
        builder.build(s, again, keep_dir);
        kept_one = true;
        std::printf("power cut: the first violating state, as the power cut left it: %s\n",
                    keep_dir);
      }
    }
    std::printf(
        "power cut: %s: %zu states from %zu journal ops; %zu sets promised by a sync, %zu not "
        "read back identical; %zu later lines kept, %zu reported, %zu silent; %zu recovered by "
        "repair; %zu without a readable store.json; %zu violations\n",
        cfg.name().c_str(), t.states, j.ops.size(), t.promised, t.promised_bad, t.later_kept,
        t.later_reported, t.silent, t.recovered, t.refused, t.violations.size());
    total.states += t.states;
    total.ops += j.ops.size();
    total.promised += t.promised;
    total.promised_bad += t.promised_bad;
    total.later_kept += t.later_kept;
    total.later_reported += t.later_reported;
    total.silent += t.silent;
    total.recovered += t.recovered;
    total.violations.insert(total.violations.end(), t.violations.begin(), t.violations.end());
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf(
      "power cut: %zu states from %zu journal ops; %zu sets promised by a sync, %s; %zu "
      "later lines kept, %zu reported, %zu silent (%.1f s)\n",
      total.states, total.ops, total.promised,
      total.promised_bad == 0
          ? "all read back identical"
          : (std::to_string(total.promised_bad) + " NOT read back identical").c_str(),
      total.later_kept, total.later_reported, total.silent, seconds);
  EXPECT_GT(total.promised, 0u) << "no state had a synced set: the test proves nothing";
  EXPECT_EQ(total.promised_bad, 0u);
  EXPECT_EQ(total.silent, 0u);
  if (const char* v = std::getenv("HANDSCAN_POWERCUT_VERBOSE"); v && *v == '1')
    for (const auto& x : total.violations)
      std::printf("power cut: violation: %s\n", x.c_str());
  for (size_t k = 0; k < std::min<size_t>(total.violations.size(), 12); ++k)
    ADD_FAILURE() << total.violations[k];
  EXPECT_TRUE(total.violations.empty())
      << total.violations.size() << " violations (the first 12 above)";
}

}  // namespace
}  // namespace handscan::store
