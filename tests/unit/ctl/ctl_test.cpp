// handscanctl as an operator meets it, without a daemon: targets that are refused with a clear
// message, the rate test's answer from canned steps, exit codes, --json output that is one
// document, and the metadata every call carries, against an in-process fake of handscand's
// three services on a Unix socket.
#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <sstream>

#include "clients/handscanctl/commands.h"
#include "clients/handscanctl/errors.h"
#include "clients/handscanctl/format.h"
#include "clients/handscanctl/ratetest.h"
#include "clients/handscanctl/render.h"
#include "clients/handscanctl/requests.h"
#include "clients/handscanctl/target.h"

namespace handscan::ctl {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using ::testing::Not;

// ---- targets ----

TEST(Target, UnixSocketPathsAsGivenOrInGrpcSpelling) {
  const Target a = parseTarget("unix:/run/handscan/handscand.sock");
  EXPECT_EQ(a.kind, Target::Kind::kUnix);
  EXPECT_EQ(a.path, "/run/handscan/handscand.sock");
  EXPECT_EQ(a.grpcAddress(), "unix:/run/handscan/handscand.sock");
  EXPECT_EQ(parseTarget("unix:///tmp/x.sock").path, "/tmp/x.sock");
  EXPECT_EQ(parseTarget("unix:rel/x.sock").path, "rel/x.sock");
}

TEST(Target, HostPortAndBracketedIpv6) {
  const Target t = parseTarget("rig-pc.lab:50051");
  EXPECT_EQ(t.kind, Target::Kind::kTcp);
  EXPECT_EQ(t.host, "rig-pc.lab");
  EXPECT_EQ(t.port, 50051);
  const Target v6 = parseTarget("[::1]:7000");
  EXPECT_EQ(v6.host, "::1");
  EXPECT_EQ(v6.port, 7000);
  EXPECT_EQ(v6.grpcAddress(), "ipv6:[::1]:7000");
  EXPECT_EQ(parseTarget("10.0.0.5:1").port, 1);
}

TEST(Target, BadFormsSayWhatWasExpectedAndWhatCame) {
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"", "expected unix:PATH or HOST:PORT"},
      {"/run/x.sock", "a socket path needs unix: (unix:/run/x.sock)"},
      {"unix:", "the path is missing"},
      {"rig-pc", "the port is missing"},
      {"rig-pc:", "the port is missing"},
      {"rig-pc:0", "a port 1..65535"},
      {"rig-pc:70000", "a port 1..65535"},
      {"rig-pc:50x", "a port 1..65535"},
      {"::1:50051", "an IPv6 address needs brackets, [::1]:PORT"},
      {"[::1]", "the port is missing"},
      {"[::1:5", "the ']' is missing"},
      {"[rig]:5", "an IPv6 address between"},
      {"https://rig:443", "no scheme"},
      {"rig pc:5", "a host name or address"},
  };
  for (const auto& [text, why] : cases) {
    try {
      parseTarget(text);
      ADD_FAILURE() << "accepted '" << text << "'";
    } catch (const std::invalid_argument& e) {
      EXPECT_THAT(e.what(), HasSubstr("--target: ")) << text;
      EXPECT_THAT(e.what(), HasSubstr(why)) << text;
      EXPECT_THAT(e.what(), HasSubstr("(got '" + text + "')")) << text;
    }
  }
}

// ---- the rate test's answer ----

v1::SessionInfo session(const std::string& name, uint64_t triggers, uint64_t complete,
                        uint64_t partial, uint64_t skipped, uint64_t store_dropped = 0,
                        v1::SessionState state = v1::SESSION_STATE_FINISHED) {
  v1::SessionInfo s;
  s.set_name(name);
  s.set_state(state);
  s.set_triggers(triggers);
  s.set_complete(complete);
  s.set_partial(partial);
  s.set_skipped(skipped);
  s.set_processed(complete + partial - skipped);
  s.set_store_dropped(store_dropped);
  return s;
}

