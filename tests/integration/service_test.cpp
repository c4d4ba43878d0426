// The gRPC service end to end: a real server (RigController + GrpcServer) on a Unix socket and
// on TLS loopback, driven through the generated stubs; the real handscand process for systemd's
// notifications and SIGTERM.
#include <fcntl.h>
#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "daemon/service/grpc_service.h"
#include "daemon/service/rig_controller.h"
#include "daemon/service/tokens.h"
#include "handscan/v1/control.grpc.pb.h"
#include "handscan/v1/monitor.grpc.pb.h"
#include "handscan/v1/results.grpc.pb.h"
#include "simulator/clip.h"
#include "tests/support/shared_inputs.h"
#include "tests/support/sim_session.h"
#include "tests/support/small_clip.h"
#include "tests/support/temp_dir.h"

namespace handscan {
namespace {
namespace fs = std::filesystem;
using namespace std::chrono_literals;

std::string slurp(const fs::path& p) {
  std::ifstream f(p);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

// A client of one server: stubs, and who it says it is.
struct Client {
  std::shared_ptr<grpc::Channel> channel;
  std::unique_ptr<v1::Control::Stub> control;
  std::unique_ptr<v1::Monitor::Stub> monitor;
  std::unique_ptr<v1::Results::Stub> results;
  std::string operator_name = "alice";
  std::string token;

  explicit Client(std::shared_ptr<grpc::Channel> ch)
      : channel(ch),
        control(v1::Control::NewStub(ch)),
        monitor(v1::Monitor::NewStub(ch)),
        results(v1::Results::NewStub(ch)) {}
  void prepare(grpc::ClientContext* ctx, std::chrono::seconds deadline = 30s) const {
    ctx->set_deadline(std::chrono::system_clock::now() + deadline);
    ctx->AddMetadata("handscan-operator", operator_name);
    if (!token.empty()) ctx->AddMetadata("authorization", "Bearer " + token);
  }
  template <typename Req, typename Resp, typename Stub>
  grpc::Status call(Stub* stub,
                    grpc::Status (Stub::*method)(grpc::ClientContext*, const Req&, Resp*),
                    const Req& req, Resp* resp = nullptr) const {
    grpc::ClientContext ctx;
    prepare(&ctx);
    Resp local;
    return (stub->*method)(&ctx, req, resp ? resp : &local);
  }
  grpc::Status start(const v1::StartSessionRequest& q, v1::SessionInfo* out = nullptr) const {
    return call(control.get(), &v1::Control::Stub::StartSession, q, out);
  }
  grpc::Status stop(v1::SessionInfo* out = nullptr) const {
    return call(control.get(), &v1::Control::Stub::StopSession, v1::StopSessionRequest{}, out);
  }
  v1::Status status() const {
    v1::Status s;
    EXPECT_TRUE(
        call(monitor.get(), &v1::Monitor::Stub::GetStatus, v1::GetStatusRequest{}, &s).ok());
    return s;
  }
  v1::SessionInfo session(const std::string& name = "") const {
    v1::GetSessionRequest q;
    q.set_name(name);
    v1::SessionInfo i;
    EXPECT_TRUE(call(control.get(), &v1::Control::Stub::GetSession, q, &i).ok());
    return i;
  }
  // Polls until the session is no longer running.
  v1::SessionInfo waitEnded(const std::string& name, std::chrono::seconds limit = 60s) const {
    const auto until = std::chrono::steady_clock::now() + limit;
    v1::SessionInfo i;
    do {
      i = session(name);
      if (i.state() != v1::SESSION_STATE_RUNNING && i.state() != v1::SESSION_STATE_STOPPING) break;
      std::this_thread::sleep_for(50ms);
    } while (std::chrono::steady_clock::now() < until);
    return i;
  }
};

v1::StartSessionRequest timed(const std::string& name, double hz, uint64_t frames) {
  v1::StartSessionRequest q;
  q.set_name(name);
  q.set_rate_hz(hz);
  q.set_frames(frames);
  q.add_stages("frame-stats");
  return q;
}

// One 2-pose 640×480 clip for the suite (made once per ctest run: ServiceTest.Inputs), and a
// server per test.
class ServiceTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = testing::emptyPidDir("handscan_service_test");
    clip_ = testing::sharedSmallClip(inputs_, 2, 640, 480);
  }
  static void TearDownTestSuite() { fs::remove_all(dir_); }

  void SetUp() override {
    test_dir_ = dir_ / ::testing::UnitTest::GetInstance()->current_test_info()->name();
    fs::create_directories(test_dir_);
    cfg_ = testing::simClipConfig(clip_, test_dir_ / "data", 2);
    cfg_.sim_link = SimLink::kNone;
    cfg_.stages = {"frame-stats"};
    cfg_.service.listen = "unix:" + (test_dir_ / "hs.sock").string();
    cfg_.service.socket_group = "";
  }
  void TearDown() override {
    server_.reset();
    rig_.reset();
    fs::remove_all(test_dir_);
  }
  void serve() {
    rig_ = std::make_unique<service::RigController>(cfg_, buildRig(cfg_));
    server_ = std::make_unique<service::GrpcServer>(*rig_, cfg_.service);
  }
  Client unixClient() const {
    return Client(grpc::CreateChannel(cfg_.service.listen, grpc::InsecureChannelCredentials()));
  }
  // A real handscand on deploy/sim-rig.yaml serving the suite's clip at `listen`, its output to
  // /dev/null; `in_child` runs in the forked process before the exec (its environment).
  pid_t spawnDaemon(const std::string& listen, const std::function<void()>& in_child = {}) const {
    const std::string config = std::string(HANDSCAN_SOURCE_DIR) + "/deploy/sim-rig.yaml";
    const pid_t pid = ::fork();
    if (pid == 0) {
      if (in_child) in_child();
      const int devnull = ::open("/dev/null", O_WRONLY);
      ::dup2(devnull, 1);
      ::dup2(devnull, 2);
      const std::string clip = clip_.string(), data = (test_dir_ / "data").string();
      ::execl(HANDSCAND_PATH, HANDSCAND_PATH, "--config", config.c_str(), "--clip", clip.c_str(),
              "--listen", listen.c_str(), "--data", data.c_str(), static_cast<char*>(nullptr));
      ::_exit(127);
    }
    return pid;
  }
  // CA, server certificate, tokens (op, op2: operator; wall: viewer), a client certificate.
  bool makeCredentials() {
    const fs::path out = test_dir_ / "creds";
    const std::string cmd = std::string(HANDSCAN_SOURCE_DIR) +
                            "/deploy/make-credentials.sh --out " + out.string() +
                            " --token op:operator --token op2:operator --token wall:viewer "
                            "--client lab-pc >/dev/null 2>&1";
    if (std::system(cmd.c_str()) != 0) return false;
    creds_ = out;
    return true;
  }
  // The server on TCP loopback with TLS and tokens, from makeCredentials().
  void listenWithTls() {
    cfg_.service.listen = "127.0.0.1:0";
    cfg_.service.tls_cert = creds_ / "server.crt";
    cfg_.service.tls_key = creds_ / "server.key";
    cfg_.service.tokens = creds_ / "tokens";
  }
  std::string token(const std::string& name) const {
    std::string t = slurp(creds_ / "tokens.d" / (name + ".token"));
    while (!t.empty() && (t.back() == '\n' || t.back() == '\r'))
      t.pop_back();
    return t;
  }
  Client tlsClient(bool with_cert) const {
    grpc::SslCredentialsOptions o;
    o.pem_root_certs = slurp(creds_ / "ca.crt");
    if (with_cert) {
      o.pem_cert_chain = slurp(creds_ / "clients" / "lab-pc.crt");
      o.pem_private_key = slurp(creds_ / "clients" / "lab-pc.key");
    }
    return Client(grpc::CreateChannel("127.0.0.1:" + std::to_string(server_->port()),
                                      grpc::SslCredentials(o)));
  }

