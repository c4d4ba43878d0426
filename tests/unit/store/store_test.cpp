// The session store on real files: round trips through both codecs, whole-set drops under a
// full budget, torn tails, corrupted records, repair after a crash, a full disk.
#include <fcntl.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/mount.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <set>
#include <sstream>

#include "recording/recording.h"
#include "store/catalogue.h"
#include "store/manifest.h"
#include "store/reader.h"
#include "store/writer.h"
#include "tests/support/error_of.h"
#include "tests/support/frame_maker.h"

namespace handscan::store {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

using testing::FrameMaker;

class StoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("handscan_store_test_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  StoreOptions options(int cameras) const {
    StoreOptions o;
    o.session = dir_;
    for (int c = 0; c < cameras; ++c)
      o.cameras.push_back("cam_0" + std::to_string(c));
    return o;
  }
  fs::path dir_;
};

TEST_F(StoreTest, EverySetReadsBackIdenticalWithBothCodecs) {
  for (Codec codec : {Codec::kRaw, Codec::kLz4}) {
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    FrameMaker maker(3, 160, 120);
    StoreOptions o = options(3);
    o.codec = codec;
    o.segment_bytes = 4 * recordBytes(160 * 120);  // several segments per camera
    {
      SessionStore store(o);
      for (uint64_t s = 0; s < 12; ++s)
        EXPECT_TRUE(store.submit(maker.make(s, s == 7 ? std::set<int>{2} : std::set<int>{})));
      store.finish();
      const StoreStats st = store.stats();
      EXPECT_EQ(st.recorded, 12u);
      EXPECT_EQ(st.dropped(), 0u);
      EXPECT_EQ(st.frames_written, 35u);
      if (codec == Codec::kLz4) {
        EXPECT_GT(static_cast<double>(st.raw_bytes) / st.payload_bytes, 1.2);
      }
      EXPECT_EQ(st.held_bytes, 0u) << "every frame given back";
    }
    const SessionReader r(dir_);
    EXPECT_TRUE(r.problems().empty()) << r.problems().front();
    ASSERT_EQ(r.sets().size(), 12u);
    if (codec == Codec::kRaw) {
      EXPECT_TRUE(fs::exists(r.segmentPath(0, 2))) << "rolled over to a third segment";
    }
    for (const SetLine& set : r.sets()) {
      EXPECT_EQ(set.outcome, set.seq == 7 ? "partial" : "complete");
      for (int c = 0; c < 3; ++c) {
        StoredFrame f;
        const bool present = r.read(set, static_cast<size_t>(c), &f);
        EXPECT_EQ(present, !(set.seq == 7 && c == 2)) << "set " << set.seq << " camera " << c;
        if (!present) continue;
        EXPECT_TRUE(maker.matches(f, set.seq, c)) << toString(codec) << " set " << set.seq;
        EXPECT_EQ(f.header.seq, set.seq);
        EXPECT_EQ(f.header.frame_id, (65530 + set.seq) % 65536) << "the id as the camera sent it";
        EXPECT_EQ(f.header.camera_timestamp_ns, 5000 + static_cast<int64_t>(set.seq) * 1000 + c);
        EXPECT_EQ(f.header.status,
                  c == 1 && set.seq % 5 == 0 ? FrameStatus::kMissingPackets : FrameStatus::kOk);
        EXPECT_EQ(f.header.codec, codec);
      }
    }
  }
}

TEST_F(StoreTest, RawRecordsOfACameraHaveOneStrideSoASegmentMapsAsAnArray) {
  FrameMaker maker(1, 64, 48);
  {
    SessionStore store(options(1));
    for (uint64_t s = 0; s < 5; ++s)
      store.submit(maker.make(s));
  }
  const SessionReader r(dir_);
  const uint64_t stride = recordBytes(64 * 48);
  EXPECT_EQ(fs::file_size(r.segmentPath(0, 0)), 5 * stride) << "trimmed to what was written";
  for (const SetLine& set : r.sets())
    EXPECT_EQ(set.records.at(0).offset, set.seq * stride);
}