v1::Status statusOf(const v1::SessionInfo& s, uint64_t underruns_per_camera, int cameras = 3) {
  v1::Status st;
  *st.mutable_session() = s;
  for (int i = 0; i < cameras; ++i)
    st.add_cameras()->set_underruns(underruns_per_camera);
  st.mutable_drops()->set_camera(underruns_per_camera * cameras);
  st.mutable_trigger_lateness()->set_p99_us(40);
  auto* stage = st.add_stages();
  stage->set_stage("markers");
  stage->set_p99_ms(12.5);
  return st;
}

RatetestStep step(double hz, const v1::SessionInfo& s, bool stages_given = false) {
  return makeStep(hz, stages_given, s, nullptr, nullptr, nullptr);
}

TEST(Ratetest, ZeroDropNeedsEveryTriggerAsACompleteSet) {
  EXPECT_TRUE(zeroDrop(step(30, session("a", 300, 300, 0, 0))));
  EXPECT_FALSE(zeroDrop(step(30, session("a", 300, 299, 1, 0)))) << "a partial set";
  EXPECT_FALSE(zeroDrop(step(30, session("a", 300, 299, 0, 0)))) << "a set still missing";
  EXPECT_FALSE(zeroDrop(step(30, session("a", 300, 300, 0, 0, 2)))) << "the store dropped";
  EXPECT_FALSE(zeroDrop(step(30, session("a", 0, 0, 0, 0)))) << "no trigger at all";
  EXPECT_FALSE(zeroDrop(step(30, session("a", 300, 300, 0, 0, 0, v1::SESSION_STATE_FAILED))));
}

TEST(Ratetest, SkippedSetsAreDropsOnlyWhenStagesWereGiven) {
  // As `handscan bench capture`, whose stages are always given (default frame-stats).
  const v1::SessionInfo s = session("a", 300, 300, 0, 5);
  EXPECT_TRUE(zeroDrop(step(30, s, false)));
  EXPECT_FALSE(zeroDrop(step(30, s, true)));
}

TEST(Ratetest, UnderrunsCountOnlyWhatTheStepAdded) {
  // The daemon's camera counters run from its start: 4 underruns per camera before the step.
  const v1::SessionInfo s = session("b", 300, 300, 0, 0);
  const v1::Status before = statusOf(session("a", 10, 10, 0, 0), 4);
  const v1::Status same = statusOf(s, 4), more = statusOf(s, 5);
  const RatetestStep clean = makeStep(30, false, s, &before, &same, &same);
  EXPECT_EQ(clean.underruns, 0u);
  EXPECT_EQ(clean.drops.camera(), 0u);
  EXPECT_TRUE(zeroDrop(clean));
  const RatetestStep lossy = makeStep(30, false, s, &before, &same, &more);
  EXPECT_EQ(lossy.underruns, 3u);
  EXPECT_EQ(lossy.drops.camera(), 3u);
  EXPECT_FALSE(zeroDrop(lossy));
  // Counters reset at a session's start (lower than before): they count from 0.
  const v1::Status reset = statusOf(s, 1);
  EXPECT_EQ(makeStep(30, false, s, &before, &reset, &reset).underruns, 3u);
  // A status of another session says nothing about this one.
  const v1::Status other = statusOf(session("c", 1, 1, 0, 0), 9);
  EXPECT_EQ(makeStep(30, false, s, &before, &other, &other).underruns, 0u);
  EXPECT_DOUBLE_EQ(makeStep(30, false, s, &before, &same, &more).lateness.p99_us(), 40);
  EXPECT_DOUBLE_EQ(stageLatencyP99Ms(makeStep(30, false, s, &before, &same, &more)), 12.5);
}

TEST(Ratetest, TheAnswerIsTheUnbrokenRunOfZeroDropStepsFromTheFirst) {
  const auto ok = [](double hz) { return step(hz, session("s", 100, 100, 0, 0)); };
  const auto bad = [](double hz) { return step(hz, session("s", 100, 98, 2, 0)); };
  EXPECT_DOUBLE_EQ(highestZeroDropHz({ok(10), ok(20), ok(30)}), 30);
  // A lucky step after the first failure (--all) does not raise the answer.
  EXPECT_DOUBLE_EQ(highestZeroDropHz({ok(10), ok(20), bad(30), ok(40)}), 20);
  EXPECT_DOUBLE_EQ(highestZeroDropHz({bad(10), ok(20)}), 0);
  EXPECT_DOUBLE_EQ(highestZeroDropHz({}), 0);
  EXPECT_EQ(answerLine(20), "ratetest: highest zero-drop rate: 20.0 Hz\n");
  const auto j = ratetestJson({ok(10), bad(20)});
  EXPECT_DOUBLE_EQ(j["highest_zero_drop_hz"].get<double>(), 10);
  ASSERT_EQ(j["steps"].size(), 2u);
  EXPECT_TRUE(j["steps"][0]["zero_drop"].get<bool>());
  EXPECT_EQ(j["steps"][1]["partial"].get<uint64_t>(), 2u);
}

