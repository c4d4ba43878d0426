// The control calls' requests checked and mapped without a rig: each bad field is refused with
// its name and value, and each good request means what the API says (docs/service.md).
#include "daemon/service/requests.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>

namespace handscan::service {
namespace {

using ::testing::HasSubstr;

// The message of the ServiceError `f` throws, "" when it throws none (or another kind).
template <class F>
std::string refusal(F&& f, ErrorCode* code = nullptr) {
  try {
    f();
  } catch (const ServiceError& e) {
    if (code) *code = e.code();
    return e.what();
  }
  return "";
}

v1::StartSessionRequest timed(double rate_hz) {
  v1::StartSessionRequest q;
  q.set_name("s1");
  q.set_rate_hz(rate_hz);
  return q;
}

TEST(StartSessionRequest, ATimedDurationBecomesItsTriggerCount) {
  v1::StartSessionRequest q = timed(30);
  q.set_duration_s(2.5);
  const SessionSpec s = sessionSpecOf(q, "ana");
  EXPECT_EQ(s.frames, 75u);
  EXPECT_EQ(s.rate_hz, 30);
  EXPECT_EQ(s.duration_s, 2.5);
  EXPECT_EQ(s.started_by, "ana");
  EXPECT_TRUE(s.record);
  EXPECT_FALSE(s.raw_frames);
  EXPECT_FALSE(s.codec);
  EXPECT_FALSE(s.stages);
  EXPECT_FALSE(s.projector);
}

TEST(StartSessionRequest, AManualDurationStaysAClockAndAShortOneIsOneTrigger) {
  v1::StartSessionRequest q;
  q.set_name("m");
  q.set_manual_triggers(true);
  q.set_duration_s(60);
  EXPECT_EQ(sessionSpecOf(q, "x").frames, 0u);
  v1::StartSessionRequest t = timed(1);
  t.set_duration_s(0.1);
  EXPECT_EQ(sessionSpecOf(t, "x").frames, 1u);
}

TEST(StartSessionRequest, MapsCodecStagesProjectorAndMetadata) {
  v1::StartSessionRequest q = timed(10);
  q.set_record_frames(true);
  q.set_codec(v1::CODEC_LZ4);
  q.add_stages("markers");
  q.set_projector(v1::PROJECTOR_MODE_EVERY_NTH);
  q.set_projector_every(3);
  (*q.mutable_metadata())["subject"] = "S07\tleft hand";
  const SessionSpec s = sessionSpecOf(q, "x");
  EXPECT_TRUE(s.raw_frames);
  ASSERT_TRUE(s.codec);
  EXPECT_EQ(*s.codec, store::Codec::kLz4);
  ASSERT_TRUE(s.stages);
  EXPECT_EQ(*s.stages, std::vector<std::string>{"markers"});
  ASSERT_TRUE(s.projector);
  EXPECT_EQ(*s.projector, ProjectorMode::kEveryNth);
  EXPECT_EQ(s.projector_every, 3);
  EXPECT_EQ(s.metadata.at("subject"), "S07\tleft hand");
  q.set_codec(v1::CODEC_RAW);
  EXPECT_EQ(*sessionSpecOf(q, "x").codec, store::Codec::kRaw);
  q.set_transient(false);
  q.set_projector(v1::PROJECTOR_MODE_STROBED);
  q.set_projector_every(0);
  EXPECT_EQ(*sessionSpecOf(q, "x").projector, ProjectorMode::kStrobed);
}

// "k<i>". Built by appending, and the values below assigned as std::string: g++ 12 at -O3
// warns (-Wrestrict, a known false positive) on `"k" + std::to_string(i)` and on a char
// literal assigned to the map's value inlined here.
std::string keyNumbered(int i) {
  std::string k = "k";
  k += std::to_string(i);
  return k;
}

struct Bad {
  const char* what;
  std::function<void(v1::StartSessionRequest&)> edit;
  const char* field;  // the message starts "<field>: "
  const char* value;  // and shows the value it got
};

TEST(StartSessionRequest, RefusesEachBadFieldByNameAndValue) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const std::vector<Bad> cases = {
      {"a path for a name", [](auto& q) { q.set_name("../x"); }, "name", "../x"},
      {"an empty name", [](auto& q) { q.set_name(""); }, "name", ""},
      {"a negative rate", [](auto& q) { q.set_rate_hz(-1); }, "rate_hz", "-1"},
      {"a NaN rate", [nan](auto& q) { q.set_rate_hz(nan); }, "rate_hz", "nan"},
      {"too fast", [](auto& q) { q.set_rate_hz(1e6); }, "rate_hz", "1e+06"},
      {"too slow", [](auto& q) { q.set_rate_hz(0.001); }, "rate_hz", "0.001"},
      {"rate 0 without manual", [](auto& q) { q.set_rate_hz(0); }, "rate_hz", "0"},
      {"timed and manual", [](auto& q) { q.set_manual_triggers(true); }, "manual_triggers", "30"},
      {"too many frames", [](auto& q) { q.set_frames(2000000000ull); }, "frames", "2000000000"},
      {"a negative duration", [](auto& q) { q.set_duration_s(-5); }, "duration_s", "-5"},
      {"a duration past a week", [](auto& q) { q.set_duration_s(1e7); }, "duration_s", "1e+07"},
      {"frames and duration",
       [](auto& q) {
         q.set_frames(10);
         q.set_duration_s(1);
       },
       "duration_s", "frames 10"},
      {"transient with frames",
       [](auto& q) {
         q.set_transient(true);
         q.set_record_frames(true);
       },
       "record_frames", "record_frames"},
      {"a codec without frames", [](auto& q) { q.set_codec(v1::CODEC_RAW); }, "codec", "CODEC_RAW"},
      {"an unknown codec",
       [](auto& q) {
         q.set_record_frames(true);
         q.set_codec(static_cast<v1::Codec>(77));
       },
       "codec", "77"},
      {"an unknown stage", [](auto& q) { q.add_stages("nope"); }, "stages[0]", "nope"},
      {"a stage twice",
       [](auto& q) {
         q.add_stages("markers");
         q.add_stages("markers");
       },
       "stages[1]", "markers"},
      {"an unknown projector mode",
       [](auto& q) { q.set_projector(static_cast<v1::ProjectorMode>(99)); }, "projector", "99"},
      {"every-nth without n", [](auto& q) { q.set_projector(v1::PROJECTOR_MODE_EVERY_NTH); },
       "projector_every", "0"},
      {"n without every-nth", [](auto& q) { q.set_projector_every(4); }, "projector_every", "4"},
      {"a metadata key with a space", [](auto& q) { (*q.mutable_metadata())["a b"] = "v"; },
       "metadata", "a b"},
      {"a control character in a value",
       [](auto& q) { (*q.mutable_metadata())["k"] = std::string("a\x01z"); }, "metadata[k]",
       "control characters"},
      {"a 5 kB value", [](auto& q) { (*q.mutable_metadata())["k"] = std::string(5000, 'v'); },
       "metadata[k]", "5000"},
      {"65 keys",
       [](auto& q) {
         for (int i = 0; i < 65; ++i)
           (*q.mutable_metadata())[keyNumbered(i)] = std::string("v");
       },
       "metadata", "65"},
      {"20 kB in all",
       [](auto& q) {
         for (int i = 0; i < 5; ++i)
           (*q.mutable_metadata())[keyNumbered(i)] = std::string(4000, 'v');
       },
       "metadata", "bytes in all"},
  };
  for (const Bad& c : cases) {
    v1::StartSessionRequest q = timed(30);
    c.edit(q);
    ErrorCode code = ErrorCode::kInternal;
    const std::string why = refusal([&] { sessionSpecOf(q, "x"); }, &code);
    EXPECT_EQ(code, ErrorCode::kInvalidArgument) << c.what;
    EXPECT_EQ(why.rfind(std::string(c.field) + ": ", 0), 0u) << c.what << ": " << why;
    EXPECT_THAT(why, HasSubstr(c.value)) << c.what;
  }
}

TEST(TriggerRequest, AtMostAHundredPulsesAndNoneMeansOne) {
  v1::TriggerRequest q;
  EXPECT_EQ(triggerCountOf(q), 1u);
  q.set_count(100);
  EXPECT_EQ(triggerCountOf(q), 100u);
  q.set_count(101);
  EXPECT_THAT(refusal([&] { triggerCountOf(q); }), HasSubstr("count: at most 100"));
}

TEST(TriggerRate, RefusesWhatNoRigCanDo) {
  EXPECT_EQ(refusal([] { checkTriggerRate(0); }), "");
  EXPECT_EQ(refusal([] { checkTriggerRate(0.01); }), "");
  EXPECT_EQ(refusal([] { checkTriggerRate(1000); }), "");
  for (const double bad : {-1.0, 0.005, 1000.5, std::numeric_limits<double>::infinity()})
    EXPECT_THAT(refusal([bad] { checkTriggerRate(bad); }), HasSubstr("rate_hz: must be")) << bad;
}

std::vector<CameraEntry> rigOf(int markers, int scanners) {
  std::vector<CameraEntry> cams;
  for (int i = 0; i < markers + scanners; ++i) {
    CameraEntry e;
    e.config.name = "cam_" + std::to_string(i);
    e.config.exposure_us = 4000;
    e.role = i < markers ? CameraRole::kMarker : CameraRole::kScanner;
    cams.push_back(e);
  }
  return cams;
}

TEST(CameraIndex, ByNameOrNumberAndTheRefusalNamesTheRig) {
  const std::vector<std::string> names = {"cam_a", "cam_b", "7"};
  EXPECT_EQ(cameraIndexOf(names, "cam_b", "camera"), 1);
  EXPECT_EQ(cameraIndexOf(names, "7", "camera"), 2);  // a name first, then a number
  EXPECT_EQ(cameraIndexOf(names, "0", "camera"), 0);
  for (const std::string& bad : std::vector<std::string>{"3", "-1", "", "1x", "cam_c"})
    EXPECT_THAT(refusal([&] { cameraIndexOf(names, bad, "cameras[2]"); }),
                HasSubstr("cameras[2]: no camera '" + bad + "' in the rig (3 cameras: cam_a … 7)"))
        << bad;
  // A long name, or one with control characters, is echoed short and escaped: the whole of a
  // 10 kB name in a gRPC status passes the client's metadata limit.
  const std::string long_refusal =
      refusal([&] { cameraIndexOf(names, "x\n" + std::string(10000, 'z'), "camera"); });
  EXPECT_LT(long_refusal.size(), 200u);
  EXPECT_EQ(long_refusal.find('\n'), std::string::npos);
  EXPECT_THAT(long_refusal, HasSubstr("(10002 bytes)"));
}

TEST(CameraSettingsRequest, ARoleOrAListEachOnceAndOnlyWhatWasGivenChanges) {
  const auto cams = rigOf(3, 2);
  v1::SetCameraSettingsRequest q;
  q.set_gain_db(6);
  q.set_role(v1::CAMERA_ROLE_SCANNER);
  auto c = cameraSettingsOf(q, cams);
  EXPECT_EQ(c.cameras, (std::vector<int>{3, 4}));
  const CameraConfig after = c.apply(cams[3].config);
  EXPECT_EQ(after.gain_db, 6);
  EXPECT_EQ(after.exposure_us, 4000);  // not given: kept
  EXPECT_EQ(after.name, "cam_3");

  v1::SetCameraSettingsRequest l;
  l.set_exposure_us(800);
  l.add_cameras("cam_2");
  l.add_cameras("0");
  l.add_cameras("cam_2");
  EXPECT_EQ(cameraSettingsOf(l, cams).cameras, (std::vector<int>{2, 0}));

  v1::SetCameraSettingsRequest all;
  all.set_white_balance_red(1.5);
  EXPECT_EQ(cameraSettingsOf(all, cams).cameras.size(), 5u);
}

TEST(CameraSettingsRequest, RefusesEachBadFieldByName) {
  const auto cams = rigOf(2, 1);
  const std::vector<std::pair<std::function<void(v1::SetCameraSettingsRequest&)>, std::string>>
      cases = {
          {[](auto& q) { q.set_exposure_us(5); }, "exposure_us: must be 10..1000000 µs (got 5)"},
          {[](auto& q) { q.set_exposure_us(std::nan("")); }, "exposure_us: must be"},
          {[](auto& q) { q.set_gain_db(49); }, "gain_db: must be 0..48 dB (got 49)"},
          {[](auto& q) { q.set_white_balance_red(0.05); }, "white_balance_red: must be 0.1..10"},
          {[](auto& q) { q.set_white_balance_blue(11); }, "white_balance_blue: must be 0.1..10"},
          {[](auto& q) { q.clear_gain_db(); }, "exposure_us: nothing to set"},
          {[](auto& q) { q.set_role(static_cast<v1::CameraRole>(9)); }, "role: unknown (got 9)"},
          {[](auto& q) {
             q.set_role(v1::CAMERA_ROLE_MARKER);
             q.add_cameras("cam_0");
           },
           "cameras: give a role or a list"},
          {[](auto& q) { q.add_cameras("cam_9"); }, "cameras[0]: no camera 'cam_9'"},
      };
  for (const auto& [edit, message] : cases) {
    v1::SetCameraSettingsRequest q;
    q.set_gain_db(3);
    edit(q);
    EXPECT_THAT(refusal([&] { cameraSettingsOf(q, cams); }), HasSubstr(message));
  }
}

TEST(CheckRequest, DefaultsAndBounds) {
  v1::CheckRequest q;
  const PreflightOptions o = preflightOf(q);
  EXPECT_EQ(o.rate_hz, 30);
  EXPECT_EQ(o.triggers, 5u);
  EXPECT_EQ(o.duration_s, 60);
  EXPECT_FALSE(o.record_frames);
  q.set_rate_hz(2);
  q.set_triggers(60);
  q.set_record_frames(true);
  q.set_duration_s(10);
  const PreflightOptions p = preflightOf(q);
  EXPECT_EQ(p.rate_hz, 2);
  EXPECT_EQ(p.triggers, 60u);
  EXPECT_EQ(p.duration_s, 10);
  EXPECT_TRUE(p.record_frames);
  q.set_rate_hz(1);
  q.set_triggers(31);  // 31 s
  EXPECT_THAT(refusal([&] { preflightOf(q); }), HasSubstr("triggers: the self-test must fit"));
  q.set_triggers(101);
  EXPECT_THAT(refusal([&] { preflightOf(q); }), HasSubstr("triggers: at most 100 (got 101)"));
  q.set_triggers(5);
  q.set_rate_hz(0.5);
  EXPECT_THAT(refusal([&] { preflightOf(q); }), HasSubstr("rate_hz: must be 1..1000 Hz"));
  q.set_rate_hz(1);
  q.set_duration_s(-1);
  EXPECT_THAT(refusal([&] { preflightOf(q); }), HasSubstr("duration_s: must be 0..604800"));
}

TEST(PreviewRequest, QualityAndWidth) {
  v1::GetPreviewRequest q;
  EXPECT_EQ(previewQualityOf(q), 85);
  q.set_quality(40);
  EXPECT_EQ(previewQualityOf(q), 40);
  q.set_quality(101);
  EXPECT_THAT(refusal([&] { previewQualityOf(q); }), HasSubstr("quality: must be 1..100"));
  q.set_quality(0);
  q.set_max_width(15);
  EXPECT_THAT(refusal([&] { previewQualityOf(q); }), HasSubstr("max_width: must be 16..16384"));
  q.set_max_width(16);
  EXPECT_EQ(previewQualityOf(q), 85);
}

}  // namespace
}  // namespace handscan::service