TEST_F(StoreTest, AFullBudgetDropsWholeSetsAndCountsEachWithItsCause) {
  FrameMaker maker(4, 320, 240, 256);
  StoreOptions o = options(4);
  o.budget_bytes = 2 * 4 * 320 * 240;  // two sets
  SessionStore store(o);
  std::vector<bool> taken;
  for (uint64_t s = 0; s < 120; ++s)  // far faster than any disk: the budget fills
    taken.push_back(store.submit(maker.make(s)));
  store.finish();
  const StoreStats st = store.stats();
  EXPECT_EQ(st.recorded + st.dropped(), 120u) << "every set recorded or counted";
  EXPECT_EQ(st.dropped(), st.dropped_backlog);
  EXPECT_LE(st.held_peak_bytes, o.budget_bytes);
  const SessionReader r(dir_);
  EXPECT_EQ(r.sets().size(), st.recorded);
  EXPECT_EQ(r.dropped().size(), st.dropped());
  for (const auto& d : r.dropped()) {
    EXPECT_FALSE(taken[d.seq]);
    EXPECT_EQ(d.cause, kDropBacklog);
  }
  for (const SetLine& set : r.sets()) {
    EXPECT_TRUE(taken[set.seq]);
    ASSERT_EQ(set.records.size(), 4u) << "never half a set";
    for (int c = 0; c < 4; ++c) {
      StoredFrame f;
      ASSERT_TRUE(r.read(set, static_cast<size_t>(c), &f));
      EXPECT_TRUE(maker.matches(f, set.seq, c));
    }
  }
  for (uint64_t s = 0; s < 120; ++s) {
    const SetFate fate = store.takeFate(s, 0);
    EXPECT_TRUE(fate.known);
    EXPECT_EQ(fate.recorded, static_cast<bool>(taken[s]));
  }
}

void writeSession(const fs::path& dir, int sets, Codec codec = Codec::kRaw) {
  FrameMaker maker(2, 128, 96);
  StoreOptions o;
  o.session = dir;
  o.cameras = {"cam_00", "cam_01"};
  o.codec = codec;
  SessionStore store(o);
  for (int s = 0; s < sets; ++s)
    store.submit(maker.make(static_cast<uint64_t>(s)));
}

TEST_F(StoreTest, ATornTailIsSkippedAndNamedAndTheRestReads) {
  writeSession(dir_, 6);
  // A crash mid-write: the last record of camera 1 cut short, half a line in the log.
  const fs::path seg = dir_ / "frames" / "cam_01" / "seg_000000.hsr";
  fs::resize_file(seg, fs::file_size(seg) - 6000);  // into the payload, not only its padding
  std::ofstream(dir_ / "sets.jsonl", std::ios::app) << "{\"seq\":6,\"outcome\":\"comp";
  const SessionReader r(dir_);
  ASSERT_EQ(r.sets().size(), 6u);
  ASSERT_EQ(r.problems().size(), 1u);
  EXPECT_THAT(r.problems()[0], HasSubstr("torn tail"));
  FrameMaker maker(2, 128, 96);
  StoredFrame f;
  for (const SetLine& set : r.sets()) {
    ASSERT_TRUE(r.read(set, 0, &f));
    EXPECT_TRUE(maker.matches(f, set.seq, 0));
    if (set.seq < 5) {
      ASSERT_TRUE(r.read(set, 1, &f));
      EXPECT_TRUE(maker.matches(f, set.seq, 1));
    } else {
      try {
        r.read(set, 1, &f);
        ADD_FAILURE() << "a torn record read as good";
      } catch (const StoreError& e) {
        EXPECT_THAT(e.what(), HasSubstr("cam_01/seg_000000.hsr @ "));
        EXPECT_THAT(e.what(), HasSubstr("torn"));
      }
    }
  }
  const SegmentScan scan = scanSegments(dir_, r.layout(), true);
  EXPECT_EQ(scan.records.size(), 11u);
  ASSERT_EQ(scan.problems.size(), 1u);
  EXPECT_THAT(scan.problems[0], HasSubstr("torn tail"));
}