TEST(Ratetest, SweepRatesIncludeTheLastAndRefuseBadRanges) {
  EXPECT_EQ(sweepRates(10, 40, 10), (std::vector<double>{10, 20, 30, 40}));
  EXPECT_EQ(sweepRates(10, 45, 10), (std::vector<double>{10, 20, 30, 40}));
  EXPECT_EQ(sweepRates(0.1, 0.3, 0.1), (std::vector<double>{0.1, 0.2, 0.3}));
  EXPECT_EQ(sweepRates(30, 30, 5), (std::vector<double>{30}));
  EXPECT_THROW(sweepRates(40, 10, 10), std::invalid_argument);
  EXPECT_THROW(sweepRates(0, 10, 10), std::invalid_argument);
  EXPECT_THROW(sweepRates(1, 10, 0), std::invalid_argument);
  EXPECT_THROW(sweepRates(1, 1e6, 0.001), std::invalid_argument);
}

// ---- exit codes and requests ----

TEST(ExitCode, InvalidArgumentIsBadUsageEveryOtherErrorAFailure) {
  EXPECT_EQ(exitCodeFor(grpc::StatusCode::OK), 0);
  EXPECT_EQ(exitCodeFor(grpc::StatusCode::INVALID_ARGUMENT), 2);
  for (auto c : {grpc::StatusCode::UNAVAILABLE, grpc::StatusCode::FAILED_PRECONDITION,
                 grpc::StatusCode::PERMISSION_DENIED, grpc::StatusCode::UNAUTHENTICATED,
                 grpc::StatusCode::NOT_FOUND, grpc::StatusCode::DEADLINE_EXCEEDED,
                 grpc::StatusCode::RESOURCE_EXHAUSTED, grpc::StatusCode::INTERNAL})
    EXPECT_EQ(exitCodeFor(c), 1) << statusCodeName(c);
  EXPECT_EQ(statusCodeName(grpc::StatusCode::FAILED_PRECONDITION), "FAILED_PRECONDITION");
}

TEST(Requests, SessionStartOptionsBecomeTheRequest) {
  SessionStartArgs a;
  a.name = "hand-01";
  a.rate_hz = 60;
  a.duration_s = 12;
  a.raw = true;
  a.codec = "lz4";
  a.stages = {"markers", "oneshot"};
  a.projector = "every:4";
  a.meta = {"rig=B", "note=a=b"};
  a.purpose = "calibration";
  const v1::StartSessionRequest r = startSessionRequest(a);
  EXPECT_EQ(r.rate_hz(), 60);
  EXPECT_FALSE(r.manual_triggers());
  EXPECT_TRUE(r.record_frames());
  EXPECT_EQ(r.codec(), v1::CODEC_LZ4);
  EXPECT_EQ(r.projector(), v1::PROJECTOR_MODE_EVERY_NTH);
  EXPECT_EQ(r.projector_every(), 4);
  EXPECT_EQ(r.stages_size(), 2);
  EXPECT_EQ(r.metadata().at("note"), "a=b");
  EXPECT_EQ(r.metadata().at("purpose"), "calibration");
  EXPECT_FALSE(r.transient());
}