  static fs::path dir_, clip_;
  static testing::SharedInputs inputs_;
  fs::path test_dir_, creds_;
  DaemonConfig cfg_;
  std::unique_ptr<service::RigController> rig_;
  std::unique_ptr<service::GrpcServer> server_;
};
fs::path ServiceTest::dir_, ServiceTest::clip_;
testing::SharedInputs ServiceTest::inputs_("service_test");

// The fixture ctest runs first: the clip every other case reads is complete.
TEST_F(ServiceTest, Inputs) {
  EXPECT_TRUE(inputs_.complete());
  EXPECT_TRUE(fs::exists(clip_ / "rig.yaml"));
}

TEST_F(ServiceTest, AWholeSessionOverTheUnixSocket) {
  serve();
  const Client c = unixClient();
  v1::Rig rig;
  ASSERT_TRUE(c.call(c.control.get(), &v1::Control::Stub::GetRig, v1::GetRigRequest{}, &rig).ok());
  ASSERT_EQ(rig.cameras_size(), 39);
  EXPECT_EQ(rig.cameras(0).name(), cfg_.cameras[0].config.name);
  EXPECT_EQ(rig.calibration_file(), (clip_ / "rig.yaml").string());
  EXPECT_GT(rig.calibration_unix_ns(), 0);
  EXPECT_EQ(fs::status(test_dir_ / "hs.sock").permissions() & fs::perms::all,
            fs::perms::owner_read | fs::perms::owner_write | fs::perms::group_read |
                fs::perms::group_write)
      << "the socket is 0660";

  // The results stream is open before the session starts: it sees every set, in order.
  grpc::ClientContext wctx;
  c.prepare(&wctx, 60s);
  v1::WatchResultsRequest wq;
  wq.add_components(v1::COMPONENT_CAMERAS);
  auto reader = c.results->WatchResults(&wctx, wq);
  std::this_thread::sleep_for(200ms);

  v1::StartSessionRequest q = timed("whole", 20, 40);
  q.set_record_frames(true);
  (*q.mutable_metadata())["subject"] = "S01";
  v1::SessionInfo info;
  ASSERT_TRUE(c.start(q, &info).ok());
  EXPECT_EQ(info.state(), v1::SESSION_STATE_RUNNING);
  EXPECT_EQ(info.started_by(), "alice");
  std::vector<uint64_t> seqs;
  v1::FrameSetResult r;
  while (seqs.size() < 40 && reader->Read(&r)) {
    seqs.push_back(r.seq());
    EXPECT_EQ(r.session(), "whole");
    EXPECT_EQ(r.cameras_size(), 39);
  }
  wctx.TryCancel();
  ASSERT_EQ(seqs.size(), 40u);
  for (size_t i = 0; i < seqs.size(); ++i)
    EXPECT_EQ(seqs[i], i) << "in trigger order";

  const v1::SessionInfo done = c.waitEnded("whole");
  EXPECT_EQ(done.state(), v1::SESSION_STATE_FINISHED) << done.error();
  EXPECT_EQ(done.triggers(), 40u);
  EXPECT_EQ(done.complete(), 40u);
  EXPECT_EQ(done.recorded(), 40u);
  EXPECT_FALSE(done.incomplete());
  EXPECT_EQ(done.metadata().at("subject"), "S01");
  // The session folder says the same, and the listing finds it.
  const auto m =
      nlohmann::json::parse(slurp(test_dir_ / "data" / "sessions" / "whole" / "manifest.json"));
  EXPECT_EQ(m["state"], "finished");
  EXPECT_EQ(m["metadata"]["subject"], "S01");
  EXPECT_EQ(m["started_by"], "alice");
  v1::ListSessionsReply list;
  ASSERT_TRUE(
      c.call(c.control.get(), &v1::Control::Stub::ListSessions, v1::ListSessionsRequest{}, &list)
          .ok());
  ASSERT_EQ(list.sessions_size(), 1);
  EXPECT_EQ(list.sessions(0).recorded(), 40u);
  EXPECT_EQ(c.status().control_holder(), "") << "an implicit hold ends with its session";
}

TEST_F(ServiceTest, ManualTriggersRateChangesPreviewsAndSettings) {
  serve();
  const Client c = unixClient();
  v1::StartSessionRequest q;
  q.set_name("manual");
  q.set_manual_triggers(true);
  q.set_transient(true);
  ASSERT_TRUE(c.start(q).ok());
  std::this_thread::sleep_for(500ms);
  EXPECT_EQ(c.status().session().triggers(), 0u) << "no triggers is a normal state";
  v1::TriggerRequest t;
  t.set_count(3);
  v1::TriggerReply tr;
  ASSERT_TRUE(c.call(c.control.get(), &v1::Control::Stub::Trigger, t, &tr).ok());
  EXPECT_EQ(tr.triggers(), 3u) << "the reply counts this call's pulses";
  std::this_thread::sleep_for(500ms);
  EXPECT_EQ(c.status().session().complete(), 3u);
  t.set_count(1);
  ASSERT_TRUE(c.call(c.control.get(), &v1::Control::Stub::Trigger, t, &tr).ok());
  EXPECT_EQ(tr.triggers(), 4u);
  std::this_thread::sleep_for(300ms);

  v1::GetPreviewRequest pq;
  pq.set_camera(cfg_.cameras[2].config.name);
  pq.set_max_width(320);
  v1::Preview p;
  ASSERT_TRUE(c.call(c.results.get(), &v1::Results::Stub::GetPreview, pq, &p).ok());
  EXPECT_EQ(p.width(), 320);
  EXPECT_EQ(p.height(), 240);
  ASSERT_GT(p.jpeg().size(), 100u);
  EXPECT_EQ(static_cast<unsigned char>(p.jpeg()[0]), 0xFF);
  EXPECT_EQ(static_cast<unsigned char>(p.jpeg()[1]), 0xD8) << "a JPEG";

  // A rate from now on, then none: the pulses follow.
  v1::SetTriggerRateRequest rq;
  rq.set_rate_hz(20);
  ASSERT_TRUE(c.call(c.control.get(), &v1::Control::Stub::SetTriggerRate, rq).ok());
  std::this_thread::sleep_for(1s);
  const uint64_t at20 = c.status().session().triggers();
  EXPECT_GE(at20, 4u + 15u);
  EXPECT_LE(at20, 4u + 25u);
  rq.set_rate_hz(0);
  ASSERT_TRUE(c.call(c.control.get(), &v1::Control::Stub::SetTriggerRate, rq).ok());
  std::this_thread::sleep_for(200ms);
  const uint64_t stopped = c.status().session().triggers();
  std::this_thread::sleep_for(500ms);
  EXPECT_EQ(c.status().session().triggers(), stopped);

  // Settings between sessions only; one result per camera addressed.
  v1::SetCameraSettingsRequest sq;
  sq.set_exposure_us(3000);
  sq.set_role(v1::CAMERA_ROLE_SCANNER);
  EXPECT_EQ(c.call(c.control.get(), &v1::Control::Stub::SetCameraSettings, sq).error_code(),
            grpc::StatusCode::FAILED_PRECONDITION);
  ASSERT_TRUE(c.stop().ok());
  v1::SetCameraSettingsReply sr;
  ASSERT_TRUE(c.call(c.control.get(), &v1::Control::Stub::SetCameraSettings, sq, &sr).ok());
  int scanners = 0;
  for (const auto& e : cfg_.cameras)
    scanners += e.role == CameraRole::kScanner;
  ASSERT_EQ(sr.results_size(), scanners);
  for (const auto& x : sr.results()) {
    EXPECT_TRUE(x.ok()) << x.camera() << ": " << x.error();
    EXPECT_EQ(x.exposure_us(), 3000);
  }
  v1::Rig rig;
  ASSERT_TRUE(c.call(c.control.get(), &v1::Control::Stub::GetRig, v1::GetRigRequest{}, &rig).ok());
  for (const auto& cam : rig.cameras())
    EXPECT_EQ(cam.exposure_us(), cam.role() == v1::CAMERA_ROLE_SCANNER ? 3000 : 4000) << cam.name();
}

TEST_F(ServiceTest, EveryBadArgumentNamesItsFieldAndChangesNothing) {
  serve();
  const Client c = unixClient();
  auto expectInvalid = [&](const v1::StartSessionRequest& q, const std::string& field) {
    const grpc::Status s = c.start(q);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT)
        << field << ": " << s.error_message();
    EXPECT_EQ(s.error_message().rfind(field + ":", 0), 0u) << s.error_message();
  };
  expectInvalid(timed("neg", -1, 10), "rate_hz");
  expectInvalid(timed("tiny", 1e-10, 10), "rate_hz");  // a period no clock can count
  expectInvalid(timed("../up", 10, 10), "name");
  expectInvalid(timed("", 10, 10), "name");
  auto q = timed("typo", 10, 10);
  q.add_stages("marker");
  expectInvalid(q, "stages[1]");
  q = timed("both", 10, 10);
  q.set_duration_s(5);
  expectInvalid(q, "duration_s");
  q = timed("codec", 10, 10);
  q.set_codec(v1::CODEC_LZ4);
  expectInvalid(q, "codec");
  q = timed("zero", 0, 10);
  expectInvalid(q, "rate_hz");
  q = timed("nth", 10, 10);
  q.set_projector(v1::PROJECTOR_MODE_EVERY_NTH);
  expectInvalid(q, "projector_every");
  q = timed("meta", 10, 10);
  (*q.mutable_metadata())["bad key"] = "x";
  expectInvalid(q, "metadata");
  // Metadata is bounded as a whole (ListSessions carries every session's), and keeps no
  // terminal control sequences.
  std::vector<std::string> keys;
  for (char a = 'a'; a < 'a' + 13; ++a)
    for (char b = 'a'; b < 'a' + 5; ++b)
      keys.push_back(std::string(1, a) + b);
  q = timed("manykeys", 10, 10);
  // (a std::string assigned, not a literal: GCC 12's -Wrestrict misfires on the latter here)
  const std::string v = "v";
  for (int i = 0; i < 65; ++i)
    (*q.mutable_metadata())[keys[static_cast<size_t>(i)]] = v;
  expectInvalid(q, "metadata");
  q = timed("bigmeta", 10, 10);
  for (int i = 0; i < 5; ++i)
    (*q.mutable_metadata())[keys[static_cast<size_t>(i)]] = std::string(4000, 'x');
  expectInvalid(q, "metadata");
  q = timed("escape", 10, 10);
  (*q.mutable_metadata())["subject"] = "a\x1b[2Jb";
  expectInvalid(q, "metadata[subject]");
  // A long name is refused and echoed short: the reply does not carry 10,000 characters.
  {
    const grpc::Status s = c.start(timed(std::string(10000, 'n'), 10, 10));
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_LT(s.error_message().size(), 300u) << s.error_message().substr(0, 300);
    EXPECT_NE(s.error_message().find("(10000 bytes)"), std::string::npos);
  }
  EXPECT_FALSE(fs::exists(test_dir_ / "data" / "sessions")) << "no folder for a refused session";
  EXPECT_EQ(c.status().control_holder(), "") << "a refused call takes no control";