TEST_F(StoreTest, ACorruptedRecordIsReportedAndItsNeighboursRead) {
  writeSession(dir_, 5, Codec::kLz4);
  const SessionReader r(dir_);
  ASSERT_EQ(r.sets().size(), 5u);
  const RecordRef payload_hit = r.sets()[2].records[0];
  // Camera 1's first record in its file (lz4 records of a camera need not lie in seq order:
  // the codec pool finishes them as it does), so that a good record follows it.
  uint64_t header_seq = 0;
  RecordRef header_hit = r.sets()[0].records[1];
  for (const SetLine& set : r.sets())
    if (set.records[1].offset < header_hit.offset)
      header_hit = set.records[1], header_seq = set.seq;
  ASSERT_EQ(header_hit.offset, 0u);
  auto flip = [](const fs::path& p, uint64_t offset) {
    std::fstream f(p, std::ios::in | std::ios::out | std::ios::binary);
    f.seekg(static_cast<std::streamoff>(offset));
    const char c = static_cast<char>(f.get() ^ 0x5A);
    f.seekp(static_cast<std::streamoff>(offset));
    f.put(c);
  };
  flip(r.segmentPath(0, payload_hit.segment), payload_hit.offset + kHeaderBytes + 100);
  flip(r.segmentPath(1, header_hit.segment), header_hit.offset + 20);  // the seq field
  FrameMaker maker(2, 128, 96);
  StoredFrame f;
  for (const SetLine& set : r.sets())
    for (size_t c = 0; c < 2; ++c) {
      const bool hit = (set.seq == 2 && c == 0) || (set.seq == header_seq && c == 1);
      if (!hit) {
        ASSERT_TRUE(r.read(set, c, &f));
        EXPECT_TRUE(maker.matches(f, set.seq, static_cast<int>(c)));
        continue;
      }
      try {
        r.read(set, c, &f);
        ADD_FAILURE() << "set " << set.seq << " camera " << c << " read as good";
      } catch (const StoreError& e) {
        EXPECT_THAT(e.what(), HasSubstr(c == 0 ? "payload CRC mismatch" : "header CRC"));
        EXPECT_THAT(e.what(), HasSubstr(" @ " + std::to_string(c == 0 ? payload_hit.offset
                                                                      : header_hit.offset)));
      }
    }
  // Walking the segments: the bad header is skipped to the next good record, the bad payload
  // is named, nothing else is lost.
  const SegmentScan scan = scanSegments(dir_, r.layout(), true);
  EXPECT_EQ(scan.records.size(), 9u);
  ASSERT_EQ(scan.problems.size(), 2u);
  EXPECT_THAT(scan.problems[0], HasSubstr("payload CRC mismatch"));
  EXPECT_THAT(scan.problems[1], HasSubstr("header CRC mismatch"));
  EXPECT_THAT(scan.problems[1], HasSubstr("to the next good record"));
}