TEST(Requests, BadSessionStartsNameTheOption) {
  const auto refuse = [](auto edit, const std::string& why) {
    SessionStartArgs a;
    a.name = "x";
    a.rate_hz = 30;
    edit(a);
    try {
      startSessionRequest(a);
      ADD_FAILURE() << "accepted: " << why;
    } catch (const std::invalid_argument& e) {
      EXPECT_THAT(e.what(), HasSubstr(why));
    }
  };
  refuse([](SessionStartArgs& a) { a.rate_hz = kUnset; }, "--rate: expected a trigger rate");
  refuse([](SessionStartArgs& a) { a.manual = true; }, "--rate: not with --manual");
  refuse([](SessionStartArgs& a) { a.projector = "every:0"; }, "every:N with a whole N >= 1");
  refuse([](SessionStartArgs& a) { a.projector = "blink"; }, "(got 'blink')");
  refuse([](SessionStartArgs& a) { a.codec = "lz4"; }, "--codec: only with --raw");
  refuse([](SessionStartArgs& a) { a.meta = {"novalue"}; }, "--meta: expected KEY=VALUE");
  refuse([](SessionStartArgs& a) { a.meta = {"k=1", "k=2"}; }, "--meta: k given twice");
  refuse(
      [](SessionStartArgs& a) {
        a.meta = {"purpose=x"};
        a.purpose = "y";
      },
      "--purpose: given also as --meta purpose=x");
}

// ---- against a fake daemon ----

// What the fake answers and what it saw. \context Guarded by `mutex`: gRPC's threads and the
// test's.
struct FakeState {
  std::mutex mutex;
  std::map<std::string, grpc::Status> fail;  // method -> status to answer with
  std::vector<std::string> calls;
  std::string authorization, operator_name;
  v1::StartSessionRequest last_start;
  v1::SessionInfo current;  // the running or last session
  int polls_until_end = 0;  // GetSession answers RUNNING this many times first
  std::function<v1::SessionInfo(const v1::StartSessionRequest&)> finish;  // its counts once ended
  v1::SetCameraSettingsReply settings;

  // Records the call and its metadata; the status it should fail with, or OK.
  grpc::Status enter(grpc::ServerContext* ctx, const std::string& method) {
    std::lock_guard l(mutex);
    calls.push_back(method);
    const auto& md = ctx->client_metadata();
    auto get = [&](const char* k) {
      auto it = md.find(k);
      return it == md.end() ? std::string() : std::string(it->second.data(), it->second.size());
    };
    authorization = get("authorization");
    operator_name = get("handscan-operator");
    auto it = fail.find(method);
    return it == fail.end() ? grpc::Status::OK : it->second;
  }
};

class FakeControl final : public v1::Control::Service {
 public:
  explicit FakeControl(FakeState& s) : s_(s) {}
  grpc::Status TakeControl(grpc::ServerContext* c, const v1::TakeControlRequest*,
                           v1::ControlHolder* r) override {
    if (auto st = s_.enter(c, "TakeControl"); !st.ok()) return st;
    r->set_holder("alice@rig");
    return grpc::Status::OK;
  }
  grpc::Status StartSession(grpc::ServerContext* c, const v1::StartSessionRequest* q,
                            v1::SessionInfo* r) override {
    if (auto st = s_.enter(c, "StartSession"); !st.ok()) return st;
    std::lock_guard l(s_.mutex);
    s_.last_start = *q;
    s_.current = v1::SessionInfo();
    s_.current.set_name(q->name());
    s_.current.set_state(v1::SESSION_STATE_RUNNING);
    s_.current.set_rate_hz(q->rate_hz());
    polls_ = s_.polls_until_end;
    *r = s_.current;
    return grpc::Status::OK;
  }
  grpc::Status GetSession(grpc::ServerContext* c, const v1::GetSessionRequest* q,
                          v1::SessionInfo* r) override {
    if (auto st = s_.enter(c, "GetSession"); !st.ok()) return st;
    std::lock_guard l(s_.mutex);
    if (!q->name().empty() && q->name() != s_.current.name())
      return {grpc::StatusCode::NOT_FOUND, "no session '" + q->name() + "'"};
    if (s_.current.state() == v1::SESSION_STATE_RUNNING && polls_-- <= 0 && s_.finish) {
      s_.current = s_.finish(s_.last_start);
      s_.current.set_name(s_.last_start.name());
    }
    *r = s_.current;
    return grpc::Status::OK;
  }
  grpc::Status StopSession(grpc::ServerContext* c, const v1::StopSessionRequest*,
                           v1::SessionInfo* r) override {
    if (auto st = s_.enter(c, "StopSession"); !st.ok()) return st;
    std::lock_guard l(s_.mutex);
    s_.current.set_state(v1::SESSION_STATE_FINISHED);
    *r = s_.current;
    return grpc::Status::OK;
  }
  grpc::Status SetCameraSettings(grpc::ServerContext* c, const v1::SetCameraSettingsRequest*,
                                 v1::SetCameraSettingsReply* r) override {
    if (auto st = s_.enter(c, "SetCameraSettings"); !st.ok()) return st;
    std::lock_guard l(s_.mutex);
    *r = s_.settings;
    return grpc::Status::OK;
  }

