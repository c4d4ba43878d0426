// How the service reports what the daemon knows (daemon/service/status_parts.h), without a rig.
#include "daemon/service/status_parts.h"

#include <google/protobuf/descriptor.h>
#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>

#include "tests/support/temp_dir.h"

namespace handscan::service {
namespace {

namespace fs = std::filesystem;

TEST(StatusParts, EveryCameraCounterReachesStatusUnderItsName) {
  CameraCounts k;
  uint64_t v = 7;
  for (const auto& f : kCameraCounterFields)
    k.*f.count = v += 1000;
  v1::CameraStatus cs;
  setCounters(k, &cs);
  const auto* d = v1::CameraStatus::descriptor();
  for (const auto& f : kCameraCounterFields) {
    const auto* field = d->FindFieldByName(f.name);
    ASSERT_NE(field, nullptr) << "CameraStatus has no field " << f.name;
    ASSERT_EQ(field->cpp_type(), google::protobuf::FieldDescriptor::CPPTYPE_UINT64) << f.name;
    EXPECT_EQ(cs.GetReflection()->GetUInt64(cs, field), k.*f.count) << f.name;
  }
}

nlohmann::json finishedManifest() {
  return {{"name", "s1"},
          {"state", "finished"},
          {"started_by", "alice"},
          {"started_utc", "2026-12-24T01:02:03Z"},
          {"started_host_ns", 1'000'000'000},
          {"stopped_host_ns", 3'500'000'000},
          {"spec", {{"rate_hz", 30.0}, {"frames", 75}, {"raw_frames", true}, {"codec", "lz4"}}},
          {"stages", {"markers", 5, "oneshot"}},
          {"metadata", {{"subject", "p07"}, {"n", 3}}},
          {"trigger", {{"pulses", 75}, {"missed_deadlines", 2}}},
          {"frame_sets",
           {{"complete", 70}, {"partial", 3}, {"processed", 72}, {"skipped_by_stages", 1}}},
          {"store", {{"sets_recorded", 73}, {"sets_dropped", 0}}},
          {"incomplete", true},
          {"losses", {{{"count", 2}, {"why", "2 trigger deadlines missed"}}, {{"count", 3}}}}};
}

TEST(StatusParts, AManifestGivesTheSessionAsTheDaemonWroteIt) {
  const v1::SessionInfo i = sessionInfoOf(finishedManifest(), "/data/sessions/s1");
  EXPECT_EQ(i.name(), "s1");
  EXPECT_EQ(i.state(), v1::SESSION_STATE_FINISHED);
  EXPECT_EQ(i.path(), "/data/sessions/s1");
  EXPECT_EQ(i.started_by(), "alice");
  EXPECT_EQ(i.started_unix_ns(), 1798074123LL * 1'000'000'000);  // date -d 2026-12-24T01:02:03Z +%s
  EXPECT_DOUBLE_EQ(i.duration_s(), 2.5);
  EXPECT_EQ(i.rate_hz(), 30.0);
  EXPECT_EQ(i.frames(), 75u);
  EXPECT_TRUE(i.raw_frames());
  EXPECT_EQ(i.codec(), v1::CODEC_LZ4);
  ASSERT_EQ(i.stages_size(), 2) << "a stage that is not a name is left out";
  EXPECT_EQ(i.stages(1), "oneshot");
  EXPECT_EQ(i.metadata().at("subject"), "p07");
  EXPECT_EQ(i.metadata().count("n"), 0u) << "metadata values are strings";
  EXPECT_EQ(i.triggers(), 75u);
  EXPECT_EQ(i.missed_deadlines(), 2u);
  EXPECT_EQ(i.complete(), 70u);
  EXPECT_EQ(i.partial(), 3u);
  EXPECT_EQ(i.processed(), 72u);
  EXPECT_EQ(i.skipped(), 1u);
  EXPECT_EQ(i.recorded(), 73u);
  EXPECT_TRUE(i.incomplete());
  ASSERT_EQ(i.losses_size(), 1) << "a loss without its words is left out";
  EXPECT_EQ(i.losses(0), "2 trigger deadlines missed");
}

TEST(StatusParts, AManifestFromBeforeTheLossesSaysIncompleteWhenSetsWentUnrecorded) {
  nlohmann::json m = finishedManifest();
  m.erase("incomplete");
  m.erase("losses");
  EXPECT_TRUE(sessionInfoOf(m, "/s").incomplete()) << "73 recorded of 75 triggers";
  m["store"]["sets_recorded"] = 75;
  EXPECT_FALSE(sessionInfoOf(m, "/s").incomplete());
  m.erase("name");
  EXPECT_EQ(sessionInfoOf(m, "/data/sessions/from_folder").name(), "from_folder");
  m["state"] = "exploded";
  EXPECT_EQ(sessionInfoOf(m, "/s").state(), v1::SESSION_STATE_UNSPECIFIED);
}

TEST(StatusParts, AFolderWhoseManifestIsWrongGivesTheSessionWithAnErrorNotAnException) {
  const testing::TempDir dir("status_parts");
  const fs::path s = dir.path() / "bad";
  fs::create_directories(s);
  EXPECT_FALSE(sessionInfoInFolder(s).has_value()) << "no manifest: not a session";
  std::ofstream(s / "manifest.json")
      << R"({"name": "bad", "state": "finished", "spec": {"frames": "many"}})";
  auto i = sessionInfoInFolder(s);
  ASSERT_TRUE(i.has_value());
  EXPECT_EQ(i->name(), "bad");
  EXPECT_EQ(i->state(), v1::SESSION_STATE_UNSPECIFIED);
  EXPECT_NE(i->error().find((s / "manifest.json").string() + ": unreadable"), std::string::npos)
      << i->error();
  std::ofstream(s / "manifest.json", std::ios::trunc) << "{\"name\": \"bad\", \"sta";
  i = sessionInfoInFolder(s);
  ASSERT_TRUE(i.has_value());
  EXPECT_NE(i->error().find("unreadable"), std::string::npos) << i->error();
}

TEST(StatusParts, TheStoreAndTheTriggerLatenessAsStatusShowsThem) {
  store::StoreStats k;
  k.recorded = 10;
  k.queued_sets = 2;
  k.held_bytes = 3'000'000;
  k.held_peak_bytes = 40'000'000;
  k.seconds = 2;
  k.disk_bytes = 50'000'000;
  k.raw_bytes = 400;
  k.payload_bytes = 100;
  k.failure = "storage: No space left on device";
  v1::StoreStatus so;
  setStoreStats(k, true, &so);
  EXPECT_TRUE(so.recording());
  EXPECT_EQ(so.recorded(), 10u);
  EXPECT_EQ(so.backlog_sets(), 2u);
  EXPECT_DOUBLE_EQ(so.backlog_mb(), 3.0);
  EXPECT_DOUBLE_EQ(so.backlog_peak_mb(), 40.0);
  EXPECT_DOUBLE_EQ(so.mb_per_s(), 25.0);
  EXPECT_DOUBLE_EQ(so.compression(), 4.0);
  EXPECT_EQ(so.failure(), k.failure);
  k.seconds = 0;
  k.payload_bytes = 0;
  setStoreStats(k, false, &so);
  EXPECT_EQ(so.mb_per_s(), 0) << "no time yet: no rate, not a division by zero";
  EXPECT_EQ(so.compression(), 1);

  v1::Lateness l;
  setLateness({100, 31.5, 57.5, 1030.2}, &l);
  EXPECT_EQ(l.count(), 100u);
  EXPECT_EQ(l.p99_us(), 57.5);
  EXPECT_EQ(l.max_us(), 1030.2);
  EXPECT_GT(freeGb(fs::temp_directory_path() / "no" / "such" / "folder"), 0)
      << "its nearest parent";
}

}  // namespace
}  // namespace handscan::service