TEST_F(StoreTest, RepairCommitsWhollyWrittenSetsMarksTheSessionInterruptedAndIsIdempotent) {
  writeSession(dir_, 8);
  // As if the process died after the records of sets 5..7 but before their lines, and while
  // set 7's camera 1 record was being written.
  std::vector<std::string> lines;
  {
    std::ifstream f(dir_ / "sets.jsonl");
    for (std::string l; std::getline(f, l);)
      lines.push_back(l);
  }
  ASSERT_EQ(lines.size(), 8u);
  {
    std::ofstream f(dir_ / "sets.jsonl", std::ios::trunc);
    for (const auto& l : lines) {
      const auto s = decodeSetLine(l);
      if (s && s->seq < 5) f << l << "\n";
    }
    f << "{\"seq\":5,";  // torn
  }
  const fs::path seg = dir_ / "frames" / "cam_01" / "seg_000000.hsr";
  fs::resize_file(seg, fs::file_size(seg) - 4096);
  std::ofstream(dir_ / "manifest.json") << R"({"state": "running", "name": "t"})";

  const RepairReport rep = repairSession(dir_);
  EXPECT_EQ(rep.committed, 5u);
  EXPECT_EQ(rep.recovered, 2u) << "sets 5 and 6";
  EXPECT_EQ(rep.incomplete, 1u) << "set 7 lost camera 1's record";
  EXPECT_TRUE(rep.log_rewritten);
  EXPECT_EQ(rep.previous_state, "running");
  std::ifstream mf(dir_ / "manifest.json");
  const auto m = nlohmann::json::parse(mf);
  EXPECT_EQ(m["state"], "interrupted");
  EXPECT_EQ(m["repair"]["recovered"], 2);

  const SessionReader r(dir_);
  EXPECT_TRUE(r.problems().empty());
  ASSERT_EQ(r.sets().size(), 7u);
  FrameMaker maker(2, 128, 96);
  for (const SetLine& set : r.sets()) {
    EXPECT_EQ(set.recovered, set.seq >= 5);
    for (size_t c = 0; c < 2; ++c) {
      StoredFrame f;
      ASSERT_TRUE(r.read(set, c, &f));
      EXPECT_TRUE(maker.matches(f, set.seq, static_cast<int>(c)));
    }
  }
  const RepairReport again = repairSession(dir_);
  EXPECT_EQ(again.recovered, 0u);
  EXPECT_FALSE(again.log_rewritten);
  EXPECT_EQ(again.previous_state, "interrupted");
}

// A crafted header (valid CRC, huge dimensions) must be refused by its fields, not make a
// reader allocate gigabytes; bytes 144..511, outside the CRC, must be the zeros written.
TEST_F(StoreTest, ACraftedHeaderIsRefusedByItsFieldsBeforeAnythingIsAllocated) {
  RecordHeader h;
  h.seq = 3;
  h.width = 128;
  h.height = 96;
  h.raw_bytes = h.payload_bytes = 128 * 96;
  h.record_bytes = recordBytes(h.payload_bytes);
  h.camera_name = "cam_00";
  std::vector<uint8_t> head(kHeaderBytes);
  encodeHeader(h, head.data());
  RecordHeader back;
  std::string why;
  ASSERT_EQ(decodeHeader(head.data(), &back, &why), HeaderCheck::kOk) << why;
  auto crafted = [&](uint32_t w, uint32_t hgt, uint64_t payload) {
    RecordHeader x = h;
    x.width = w;
    x.height = hgt;
    x.raw_bytes = static_cast<uint64_t>(w) * hgt;
    x.payload_bytes = payload;
    x.record_bytes = recordBytes(payload);
    std::vector<uint8_t> b(kHeaderBytes);
    encodeHeader(x, b.data());
    std::string w_why;
    const HeaderCheck c = decodeHeader(b.data(), &back, &w_why);
    return std::pair{c, w_why};
  };
  auto [c1, w1] = crafted(4000000000u, 4000000000u, 16);
  EXPECT_EQ(c1, HeaderCheck::kBadField);
  EXPECT_THAT(w1, HasSubstr("size: at most 16384x16384"));
  auto [c2, w2] = crafted(128, 96, 1ull << 40);  // a raw payload other than its raw bytes
  EXPECT_EQ(c2, HeaderCheck::kBadField);
  EXPECT_THAT(w2, HasSubstr("payload bytes"));
  head[300] = 1;  // outside the CRC
  EXPECT_EQ(decodeHeader(head.data(), &back, &why), HeaderCheck::kBadField);
  EXPECT_THAT(why, HasSubstr("reserved bytes 144..511: byte 300"));

  // A record whose header claims more payload than its file holds: an error, not bad_alloc.
  writeSession(dir_, 2);
  const SessionReader r(dir_);
  const fs::path seg = r.segmentPath(0, 0);
  fs::resize_file(seg, r.sets()[1].records[0].offset + kHeaderBytes + 100);
  StoredFrame f;
  testing::expectThrowsWith<StoreError>([&] { r.read(r.sets()[1], 0, &f); },
                                        "runs past the end of the file",
                                        "a cut record read as good");
}