 private:
  FakeState& s_;
  int polls_ = 0;
};

class FakeMonitor final : public v1::Monitor::Service {
 public:
  explicit FakeMonitor(FakeState& s) : s_(s) {}
  grpc::Status GetStatus(grpc::ServerContext* c, const v1::GetStatusRequest*,
                         v1::Status* r) override {
    if (auto st = s_.enter(c, "GetStatus"); !st.ok()) return st;
    std::lock_guard l(s_.mutex);
    fill(r);
    return grpc::Status::OK;
  }
  grpc::Status WatchStatus(grpc::ServerContext* c, const v1::WatchStatusRequest*,
                           grpc::ServerWriter<v1::Status>* w) override {
    if (auto st = s_.enter(c, "WatchStatus"); !st.ok()) return st;
    while (!c->IsCancelled()) {
      v1::Status s;
      {
        std::lock_guard l(s_.mutex);
        fill(&s);
      }
      if (!w->Write(s)) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    return grpc::Status::OK;
  }

 private:
  void fill(v1::Status* r) {
    r->set_daemon_version("fake");
    r->set_session_running(s_.current.state() == v1::SESSION_STATE_RUNNING);
    if (!s_.current.name().empty()) *r->mutable_session() = s_.current;
    for (int i = 0; i < 3; ++i) {
      auto* cam = r->add_cameras();
      cam->set_name("cam_0" + std::to_string(i));
      cam->set_state(v1::CAMERA_STATE_STREAMING);
      cam->set_fps(30);
    }
  }
  FakeState& s_;
};

class FakeDaemon {
 public:
  FakeDaemon()
      : socket_(fs::temp_directory_path() / ("ctl_test_" + std::to_string(::getpid()) + ".sock")),
        control_(state),
        monitor_(state) {
    fs::remove(socket_);
    grpc::ServerBuilder b;
    b.AddListeningPort("unix:" + socket_.string(), grpc::InsecureServerCredentials());
    b.RegisterService(&control_);
    b.RegisterService(&monitor_);
    server_ = b.BuildAndStart();
  }
  ~FakeDaemon() {
    server_->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(1));
    fs::remove(socket_);
  }
  std::string target() const { return "unix:" + socket_.string(); }
  FakeState state;

 private:
  fs::path socket_;
  FakeControl control_;
  FakeMonitor monitor_;
  std::unique_ptr<grpc::Server> server_;
};

TEST(Target, Ipv6AddressesReachAServerInGrpcSpelling) {
  FakeState state;
  FakeMonitor monitor(state);
  grpc::ServerBuilder b;
  int port = 0;
  b.AddListeningPort("[::1]:0", grpc::InsecureServerCredentials(), &port);
  b.RegisterService(&monitor);
  auto server = b.BuildAndStart();
  if (!server || port == 0) GTEST_SKIP() << "no IPv6 loopback here";
  const Target t = parseTarget("[::1]:" + std::to_string(port));
  auto stub = v1::Monitor::NewStub(
      grpc::CreateChannel(t.grpcAddress(), grpc::InsecureChannelCredentials()));
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
  v1::Status st;
  EXPECT_TRUE(stub->GetStatus(&ctx, v1::GetStatusRequest{}, &st).ok());
  EXPECT_EQ(st.daemon_version(), "fake");
  server->Shutdown();
}

struct CtlRun {
  int code = -1;
  std::string out, err;
};