  v1::SetCameraSettingsRequest sq;
  sq.set_exposure_us(5);
  grpc::Status s = c.call(c.control.get(), &v1::Control::Stub::SetCameraSettings, sq);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("exposure_us"), std::string::npos);
  EXPECT_NE(s.error_message().find("got 5"), std::string::npos) << s.error_message();
  sq.clear_exposure_us();
  sq.add_cameras("cam_nope");
  sq.set_gain_db(1);
  s = c.call(c.control.get(), &v1::Control::Stub::SetCameraSettings, sq);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("cam_nope"), std::string::npos) << s.error_message();
  v1::GetPreviewRequest pq;
  pq.set_camera("cam_nope");
  s = c.call(c.results.get(), &v1::Results::Stub::GetPreview, pq);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  pq.set_camera("99999999999999999999");
  s = c.call(c.results.get(), &v1::Results::Stub::GetPreview, pq);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << s.error_message();
  // A width no preview can have is the caller's error, never OpenCV's assertion as INTERNAL.
  pq.set_camera(cfg_.cameras[0].config.name);
  for (int w : {1, 15, -4, 16385}) {
    pq.set_max_width(w);
    s = c.call(c.results.get(), &v1::Results::Stub::GetPreview, pq);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << w << ": " << s.error_message();
    EXPECT_EQ(s.error_message().rfind("max_width:", 0), 0u) << s.error_message();
  }
  pq.set_max_width(0);
  // A 10 kB name with control characters is echoed short and escaped: the whole of it in the
  // status would pass the client's 8 kB metadata limit, and take the connection's other calls
  // and streams down with it (found by tests/load/misbehaving_clients.py).
  {
    grpc::ClientContext wctx;
    c.prepare(&wctx, 30s);
    v1::WatchStatusRequest live;
    auto watching = c.monitor->WatchStatus(&wctx, live);
    v1::Status first;
    ASSERT_TRUE(watching->Read(&first));
    const std::string huge = "cam\x01\n" + std::string(10000, 'x');
    pq.set_camera(huge);
    s = c.call(c.results.get(), &v1::Results::Stub::GetPreview, pq);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << s.error_message().size();
    EXPECT_LT(s.error_message().size(), 400u);
    EXPECT_EQ(s.error_message().find('\n'), std::string::npos) << "a control character echoed";
    v1::SetCameraSettingsRequest bad;
    bad.add_cameras(huge);
    bad.set_gain_db(1);
    s = c.call(c.control.get(), &v1::Control::Stub::SetCameraSettings, bad);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_LT(s.error_message().size(), 400u);
    v1::GetSessionRequest long_name;
    long_name.set_name(huge);
    s = c.call(c.control.get(), &v1::Control::Stub::GetSession, long_name);
    EXPECT_NE(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED)
        << s.error_message().substr(0, 200);
    EXPECT_LT(s.error_message().size(), 400u);
    v1::Status next;
    EXPECT_TRUE(watching->Read(&next)) << "the stream on the same connection died";
    wctx.TryCancel();
    watching->Finish();
  }
  pq.set_camera("cam_nope");
  // A stream with a bad argument ends at once with the status.
  grpc::ClientContext sctx;
  c.prepare(&sctx);
  v1::WatchStatusRequest wq;
  wq.set_rate_hz(500);
  auto sr = c.monitor->WatchStatus(&sctx, wq);
  v1::Status st;
  EXPECT_FALSE(sr->Read(&st));
  s = sr->Finish();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("rate_hz"), std::string::npos);

  // Wrong state: FAILED_PRECONDITION.
  EXPECT_EQ(c.stop().error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_EQ(c.call(c.control.get(), &v1::Control::Stub::Trigger, v1::TriggerRequest{}).error_code(),
            grpc::StatusCode::FAILED_PRECONDITION);
  pq.set_camera(cfg_.cameras[0].config.name);
  EXPECT_EQ(c.call(c.results.get(), &v1::Results::Stub::GetPreview, pq).error_code(),
            grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_EQ(c.call(c.results.get(), &v1::Results::Stub::GetMesh, v1::GetMeshRequest{}).error_code(),
            grpc::StatusCode::FAILED_PRECONDITION);
  v1::GetSessionRequest gq;
  gq.set_name("never");
  EXPECT_EQ(c.call(c.control.get(), &v1::Control::Stub::GetSession, gq).error_code(),
            grpc::StatusCode::NOT_FOUND);

  ASSERT_TRUE(c.start(timed("once", 30, 0)).ok());
  EXPECT_EQ(c.start(timed("twice", 30, 10)).error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  ASSERT_TRUE(c.stop().ok());
  const grpc::Status again = c.start(timed("once", 30, 10));
  EXPECT_EQ(again.error_code(), grpc::StatusCode::ALREADY_EXISTS);
  EXPECT_NE(again.error_message().find("'once'"), std::string::npos);
  EXPECT_EQ(c.session("once").state(), v1::SESSION_STATE_FINISHED) << "the first one is untouched";
}

// A manifest on disk with fields of other types than the daemon writes (hand-edited, another
// tool's) is listed with its error; ListSessions never fails on it.
TEST_F(ServiceTest, AManifestOfTheWrongShapeIsListedWithItsErrorNotAFailedCall) {
  fs::create_directories(test_dir_ / "data" / "sessions" / "weird");
  std::ofstream(test_dir_ / "data" / "sessions" / "weird" / "manifest.json")
      << R"({"name": 5, "state": [], "spec": "fast", "trigger": {"pulses": "many"}})";
  fs::create_directories(test_dir_ / "data" / "sessions" / "list");
  std::ofstream(test_dir_ / "data" / "sessions" / "list" / "manifest.json") << "[1, 2]";
  serve();
  const Client c = unixClient();
  v1::ListSessionsReply r;
  ASSERT_TRUE(
      c.call(c.control.get(), &v1::Control::Stub::ListSessions, v1::ListSessionsRequest{}, &r)
          .ok());
  ASSERT_EQ(r.sessions_size(), 2);
  for (const auto& s : r.sessions())
    EXPECT_NE(s.error().find("manifest.json: unreadable"), std::string::npos) << s.error();
  EXPECT_EQ(c.session("weird").name(), "weird");
}

// A session of a duration keeps its duration when the rate changes: a rate is not a count.
TEST_F(ServiceTest, ADurationIsKeptWhenTheRateChanges) {
  serve();
  const Client c = unixClient();
  v1::StartSessionRequest q;
  q.set_name("lasting");
  q.set_rate_hz(10);
  q.set_duration_s(3);
  q.set_transient(true);
  q.add_stages("frame-stats");
  const auto t0 = std::chrono::steady_clock::now();
  ASSERT_TRUE(c.start(q).ok());
  std::this_thread::sleep_for(1s);
  v1::SetTriggerRateRequest rq;
  rq.set_rate_hz(30);
  ASSERT_TRUE(c.call(c.control.get(), &v1::Control::Stub::SetTriggerRate, rq).ok());
  const v1::SessionInfo done = c.waitEnded("lasting");
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_GT(s, 2.6) << "ended early: the 10 Hz count was spent at 30 Hz";
  EXPECT_LT(s, 4.5);
  // About 1 s at 10 Hz and 2 s at 30 Hz.
  EXPECT_GE(done.triggers(), 55u);
  EXPECT_LE(done.triggers(), 80u);
}

// No caller may hold every stream slot: a viewer's idle streams leave room for the operator.
TEST_F(ServiceTest, OneCallersStreamsCannotLockEveryoneElseOut) {
  cfg_.service.max_streams = 8;
  serve();
  const Client wall = unixClient();
  Client wall_client = unixClient();
  wall_client.operator_name = "wall";
  std::vector<std::unique_ptr<grpc::ClientContext>> ctxs;
  std::vector<std::unique_ptr<grpc::ClientReader<v1::Status>>> streams;
  int refused = 0;
  for (int i = 0; i < 8; ++i) {
    ctxs.push_back(std::make_unique<grpc::ClientContext>());
    wall_client.prepare(ctxs.back().get(), 30s);
    v1::WatchStatusRequest wq;
    wq.set_rate_hz(1);
    streams.push_back(wall_client.monitor->WatchStatus(ctxs.back().get(), wq));
    v1::Status st;
    if (!streams.back()->Read(&st)) {
      const grpc::Status s = streams.back()->Finish();
      EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
      EXPECT_NE(s.error_message().find("the most one caller may"), std::string::npos)
          << s.error_message();
      ++refused;
      streams.pop_back();
      ctxs.pop_back();
    }
  }
  EXPECT_EQ(refused, 4) << "half of 8 for one caller";
  // Another operator still gets a stream.
  grpc::ClientContext mine;
  wall.prepare(&mine, 10s);
  v1::WatchStatusRequest wq;
  wq.set_rate_hz(1);
  auto r = wall.monitor->WatchStatus(&mine, wq);
  v1::Status st;
  EXPECT_TRUE(r->Read(&st)) << "the operator's monitor was locked out";
  mine.TryCancel();
  r->Finish();
  for (auto& ctx : ctxs)
    ctx->TryCancel();
  for (auto& sr : streams)
    sr->Finish();
}

TEST_F(ServiceTest, ControlIsHeldByOneOperatorAtATime) {
  serve();
  Client alice = unixClient(), bob = unixClient();
  bob.operator_name = "bob";
  ASSERT_TRUE(alice.start(timed("alices", 30, 0)).ok());
  EXPECT_EQ(alice.status().control_holder(), "alice");
  grpc::Status s = bob.stop();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_NE(s.error_message().find("held by alice"), std::string::npos) << s.error_message();
  EXPECT_EQ(
      bob.call(bob.control.get(), &v1::Control::Stub::Trigger, v1::TriggerRequest{}).error_code(),
      grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_EQ(bob.status().session().state(), v1::SESSION_STATE_RUNNING) << "bob changed nothing";
  // Bob may watch.
  EXPECT_TRUE(bob.session("alices").name() == "alices");
  ASSERT_TRUE(alice.stop().ok());

  // An explicit hold outlives sessions, until released or taken with force.
  v1::TakeControlRequest take;
  ASSERT_TRUE(bob.call(bob.control.get(), &v1::Control::Stub::TakeControl, take).ok());
  s = alice.start(timed("alice2", 30, 10));
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_NE(s.error_message().find("held by bob"), std::string::npos);
  EXPECT_EQ(alice.call(alice.control.get(), &v1::Control::Stub::TakeControl, take).error_code(),
            grpc::StatusCode::FAILED_PRECONDITION);
  ASSERT_TRUE(bob.start(timed("bobs", 30, 5)).ok());
  bob.waitEnded("bobs");
  EXPECT_EQ(bob.status().control_holder(), "bob") << "still bob's after his session";
  take.set_force(true);
  ASSERT_TRUE(alice.call(alice.control.get(), &v1::Control::Stub::TakeControl, take).ok());
  EXPECT_EQ(bob.start(timed("bobs2", 30, 5)).error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  ASSERT_TRUE(alice
                  .call(alice.control.get(), &v1::Control::Stub::ReleaseControl,
                        v1::ReleaseControlRequest{})
                  .ok());
  EXPECT_EQ(alice.status().control_holder(), "");
  EXPECT_TRUE(bob.start(timed("bobs2", 30, 5)).ok());
}

TEST_F(ServiceTest, TlsLoopbackWithTokensAndRoles) {
  if (!makeCredentials()) GTEST_SKIP() << "deploy/make-credentials.sh failed (openssl?)";
  cfg_.service.listen = "127.0.0.1:0";
  // TCP without TLS or without tokens is refused at start.
  rig_ = std::make_unique<service::RigController>(cfg_, buildRig(cfg_));
  EXPECT_THROW(service::GrpcServer(*rig_, cfg_.service), ConfigError);
  cfg_.service.tls_cert = creds_ / "server.crt";
  cfg_.service.tls_key = creds_ / "server.key";
  EXPECT_THROW(service::GrpcServer(*rig_, cfg_.service), ConfigError);
  cfg_.service.tokens = creds_ / "tokens";
  server_ = std::make_unique<service::GrpcServer>(*rig_, cfg_.service);
  ASSERT_GT(server_->port(), 0);

  Client c = tlsClient(false);
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + 10s);
  v1::Status st;
  grpc::Status s = c.monitor->GetStatus(&ctx, v1::GetStatusRequest{}, &st);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAUTHENTICATED) << s.error_message();
  c.token = std::string(64, 'a');
  EXPECT_EQ(
      c.call(c.monitor.get(), &v1::Monitor::Stub::GetStatus, v1::GetStatusRequest{}).error_code(),
      grpc::StatusCode::UNAUTHENTICATED);

  c.token = token("wall");
  EXPECT_TRUE(c.call(c.monitor.get(), &v1::Monitor::Stub::GetStatus, v1::GetStatusRequest{}).ok());
  s = c.start(timed("viewer", 30, 5));
  EXPECT_EQ(s.error_code(), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_NE(s.error_message().find("wall is a viewer"), std::string::npos) << s.error_message();
  EXPECT_EQ(c.call(c.control.get(), &v1::Control::Stub::GetRig, v1::GetRigRequest{}).error_code(),
            grpc::StatusCode::PERMISSION_DENIED);

  // With tokens, the token names the operator, whatever the client says.
  c.token = token("op");
  c.operator_name = "mallory";
  v1::SessionInfo info;
  ASSERT_TRUE(c.start(timed("tls", 30, 15), &info).ok());
  EXPECT_EQ(info.started_by(), "op");
  Client other = tlsClient(false);
  other.token = token("op2");
  EXPECT_EQ(other.stop().error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  const v1::SessionInfo done = c.waitEnded("tls");
  EXPECT_EQ(done.complete(), 15u);

  // A client that does not speak TLS gets nowhere.
  Client plain(grpc::CreateChannel("127.0.0.1:" + std::to_string(server_->port()),
                                   grpc::InsecureChannelCredentials()));
  grpc::ClientContext pctx;
  pctx.set_deadline(std::chrono::system_clock::now() + 3s);
  EXPECT_FALSE(plain.monitor->GetStatus(&pctx, v1::GetStatusRequest{}, &st).ok());
}

// A leaked token must be revocable without a restart: the file is read again on reload (SIGHUP,
// or handscand's watch of the file), and a bad file keeps the tokens in force.
TEST_F(ServiceTest, ARenewedTokenCountsAtOnceAndARevokedOneNoLongerWorks) {
  if (!makeCredentials()) GTEST_SKIP() << "deploy/make-credentials.sh failed (openssl?)";
  listenWithTls();
  serve();
  auto status = [&](const std::string& t) {
    Client c = tlsClient(false);
    c.token = t;
    return c.call(c.monitor.get(), &v1::Monitor::Stub::GetStatus, v1::GetStatusRequest{})
        .error_code();
  };
  const std::string old = token("wall"), renewed(64, 'b');
  EXPECT_EQ(status(old), grpc::StatusCode::OK);
  // wall's token renewed: the file now holds only the new one's hash.
  const std::string ops = slurp(creds_ / "tokens");
  std::string kept;
  std::istringstream lines(ops);
  for (std::string l; std::getline(lines, l);)
    if (l.rfind("wall ", 0) != 0) kept += l + "\n";
  std::ofstream(creds_ / "tokens") << kept << "wall viewer " << service::sha256Hex(renewed) << "\n";
  EXPECT_EQ(status(renewed), grpc::StatusCode::UNAUTHENTICATED) << "not reloaded yet";
  {
    const std::string said = server_->reloadTokens();
    EXPECT_NE(said.find("reloaded"), std::string::npos) << said;
  }
  EXPECT_EQ(status(old), grpc::StatusCode::UNAUTHENTICATED) << "the old token is revoked";
  EXPECT_EQ(status(renewed), grpc::StatusCode::OK);
  EXPECT_EQ(status(token("op")), grpc::StatusCode::OK);
  // A file others may write is refused, and the tokens in force stay.
  fs::permissions(creds_ / "tokens", fs::perms::others_write, fs::perm_options::add);
  try {
    server_->reloadTokens();
    ADD_FAILURE() << "a world-writable tokens file was accepted";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("lets others write it"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("the previous tokens stay"), std::string::npos)
        << e.what();
  }
  EXPECT_EQ(status(renewed), grpc::StatusCode::OK);
  fs::permissions(creds_ / "tokens", fs::perms::others_write, fs::perm_options::remove);
  // An empty file is legal (everyone locked out) and said so.
  std::ofstream(creds_ / "tokens", std::ios::trunc) << "# nobody\n";
  {
    const std::string said = server_->reloadTokens();
    EXPECT_NE(said.find("every call will be refused"), std::string::npos) << said;
  }
  EXPECT_EQ(status(renewed), grpc::StatusCode::UNAUTHENTICATED);
}

TEST_F(ServiceTest, ClientCertificatesWhenTheConfigAsksForThem) {
  if (!makeCredentials()) GTEST_SKIP() << "deploy/make-credentials.sh failed (openssl?)";
  listenWithTls();
  cfg_.service.tls_client_ca = creds_ / "ca.crt";
  serve();
  Client without = tlsClient(false);
  without.token = token("wall");
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + 3s);
  ctx.AddMetadata("authorization", "Bearer " + without.token);
  v1::Status st;
  EXPECT_FALSE(without.monitor->GetStatus(&ctx, v1::GetStatusRequest{}, &st).ok());
  Client with = tlsClient(true);
  with.token = token("wall");
  EXPECT_TRUE(
      with.call(with.monitor.get(), &v1::Monitor::Stub::GetStatus, v1::GetStatusRequest{}).ok());
  // A token bound to a client certificate works only with that certificate: copied to a PC
  // with another lab certificate, it is refused.
  const std::string bound(64, 'c'), elsewhere(64, 'd');
  std::ofstream(creds_ / "tokens", std::ios::app)
      << "bench viewer " << service::sha256Hex(bound) << " client=lab-pc\n"
      << "desk viewer " << service::sha256Hex(elsewhere) << " client=other-pc\n";
  server_->reloadTokens();
  with.token = bound;
  EXPECT_TRUE(
      with.call(with.monitor.get(), &v1::Monitor::Stub::GetStatus, v1::GetStatusRequest{}).ok());
  with.token = elsewhere;
  const grpc::Status s =
      with.call(with.monitor.get(), &v1::Monitor::Stub::GetStatus, v1::GetStatusRequest{});
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_NE(s.error_message().find("bound to the client certificate 'other-pc' (got 'lab-pc')"),
            std::string::npos)
      << s.error_message();
}

TEST_F(ServiceTest, HealthAndReflectionAnswer) {
  serve();
  auto ch = grpc::CreateChannel(cfg_.service.listen, grpc::InsecureChannelCredentials());
  // grpc.health.v1.Health/Check with an empty request: status SERVING (field 1 = 1).
  grpc::GenericStub g(ch);
  grpc::CompletionQueue cq;
  auto wait = [&](void* tag) {
    void* got = nullptr;
    bool ok = false;
    EXPECT_TRUE(cq.Next(&got, &ok));
    EXPECT_EQ(got, tag);
    return ok;
  };
  {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + 10s);
    grpc::Slice empty("", 0);
    const grpc::ByteBuffer request(&empty, 1);  // HealthCheckRequest{}: no bytes
    auto call = g.PrepareUnaryCall(&ctx, "/grpc.health.v1.Health/Check", request, &cq);
    call->StartCall();
    grpc::ByteBuffer resp;
    grpc::Status s;
    call->Finish(&resp, &s, reinterpret_cast<void*>(1));
    wait(reinterpret_cast<void*>(1));
    ASSERT_TRUE(s.ok()) << s.error_message();
    std::vector<grpc::Slice> slices;
    ASSERT_TRUE(resp.Dump(&slices).ok());
    std::string bytes;
    for (const auto& sl : slices)
      bytes.append(reinterpret_cast<const char*>(sl.begin()), sl.size());
    EXPECT_EQ(bytes, std::string("\x08\x01", 2)) << "SERVING";
  }
  {
    // grpc.reflection.v1alpha: list_services (field 7, empty string).
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + 10s);
    auto call =
        g.PrepareCall(&ctx, "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo", &cq);
    call->StartCall(reinterpret_cast<void*>(1));
    ASSERT_TRUE(wait(reinterpret_cast<void*>(1)));
    const std::string req("\x3a\x00", 2);
    grpc::Slice slice(req);
    grpc::ByteBuffer buf(&slice, 1);
    call->Write(buf, reinterpret_cast<void*>(2));
    ASSERT_TRUE(wait(reinterpret_cast<void*>(2)));
    grpc::ByteBuffer resp;
    call->Read(&resp, reinterpret_cast<void*>(3));
    ASSERT_TRUE(wait(reinterpret_cast<void*>(3)));
    std::vector<grpc::Slice> slices;
    ASSERT_TRUE(resp.Dump(&slices).ok());
    std::string bytes;
    for (const auto& sl : slices)
      bytes.append(reinterpret_cast<const char*>(sl.begin()), sl.size());
    for (const char* svc : {"handscan.v1.Control", "handscan.v1.Monitor", "handscan.v1.Results"})
      EXPECT_NE(bytes.find(svc), std::string::npos) << svc;
    ctx.TryCancel();
    grpc::Status s;
    call->Finish(&s, reinterpret_cast<void*>(4));
    wait(reinterpret_cast<void*>(4));
  }
}

TEST_F(ServiceTest, ASubscriberThatStopsReadingFor10sAt60HzCostsNoFrameSet) {
  serve();
  const Client c = unixClient();
  // A reader that does not grow its flow-control window (as a busy client's would not): the
  // transport holds some 64 kB for it (~100 sets), and the rest waits in the daemon's bounded
  // queue. Only frame-stats runs: the machine's load must not make sets partial on its own.
  grpc::ChannelArguments args;
  args.SetInt(GRPC_ARG_HTTP2_BDP_PROBE, 0);
  const Client reader_client(
      grpc::CreateCustomChannel(cfg_.service.listen, grpc::InsecureChannelCredentials(), args));
  grpc::ClientContext wctx;
  reader_client.prepare(&wctx, 120s);
  v1::WatchResultsRequest wq;
  wq.add_components(v1::COMPONENT_CAMERAS);  // some 650 bytes a set
  wq.set_queue(16);
  auto reader = reader_client.results->WatchResults(&wctx, wq);
  std::this_thread::sleep_for(200ms);
  // Frames are not recorded: 39 × 640×480 at 60 Hz is 730 MB/s, more than some of these
  // machines' disks hold, and a store that honestly drops sets on a slow disk says nothing of
  // subscribers (record_test measures the store; this test must not depend on the disk).
  v1::StartSessionRequest q = timed("slowreader", 60, 720);  // 12 s
  ASSERT_TRUE(c.start(q).ok());
  v1::FrameSetResult r;
  ASSERT_TRUE(reader->Read(&r));
  EXPECT_EQ(r.dropped(), 0u);
  std::this_thread::sleep_for(10s);  // reads nothing
  uint64_t last_seq = r.seq(), dropped = 0, got = 1, gaps = 0;
  while (reader->Read(&r)) {
    ++got;
    gaps += r.seq() - last_seq - 1;
    dropped = r.dropped();
    last_seq = r.seq();
    if (r.seq() == 719) break;
  }
  wctx.TryCancel();
  const v1::SessionInfo done = c.waitEnded("slowreader");
  EXPECT_EQ(done.triggers(), 720u);
  EXPECT_EQ(done.complete(), 720u) << "capture did not wait for the reader";
  EXPECT_EQ(last_seq, 719u);
  // What the reader missed is counted in its own stream, and in the daemon's drops.
  EXPECT_GT(dropped, 0u);
  EXPECT_EQ(got + dropped, 720u) << "every set either delivered or counted as dropped";
  EXPECT_EQ(c.status().drops().subscriber(), dropped);
  EXPECT_EQ(gaps, dropped) << "the sets missing from the stream are the ones counted";
  std::printf(
      "[          ] slow reader: %llu results delivered, %llu dropped (%llu missing from "
      "the stream), 720 sets complete\n",
      static_cast<unsigned long long>(got), static_cast<unsigned long long>(dropped),
      static_cast<unsigned long long>(gaps));
}

TEST_F(ServiceTest, CheckPassesOnTheSimRigAndFailsForACameraThatDoesNotAnswer) {
  serve();
  const Client c = unixClient();
  v1::CheckRequest q;
  q.set_rate_hz(20);
  q.set_triggers(5);
  v1::CheckReport rep;
  ASSERT_TRUE(c.call(c.control.get(), &v1::Control::Stub::Check, q, &rep).ok());
  EXPECT_TRUE(rep.ok());
  ASSERT_EQ(rep.cameras_size(), 39);
  for (const auto& cam : rep.cameras()) {
    EXPECT_EQ(cam.answered(), 5u) << cam.camera();
    EXPECT_GT(cam.latency_p50_ms(), 0) << cam.camera();
  }
  bool trigger_item = false;
  for (const auto& i : rep.items())
    trigger_item = trigger_item || i.name() == "trigger";
  EXPECT_TRUE(trigger_item);
  EXPECT_FALSE(fs::exists(test_dir_ / "data" / "sessions")) << "a check keeps nothing";

  server_.reset();
  rig_.reset();
  cfg_.cameras_from_clip = false;        // the cameras as listed here, not again from the clip
  cfg_.cameras[7].faults.lost_from = 0;  // gone for the whole session
  cfg_.cameras[7].faults.lost_until = 1 << 30;
  serve();
  ASSERT_TRUE(c.call(c.control.get(), &v1::Control::Stub::Check, q, &rep).ok());
  EXPECT_FALSE(rep.ok());
  for (const auto& cam : rep.cameras()) {
    if (cam.camera() == cfg_.cameras[7].config.name) {
      EXPECT_EQ(cam.answered(), 0u);
      EXPECT_EQ(cam.level(), v1::CHECK_LEVEL_FAIL);
    } else {
      EXPECT_EQ(cam.answered(), 5u) << cam.camera();
    }
  }
}

// Devices that misbehave, each at its own time in one 30 Hz session: a camera that hangs
// (streams, answers control, sends nothing), one whose frames come 1.5 s late, one that reboots
// (lost, then back), and a trigger line cut. Status names each one with its cause while it
// lasts and nothing once it is over; the others' frames go on reaching their sets.
TEST_F(ServiceTest, MisbehavingDevicesAreNamedInStatusWithTheirCause) {
  cfg_.cameras_from_clip = false;
  SimFaults& hung = cfg_.cameras[3].faults;
  hung.silent_from = 60, hung.silent_until = 150;
  SimFaults& slow = cfg_.cameras[7].faults;
  slow.stall_from = 60, slow.stall_until = 150, slow.stall_ms = 1500;
  SimFaults& reboots = cfg_.cameras[11].faults;
  reboots.lost_from = 60, reboots.lost_until = 150;
  cfg_.sim_trigger_cut_from = 270, cfg_.sim_trigger_cut_until = 360;
  serve();
  rig_->startSession("t", timed("faults", 30, 480));
  // What Status said, by the session's pulse count when it said it.
  struct Said {
    uint64_t pulses;
    std::string hung, slow, reboots, healthy, trigger;
  };
  std::vector<Said> said;
  for (int i = 0; i < 400 && rig_->sessionRunning(); ++i) {
    const v1::Status st = rig_->status();
    said.push_back({st.session().triggers(), st.cameras(3).problem(), st.cameras(7).problem(),
                    st.cameras(11).problem(), st.cameras(0).problem(), st.trigger_problem()});
    std::this_thread::sleep_for(50ms);
  }
  ASSERT_FALSE(rig_->sessionRunning()) << "the session did not end";
  auto saidWhile = [&](uint64_t from, uint64_t until, std::string Said::*what,
                       const std::string& words) {
    for (const Said& x : said)
      if (x.pulses >= from && x.pulses < until && (x.*what).find(words) != std::string::npos)
        return true;
    return false;
  };
  auto quietWhile = [&](uint64_t from, uint64_t until, std::string Said::*what) {
    for (const Said& x : said)
      if (x.pulses >= from && x.pulses < until && !(x.*what).empty()) return x.*what;
    return std::string();
  };
  // Each named while it lasts (after the 3 pulses health judges by, within 2 s).
  EXPECT_TRUE(saidWhile(70, 150, &Said::hung, "stalled")) << "the hung camera";
  EXPECT_TRUE(saidWhile(70, 210, &Said::slow, "frames late")) << "the late camera";
  EXPECT_TRUE(saidWhile(61, 150, &Said::reboots, "lost")) << "the rebooting camera";
  EXPECT_TRUE(saidWhile(280, 360, &Said::trigger, "no camera answered")) << "the cut trigger";
  // Nothing said of the others, nor of anyone once it is over (2 s of health window on).
  EXPECT_EQ(quietWhile(0, 270, &Said::healthy), "") << "cam_00, while others failed";
  EXPECT_EQ(quietWhile(0, 270, &Said::trigger), "") << "the trigger, while cameras failed";
  EXPECT_EQ(quietWhile(240, 270, &Said::hung), "");
  EXPECT_EQ(quietWhile(240, 270, &Said::reboots), "");
  EXPECT_EQ(quietWhile(430, 480, &Said::trigger), "") << "after the cut";
  EXPECT_EQ(quietWhile(430, 480, &Said::healthy), "") << "after the cut";
  // The session went on with the others: every set but those of the cut has cam_00's frame.
  const v1::Status end = rig_->status();
  EXPECT_EQ(end.session().triggers(), 480u);
  EXPECT_EQ(end.cameras(0).missing_in_sets(), 90u) << "the 90 pulses the cut line lost";
  EXPECT_EQ(end.cameras(3).missing_in_sets(), 90u + 90u) << "hung, then cut";
  EXPECT_GE(end.cameras(11).reconnects(), 1u);
  EXPECT_GT(end.cameras(7).late(), 0u);
}

// The real daemon under a fake systemd: READY, watchdog pings, STOPPING, and SIGTERM drains a
// running session.
TEST_F(ServiceTest, TheDaemonNotifiesSystemdAndDrainsOnSigterm) {
  const fs::path notify = test_dir_ / "notify.sock";
  const int fd = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  ASSERT_GE(fd, 0);
  sockaddr_un a{};
  a.sun_family = AF_UNIX;
  std::snprintf(a.sun_path, sizeof a.sun_path, "%s", notify.c_str());
  ASSERT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
  timeval tv{0, 200000};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  const std::string listen = "unix:" + (test_dir_ / "d.sock").string();
  const pid_t pid = spawnDaemon(listen, [&] {
    ::setenv("NOTIFY_SOCKET", notify.c_str(), 1);
    ::setenv("WATCHDOG_USEC", "400000", 1);
    ::setenv("WATCHDOG_PID", std::to_string(::getpid()).c_str(), 1);
  });
  std::vector<std::string> got;
  int watchdogs = 0;
  bool ready = false;
  const auto until = std::chrono::steady_clock::now() + 30s;
  while (std::chrono::steady_clock::now() < until && (!ready || watchdogs < 2)) {
    char buf[4096];
    const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
    if (n <= 0) continue;
    const std::string msg(buf, static_cast<size_t>(n));
    got.push_back(msg);
    ready = ready || msg.find("READY=1") != std::string::npos;
    watchdogs += msg.find("WATCHDOG=1") != std::string::npos;
  }
  EXPECT_TRUE(ready) << "READY=1 once serving";
  EXPECT_GE(watchdogs, 2) << "the watchdog is fed";
  // SIGHUP (systemd's reload) reloads what it can and never ends the daemon.
  ::kill(pid, SIGHUP);
  std::this_thread::sleep_for(300ms);
  EXPECT_EQ(::waitpid(pid, nullptr, WNOHANG), 0) << "SIGHUP ended the daemon";
  // A session running when SIGTERM comes is stopped and kept.
  const Client c(grpc::CreateChannel(listen, grpc::InsecureChannelCredentials()));
  ASSERT_TRUE(c.start(timed("sigterm", 30, 0)).ok());
  std::this_thread::sleep_for(1s);
  ::kill(pid, SIGTERM);
  bool stopping = false;
  for (int i = 0; i < 100 && !stopping; ++i) {
    char buf[4096];
    const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
    if (n > 0)
      stopping = std::string(buf, static_cast<size_t>(n)).find("STOPPING=1") != std::string::npos;
  }
  int status = 0;
  ::waitpid(pid, &status, 0);
  ::close(fd);
  EXPECT_TRUE(stopping);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0);
  const auto m =
      nlohmann::json::parse(slurp(test_dir_ / "data" / "sessions" / "sigterm" / "manifest.json"));
  EXPECT_EQ(m["state"], "finished");
  EXPECT_GT(m["frame_sets"]["complete"].get<int>(), 20);
  EXPECT_FALSE(fs::exists(test_dir_ / "d.sock")) << "the socket is removed";
}