// A killed writer leaves its segments' reservations allocated past their ends (2.5 GB for
// 209 MB of data, seen); repair gives them back and brings the manifest's count up to the log.
TEST_F(StoreTest, RepairGivesBackAKilledWritersReservationsAndCorrectsTheRecordedCount) {
  std::ofstream(dir_ / "manifest.json")
      << R"({"state": "running", "name": "t", "store": {"sets_recorded": 1}})";
  const pid_t pid = ::fork();
  if (pid == 0) {
    FrameMaker maker(2, 128, 96);
    StoreOptions o = options(2);
    o.sync_interval_ms = 0;
    auto* store = new SessionStore(o);  // never finished: the process dies with it
    for (uint64_t s = 0; s < 6; ++s)
      store->submit(maker.make(s));
    // Every line written, then gone as by kill -9.
    for (int i = 0; i < 500; ++i) {
      if (store->stats().recorded == 6) break;
      ::usleep(2000);
    }
    ::_exit(store->stats().recorded == 6 ? 0 : 3);
  }
  int status = 0;
  ::waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFEXITED(status));
  ASSERT_EQ(WEXITSTATUS(status), 0);
  const fs::path seg = dir_ / "frames" / "cam_00" / "seg_000000.hsr";
  struct stat st {};
  ASSERT_EQ(::stat(seg.c_str(), &st), 0);
  const uint64_t allocated = static_cast<uint64_t>(st.st_blocks) * 512;
  if (allocated < static_cast<uint64_t>(st.st_size) + (1 << 20))
    GTEST_SKIP() << "this filesystem did not keep the reservation (" << allocated << " bytes)";
  const RepairReport rep = repairSession(dir_);
  EXPECT_GT(rep.released_bytes, 1u << 20);
  ASSERT_EQ(::stat(seg.c_str(), &st), 0);
  EXPECT_LE(static_cast<uint64_t>(st.st_blocks) * 512, static_cast<uint64_t>(st.st_size) + 8192);
  // The log's reservation too, though every line was whole and it needed no rewrite.
  EXPECT_FALSE(rep.log_rewritten);
  ASSERT_EQ(::stat((dir_ / "sets.jsonl").c_str(), &st), 0);
  EXPECT_LE(static_cast<uint64_t>(st.st_blocks) * 512, static_cast<uint64_t>(st.st_size) + 8192)
      << "sets.jsonl still holds its reservation";
  std::ifstream mf(dir_ / "manifest.json");
  const auto m = nlohmann::json::parse(mf);
  EXPECT_EQ(m["state"], "interrupted");
  EXPECT_EQ(m["store"]["sets_recorded"], 6) << "the log's count, not the last one written";
}

// A frame whose buffer is not width × height × format would be recorded unreadable: the set is
// dropped and counted, never written.
TEST_F(StoreTest, AFrameOfTheWrongSizeDropsItsSetAsAWriteFailure) {
  FrameMaker maker(2, 128, 96);
  {
    SessionStore store(options(2));
    FrameSet good = maker.make(0), bad = maker.make(1);
    bad.frames[1].buffer.get()->size = 3 * 128 * 96 / 2;  // not a Bayer frame's size
    EXPECT_TRUE(store.submit(good));
    EXPECT_FALSE(store.submit(bad));
    store.finish();
    const StoreStats st = store.stats();
    EXPECT_EQ(st.recorded, 1u);
    EXPECT_EQ(st.dropped_write, 1u);
  }
  const SessionReader r(dir_);
  EXPECT_EQ(r.sets().size(), 1u);
  ASSERT_EQ(r.dropped().size(), 1u);
  EXPECT_EQ(r.dropped()[0].cause, kDropWrite);
}

// A commit log replaced by a folder is named, not read as an empty log.
TEST_F(StoreTest, ACommitLogThatIsAFolderIsAProblemNamingIt) {
  writeSession(dir_, 2);
  fs::remove(dir_ / "sets.jsonl");
  fs::create_directory(dir_ / "sets.jsonl");
  const SessionReader r(dir_);
  EXPECT_TRUE(r.sets().empty());
  ASSERT_EQ(r.problems().size(), 1u);
  EXPECT_THAT(r.problems()[0], HasSubstr("sets.jsonl: a folder, not the commit log"));
}