CtlRun ctl(std::vector<std::string> args) {
  std::vector<const char*> argv = {"handscanctl"};
  for (const auto& a : args)
    argv.push_back(a.c_str());
  std::ostringstream out, err;
  Io io{out, err};
  CtlRun r;
  r.code = runCommandLine(static_cast<int>(argv.size()), argv.data(), io);
  r.out = out.str();
  r.err = err.str();
  return r;
}

// Exactly one JSON document on one line.
void expectOneJsonDocument(const std::string& out) {
  ASSERT_FALSE(out.empty());
  EXPECT_EQ(out.find('\n'), out.size() - 1) << out;
  EXPECT_TRUE(nlohmann::json::accept(out)) << out;
}

class AgainstFake : public ::testing::Test {
 protected:
  FakeDaemon daemon;
};

TEST_F(AgainstFake, StatusJsonIsOneDocumentWithProtoFieldNamesAndDefaults) {
  const CtlRun r = ctl({"status", "--json", "--target", daemon.target()});
  EXPECT_EQ(r.code, 0) << r.err;
  expectOneJsonDocument(r.out);
  EXPECT_TRUE(r.err.empty()) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["daemon_version"], "fake");
  EXPECT_TRUE(j.contains("session_running")) << "defaults printed";
  EXPECT_TRUE(j.contains("assembler_pending")) << "proto field names";
  // Before the command, as well.
  EXPECT_EQ(ctl({"--json", "--target", daemon.target(), "status"}).out, r.out);
}

TEST_F(AgainstFake, EveryCallCarriesTheOperatorAndTheBearerToken) {
  const fs::path token = fs::temp_directory_path() / ("ctl_test_token_" + std::to_string(getpid()));
  std::ofstream(token) << "  s3cr3t-token \r\nsecond line ignored\n";
  const CtlRun r = ctl({"control", "take", "--target", daemon.target(), "--operator", "bob@bench",
                        "--token-file", token.string()});
  fs::remove(token);
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(r.out, "control: alice@rig since -\n");
  std::lock_guard l(daemon.state.mutex);
  EXPECT_EQ(daemon.state.authorization, "Bearer s3cr3t-token");
  EXPECT_EQ(daemon.state.operator_name, "bob@bench");
}

TEST_F(AgainstFake, RpcErrorsMapToExitCodesWithTheCodeNameOnStderr) {
  {
    std::lock_guard l(daemon.state.mutex);
    daemon.state.fail["TakeControl"] = {grpc::StatusCode::FAILED_PRECONDITION,
                                        "control is held by alice@rig"};
    daemon.state.fail["GetStatus"] = {grpc::StatusCode::UNAUTHENTICATED, "no token"};
    daemon.state.fail["StartSession"] = {grpc::StatusCode::INVALID_ARGUMENT,
                                         "name: letters, digits (got 'a b')"};
  }
  CtlRun r = ctl({"control", "take", "--json", "--target", daemon.target()});
  EXPECT_EQ(r.code, 1);
  EXPECT_TRUE(r.out.empty()) << "stdout holds results only";
  EXPECT_EQ(r.err,
            "handscanctl: control take: FAILED_PRECONDITION: control is held by alice@rig\n");
  r = ctl({"status", "--target", daemon.target()});
  EXPECT_EQ(r.code, 1);
  EXPECT_THAT(r.err, HasSubstr("handscanctl: status: UNAUTHENTICATED: no token\n"));
  EXPECT_THAT(r.err, HasSubstr("--token-file"));
  r = ctl({"session", "start", "--name", "a.b", "--rate", "30", "--target", daemon.target()});
  EXPECT_EQ(r.code, 2);
  EXPECT_THAT(r.err, HasSubstr("session start: INVALID_ARGUMENT: name:"));
}

TEST_F(AgainstFake, NoDaemonIsUnavailableWithAHintNamingTheTarget) {
  const CtlRun r = ctl({"status", "--target", "unix:/nonexistent/handscand.sock"});
  EXPECT_EQ(r.code, 1);
  EXPECT_THAT(r.err, HasSubstr("handscanctl: status: UNAVAILABLE: "));
  EXPECT_THAT(r.err, HasSubstr("is handscand running and listening on "
                               "unix:/nonexistent/handscand.sock?"));
}