// Runs a command; its exit status, its stdout in `out` (stderr apart).
int run(const std::string& cmd, std::string* out) {
  FILE* p = ::popen((cmd + " 2>/dev/null").c_str(), "r");
  std::string s;
  char buf[4096];
  size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, p)) > 0)
    s.append(buf, n);
  const int st = ::pclose(p);
  if (out) *out = s;
  return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}

// The operator's client against the real daemon: a whole session, and its exit codes.
TEST_F(ServiceTest, HandscanctlDrivesAWholeSessionAgainstTheDaemon) {
  const std::string listen = "unix:" + (test_dir_ / "d.sock").string();
  const pid_t pid = spawnDaemon(listen);
  const std::string ctl = std::string(HANDSCANCTL_PATH) + " --target " + listen + " ";
  std::string out;
  for (int i = 0; i < 100 && run(ctl + "status --json", &out) != 0; ++i)
    std::this_thread::sleep_for(100ms);
  ASSERT_NO_THROW(nlohmann::json::parse(out)) << "status --json: one JSON document\n" << out;
  EXPECT_EQ(nlohmann::json::parse(out)["cameras"].size(), 39u);

  ASSERT_EQ(run(ctl + "session start --name ctl --rate 20 --raw --subject S07 --json", &out), 0)
      << out;
  EXPECT_EQ(nlohmann::json::parse(out)["state"], "SESSION_STATE_RUNNING");
  // A viewer's view of it meanwhile: results, one JSON object per line; the monitor.
  ASSERT_EQ(run(ctl + "results watch --count 5 --json", &out), 0);
  std::istringstream lines(out);
  std::string line;
  int results = 0;
  while (std::getline(lines, line)) {
    const auto j = nlohmann::json::parse(line);
    EXPECT_EQ(j["session"], "ctl");
    ++results;
  }
  EXPECT_EQ(results, 5);
  ASSERT_EQ(run(ctl + "monitor --count 2 --json", &out), 0);
  EXPECT_EQ(std::count(out.begin(), out.end(), '\n'), 2);
  // Wrong state and bad arguments: exit 1 and 2.
  EXPECT_EQ(run(ctl + "session start --name other --rate 20", &out), 1);
  EXPECT_EQ(run(ctl + "rate set -- -3", &out), 2);
  EXPECT_EQ(run(ctl + "--operator bob session stop", &out), 1) << "alice... holds control";
  ASSERT_EQ(run(ctl + "session stop --json", &out), 0) << out;
  const auto stopped = nlohmann::json::parse(out);
  EXPECT_EQ(stopped["state"], "SESSION_STATE_FINISHED");
  const uint64_t triggers = std::stoull(stopped["triggers"].get<std::string>());
  EXPECT_GT(triggers, 5u);
  EXPECT_EQ(stopped["recorded"], stopped["triggers"]);
  EXPECT_EQ(stopped["metadata"]["subject"], "S07");
  ASSERT_EQ(run(ctl + "session list --json", &out), 0);
  EXPECT_EQ(nlohmann::json::parse(out)["sessions"].size(), 1u);
  EXPECT_EQ(run(ctl + "session show nope", &out), 1);
  ASSERT_EQ(run(ctl + "check --triggers 3 --json", &out), 0) << out;
  EXPECT_TRUE(nlohmann::json::parse(out)["ok"].get<bool>());

  ::kill(pid, SIGTERM);
  int status = 0;
  ::waitpid(pid, &status, 0);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);
  EXPECT_NE(run(ctl + "status", &out), 0) << "no daemon: UNAVAILABLE";
}

}  // namespace
}  // namespace handscan