// Sets the daemon saw recorded (framesets.csv) that the commit log no longer holds are a
// contradiction naming the files and `repair`, never a quietly shorter session.
TEST_F(StoreTest, ALogThatLostCommittedSetsContradictsFramesetsAndNamesRepair) {
  writeSession(dir_, 4);
  std::ofstream(dir_ / "manifest.json")
      << R"({"name": "t", "state": "finished", "spec": {"rate_hz": 10}, "store": {},
             "cameras": [{"name": "cam_00"}, {"name": "cam_01"}]})";
  {
    std::ofstream f(dir_ / "framesets.csv");
    f << "seq,outcome,cameras_present,missing,recorded,drop_cause,processed,trigger_ns,"
         "emitted_ns,processed_ns,latency_ms\n";
    for (int k = 0; k < 4; ++k)
      f << k << ",complete,2,,1,,1,0,0,0,0\n";
  }
  EXPECT_TRUE(Recording(dir_).contradictions().empty());
  const std::string log = [&] {
    std::ifstream f(dir_ / "sets.jsonl");
    std::stringstream ss;
    ss << f.rdbuf();
    return ss.str();
  }();
  // Cut to its first two lines and a torn third.
  std::ofstream(dir_ / "sets.jsonl", std::ios::trunc)
      << log.substr(0, log.find('\n', log.find('\n') + 1) + 1) << "{\"seq\":2,\"outc";
  {
    const Recording rec(dir_);
    ASSERT_EQ(rec.contradictions().size(), 1u);
    EXPECT_THAT(rec.contradictions()[0],
                HasSubstr("2 sets framesets.csv says were recorded have no line in"));
    EXPECT_THAT(rec.contradictions()[0], HasSubstr("(seq 2 3)"));
    EXPECT_THAT(rec.contradictions()[0], HasSubstr("handscan session repair"));
    EXPECT_EQ(incompleteness(rec, rec.sets(), 0).back(), rec.contradictions()[0]);
  }
  // Deleted, or replaced by a folder: all four.
  fs::remove(dir_ / "sets.jsonl");
  EXPECT_THAT(Recording(dir_).contradictions().at(0), HasSubstr("4 sets framesets.csv says"));
  fs::create_directory(dir_ / "sets.jsonl");
  EXPECT_THAT(Recording(dir_).contradictions().at(0), HasSubstr("4 sets framesets.csv says"));
  fs::remove(dir_ / "sets.jsonl");
  std::ofstream(dir_ / "sets.jsonl") << log;
  // A layout that lists fewer cameras than the manifest.
  nlohmann::json layout;
  {
    std::ifstream f(dir_ / "store.json");
    layout = nlohmann::json::parse(f);
  }
  layout["cameras"] = {"cam_00"};
  std::ofstream(dir_ / "store.json", std::ios::trunc) << layout.dump();
  const Recording rec(dir_);
  ASSERT_FALSE(rec.contradictions().empty());
  EXPECT_THAT(rec.contradictions()[0], HasSubstr("lists 1 cameras where manifest.json has 2"));
}