TEST_F(AgainstFake, BadUsageExitsWithTwoAndSendsNothing) {
  const std::string t = daemon.target();
  const std::vector<std::vector<std::string>> bad = {
      {"session", "start", "--name", "x", "--target", t},  // neither --rate nor --manual
      {"session", "start", "--name", "x", "--rate", "0", "--target", t},
      {"session", "start", "--name", "x", "--rate", "30", "--manual", "--target", t},
      {"session", "start", "--name", "x", "--rate", "30", "--frames", "5", "--duration", "2",
       "--target", t},
      {"session", "start", "--name", "x", "--rate", "30", "--projector", "every:x", "--target", t},
      {"settings", "set", "--target", t},  // nothing to set
      {"settings", "set", "--exposure", "-5", "--target", t},
      {"ratetest", "--from", "40", "--to", "10", "--step", "10", "--hold", "1", "--target", t},
      {"results", "watch", "--components", "faces", "--target", t},
      {"status", "--target", "localhost:50051"},           // TCP without --ca
      {"status", "--target", t, "--ca", "/etc/hostname"},  // TLS files for a Unix socket
      {"status", "--target", t, "--token-file", "/nonexistent/token"},
      {"status", "--target", t, "--timeout", "0"},
      // The daemon's own limits, refused before a call is made.
      {"trigger", "--count", "101", "--target", t},
      {"preview", "cam_00", "--out", "/tmp/p.jpg", "--max-width", "15", "--target", t},
      {"preview", "cam_00", "--out", "/tmp/p.jpg", "--max-width", "16385", "--target", t},
      {"no-such-command"},
  };
  for (const auto& args : bad) {
    const CtlRun r = ctl(args);
    EXPECT_EQ(r.code, 2) << args[0] << " " << args[1] << ": " << r.err;
    EXPECT_FALSE(r.err.empty());
  }
  std::lock_guard l(daemon.state.mutex);
  EXPECT_TRUE(daemon.state.calls.empty()) << daemon.state.calls.front();
}

TEST_F(AgainstFake, SettingsExitOneWhenAnyCameraFailed) {
  {
    std::lock_guard l(daemon.state.mutex);
    auto* a = daemon.state.settings.add_results();
    a->set_camera("cam_00");
    a->set_ok(true);
    a->set_exposure_us(3000);
    auto* b = daemon.state.settings.add_results();
    b->set_camera("cam_01");
    b->set_error("camera lost");
  }
  const CtlRun r = ctl({"settings", "set", "--exposure", "3000", "--target", daemon.target()});
  EXPECT_EQ(r.code, 1);
  EXPECT_THAT(r.out, HasSubstr("cam_00  ok"));
  EXPECT_THAT(r.out, HasSubstr("cam_01  FAILED: camera lost"));
}

TEST_F(AgainstFake, SessionStartWaitFailsWhenTheSessionFailed) {
  {
    std::lock_guard l(daemon.state.mutex);
    daemon.state.finish = [](const v1::StartSessionRequest&) {
      v1::SessionInfo s;
      s.set_state(v1::SESSION_STATE_FAILED);
      s.set_error("cam_03: lost");
      return s;
    };
  }
  const CtlRun r =
      ctl({"session", "start", "--name", "s1", "--rate", "30", "--frames", "10", "--meta", "k=v",
           "--subject", "P07", "--wait", "--json", "--target", daemon.target()});
  EXPECT_EQ(r.code, 1);
  expectOneJsonDocument(r.out);
  EXPECT_EQ(nlohmann::json::parse(r.out)["state"], "SESSION_STATE_FAILED");
  EXPECT_THAT(r.err, HasSubstr("session s1 failed: cam_03: lost"));
  std::lock_guard l(daemon.state.mutex);
  EXPECT_EQ(daemon.state.last_start.frames(), 10u);
  EXPECT_EQ(daemon.state.last_start.metadata().at("subject"), "P07");
  EXPECT_EQ(daemon.state.last_start.metadata().at("k"), "v");
}

TEST_F(AgainstFake, MonitorJsonIsOneObjectPerUpdate) {
  const CtlRun r =
      ctl({"monitor", "--json", "--count", "3", "--rate", "50", "--target", daemon.target()});
  EXPECT_EQ(r.code, 0) << r.err;
  std::istringstream lines(r.out);
  int n = 0;
  for (std::string l; std::getline(lines, l); ++n)
    EXPECT_TRUE(nlohmann::json::parse(l).is_object()) << l;
  EXPECT_EQ(n, 3);
}

TEST_F(AgainstFake, RatetestStopsAtTheFirstStepWithDropsAndPrintsOneDocument) {
  {
    std::lock_guard l(daemon.state.mutex);
    // Up to 20 Hz every trigger makes a complete set; above, one set in 50 is partial.
    daemon.state.finish = [](const v1::StartSessionRequest& q) {
      const uint64_t n = static_cast<uint64_t>(q.rate_hz() * q.duration_s());
      const uint64_t partial = q.rate_hz() > 20 ? n / 50 : 0;
      return session("", n, n - partial, partial, 0);
    };
  }
  const CtlRun r =
      ctl({"ratetest", "--from", "10", "--to", "50", "--step", "10", "--hold", "5", "--settle", "0",
           "--stages", "markers", "--json", "--target", daemon.target()});
  EXPECT_EQ(r.code, 0) << r.err;
  expectOneJsonDocument(r.out);
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_DOUBLE_EQ(j["highest_zero_drop_hz"].get<double>(), 20);
  ASSERT_EQ(j["steps"].size(), 3u) << "10, 20, then 30 with drops; 40 and 50 not run";
  EXPECT_FALSE(j["steps"][2]["zero_drop"].get<bool>());
  std::lock_guard l(daemon.state.mutex);
  EXPECT_TRUE(daemon.state.last_start.transient());
  EXPECT_DOUBLE_EQ(daemon.state.last_start.duration_s(), 5);
  EXPECT_EQ(daemon.state.last_start.stages(0), "markers");
  EXPECT_THAT(daemon.state.last_start.name(), ::testing::MatchesRegex("ratetest-[0-9]+-30"));
}

TEST_F(AgainstFake, RatetestWithNoZeroDropRateFails) {
  {
    std::lock_guard l(daemon.state.mutex);
    daemon.state.finish = [](const v1::StartSessionRequest&) { return session("", 10, 9, 1, 0); };
  }
  const CtlRun r = ctl({"ratetest", "--from", "10", "--to", "20", "--step", "10", "--hold", "1",
                        "--settle", "0", "--target", daemon.target()});
  EXPECT_EQ(r.code, 1);
  EXPECT_THAT(r.out, HasSubstr("DROPS"));
  EXPECT_THAT(r.out, HasSubstr("ratetest: highest zero-drop rate: 0.0 Hz"));
}

// ---- rendering ----

TEST(Render, TablesAlignNumbersRight) {
  Table t({"camera", "fps"});
  t.add({"cam_00", "29.9"});
  t.add({"cam_100", "5.0"});
  EXPECT_EQ(t.render(), "camera    fps\ncam_00   29.9\ncam_100   5.0\n");
}

TEST(Render, AResultLineSaysWhatTheSetGave) {
  v1::FrameSetResult r;
  r.set_seq(42);
  r.set_outcome(v1::OUTCOME_COMPLETE);
  r.set_processed(true);
  r.add_markers()->set_segment("W");
  r.add_markers();
  r.add_segments()->set_valid(true);
  r.mutable_oneshot()->set_decoded_px(1234);
  r.set_latency_ms(45.25);
  r.set_dropped(3);
  const std::string l = resultLine(r, {});
  EXPECT_THAT(l, HasSubstr("seq       42  complete  processed"));
  EXPECT_THAT(l, HasSubstr("markers   1/2   labelled"));
  EXPECT_THAT(l, HasSubstr("segments  1/1  valid"));
  EXPECT_THAT(l, HasSubstr("oneshot      1234 px"));
  EXPECT_THAT(l, HasSubstr("latency   45.2 ms"));
  EXPECT_THAT(l, HasSubstr("dropped 3"));
  r.set_dropped(0);
  EXPECT_THAT(resultLine(r, {v1::COMPONENT_MARKERS}), Not(HasSubstr("segments")));
  EXPECT_THAT(resultLine(r, {}), Not(HasSubstr("dropped")));
}

}  // namespace
}  // namespace handscan::ctl