// A damaged manifest costs its facts, not the recording (the Python reader opens it too).
// The one reader of manifest.json: nothing for none, an error naming the file for a damaged
// one, and typed fields that read a value of another type as missing.
TEST_F(StoreTest, TheManifestHasOneReaderAndOneErrorPolicy) {
  EXPECT_FALSE(SessionManifest::read(dir_).has_value()) << "no manifest";
  const fs::path path = dir_ / "manifest.json";
  for (const std::string bad : {"{\"name\": ", "[1, 2]", "\"text\"", ""}) {
    std::ofstream(path) << bad;
    try {
      SessionManifest::read(dir_);
      ADD_FAILURE() << "read '" << bad << "'";
    } catch (const ManifestError& e) {
      EXPECT_THAT(e.what(), ::testing::HasSubstr(path.string())) << bad;
    }
  }
  std::ofstream(path) << R"({"name": 7, "state": "running", "error": ["x"], "rate_hz": 60,
                             "metadata": {"board": "charuco:9x7:20:15"}, "store": 3})";
  SessionManifest m = *SessionManifest::read(dir_);
  EXPECT_EQ(m.name("fallback"), "fallback") << "a name that is not a string";
  EXPECT_EQ(m.error(), "");
  EXPECT_EQ(m.state(), ManifestState::kRunning);
  EXPECT_TRUE(isUnfinished(m.state()));
  EXPECT_EQ(m.integer("rate_hz"), 60);
  EXPECT_EQ(m.integer("name", -1), 7);
  ASSERT_NE(m.object("metadata"), nullptr);
  EXPECT_EQ(m.object("store"), nullptr) << "3 is not an object";
  m.setState(ManifestState::kInterrupted);
  m.write(dir_);
  const SessionManifest again = *SessionManifest::read(dir_);
  EXPECT_EQ(again.stateName(), "interrupted");
  EXPECT_FALSE(isUnfinished(again.state()));
  EXPECT_EQ(again.json()["metadata"]["board"], "charuco:9x7:20:15");
  EXPECT_FALSE(fs::exists(dir_ / "manifest.json.tmp"));
  for (const char* s : {"starting", "running", "stopping", "finished", "failed", "interrupted"})
    EXPECT_STREQ(toString(parseManifestState(s)), s);
  EXPECT_EQ(parseManifestState("Running"), ManifestState::kUnknown);
  EXPECT_EQ(parseManifestState(""), ManifestState::kUnknown);
}

TEST_F(StoreTest, ABadManifestStillOpensAnIntactStore) {
  writeSession(dir_, 3);
  std::ofstream(dir_ / "manifest.json") << "{\"name\": \"t\", \"sta";
  const Recording rec(dir_);
  EXPECT_EQ(rec.setsWithFrames(), 3u);
  EXPECT_THAT(rec.problems().at(0), HasSubstr("manifest.json: unreadable"));
  const std::vector<cv::Mat> imgs = rec.images(rec.sets()[1]);
  ASSERT_EQ(imgs.size(), 2u);
  EXPECT_EQ(imgs[1].cols, 128);
  // And repair still repairs the log, leaving the manifest as it is.
  const RepairReport rep = repairSession(dir_);
  EXPECT_THAT(rep.problems.back(), HasSubstr("manifest.json: unreadable, left as it is"));
}

TEST_F(StoreTest, RepairRefusesASessionThatIsBeingRecorded) {
  FrameMaker maker(2, 64, 48);
  StoreOptions o = options(2);
  SessionStore store(o);
  store.submit(maker.make(0));
  testing::expectThrowsWith<StoreError>([&] { repairSession(dir_); },
                                        "running process is recording", "repaired under a writer");
}

// The catalogue of a storage root: its session folders by name, and at a daemon's start the
// unfinished ones repaired, the finished and the foreign left as they are.
TEST_F(StoreTest, TheCatalogueRepairsOnlyWhatAPreviousDaemonLeftUnfinished) {
  const fs::path sessions = dir_ / "sessions";
  EXPECT_TRUE(sessionFolders(dir_).empty()) << "no sessions folder yet";
  for (const char* name : {"a_done", "b_killed", "c_no_store", "d_bad", "e_killed_starting"})
    fs::create_directories(sessions / name);
  // Killed as it started: the store open, no manifest written yet.
  writeSession(sessions / "e_killed_starting", 1);
  fs::remove(sessions / "e_killed_starting" / "manifest.json");
  writeSession(sessions / "b_killed", 4);
  std::ofstream(sessions / "b_killed" / "manifest.json") << R"({"state": "running", "name": "b"})";
  writeSession(sessions / "a_done", 3);
  std::ofstream(sessions / "a_done" / "manifest.json") << R"({"state": "finished", "name": "a"})";
  // c_no_store: markers only, nothing to repair.
  std::ofstream(sessions / "c_no_store" / "manifest.json") << R"({"state": "running"})";
  writeSession(sessions / "d_bad", 2);
  std::ofstream(sessions / "d_bad" / "manifest.json") << "[1, 2";
  std::ofstream(sessions / "notes.txt") << "not a session";

  const auto folders = sessionFolders(dir_);
  ASSERT_EQ(folders.size(), 5u);
  EXPECT_EQ(folders[0].filename(), "a_done");
  EXPECT_EQ(folders[3].filename(), "d_bad");

  const auto repaired = repairUnfinished(dir_);
  ASSERT_EQ(repaired.size(), 3u);
  EXPECT_EQ(repaired[2].session.filename(), "e_killed_starting");
  EXPECT_EQ(repaired[2].state, "no manifest");
  EXPECT_EQ(repaired[2].error, "");
  const auto e = SessionManifest::read(sessions / "e_killed_starting");
  ASSERT_TRUE(e) << "repair writes the manifest the killed daemon had not";
  EXPECT_EQ(e->stateName(), "interrupted");
  EXPECT_EQ(e->json()["repair"]["previous_state"], "no manifest");
  EXPECT_EQ(repaired[0].session.filename(), "b_killed");
  EXPECT_EQ(repaired[0].state, "running");
  EXPECT_EQ(repaired[0].error, "");
  EXPECT_EQ(repaired[0].report.committed, 4u);
  EXPECT_EQ(SessionManifest::read(sessions / "b_killed")->stateName(), "interrupted");
  EXPECT_EQ(repaired[1].session.filename(), "d_bad");
  EXPECT_THAT(repaired[1].error, HasSubstr("manifest.json"));
  EXPECT_EQ(SessionManifest::read(sessions / "a_done")->stateName(), "finished");
  EXPECT_TRUE(repairUnfinished(dir_).size() == 1u) << "b is done; d stays unreadable";
}

TEST_F(StoreTest, BadLayoutFilesNameTheFieldAndTheValue) {
  writeSession(dir_, 1);
  std::ofstream(dir_ / "store.json") << R"({"format": "handscan-store/1", "codec": "zip",
    "segment_bytes": 1024, "header_bytes": 512, "cameras": ["a"], "roots": ["."]})";
  testing::expectThrowsWith<StoreError>(
      [&] { SessionReader r(dir_); }, "store.json: codec: expected raw or lz4 (got '\"zip\"')", "");
}

// A full disk: a 4 MiB tmpfs (root only; skipped otherwise).
TEST_F(StoreTest, AFullDiskFailsItsRootAndKeepsWhatWasWritten) {
  const fs::path mnt = dir_ / "small";
  fs::create_directories(mnt);
  if (::geteuid() != 0 || ::mount("tmpfs", mnt.c_str(), "tmpfs", 0, "size=4m") != 0)
    GTEST_SKIP() << "needs root to mount a small tmpfs";
  const fs::path session = mnt / "s";
  fs::create_directories(session);
  size_t recorded = 0;
  std::string failure;
  {
    FrameMaker maker(2, 400, 300, 64);  // 2 × 120 kB a set: ~17 sets fit
    StoreOptions o = options(2);
    o.session = session;
    o.preallocate_bytes = 1 << 20;
    SessionStore store(o);
    for (uint64_t s = 0; s < 40; ++s) {
      store.submit(maker.make(s));
      ::usleep(2000);
    }
    store.finish();
    const StoreStats st = store.stats();
    EXPECT_EQ(st.recorded + st.dropped(), 40u);
    EXPECT_GT(st.recorded, 5u);
    EXPECT_GT(st.dropped_write + st.dropped_failed, 0u);
    failure = st.failure;
    recorded = st.recorded;
  }
  EXPECT_THAT(failure, HasSubstr("storage root " + session.string()));
  EXPECT_THAT(failure, HasSubstr("full"));
  {
    const SessionReader r(session);
    EXPECT_EQ(r.sets().size(), recorded);
    FrameMaker maker(2, 400, 300, 1);
    for (const SetLine& set : r.sets())
      for (size_t c = 0; c < 2; ++c) {
        StoredFrame f;
        ASSERT_TRUE(r.read(set, c, &f));
        EXPECT_TRUE(maker.matches(f, set.seq, static_cast<int>(c)));
      }
  }
  ::umount(mnt.c_str());
}

}  // namespace
}  // namespace handscan::store
