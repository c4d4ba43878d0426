#include "daemon/service/grpc_service.h"

#include <grp.h>
#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <spdlog/spdlog.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include <condition_variable>
#include <deque>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <mutex>
#include <regex>
#include <sstream>
#include <thread>

#include "core/mutex.h"
#include "core/printable.h"
#include "daemon/service/result_encoding.h"
#include "daemon/service/tokens.h"
#include "handscan/v1/control.grpc.pb.h"
#include "handscan/v1/monitor.grpc.pb.h"
#include "handscan/v1/results.grpc.pb.h"

namespace handscan::service {
namespace fs = std::filesystem;
using grpc::CallbackServerContext;
using grpc::ServerUnaryReactor;
using grpc::Status;
using grpc::StatusCode;

std::string ListenAddress::grpc() const {
  if (unix_socket) return "unix:" + path;
  const bool v6 = host.find(':') != std::string::npos;
  return (v6 ? "[" + host + "]" : host) + ":" + std::to_string(port);
}

ListenAddress parseListenAddress(const std::string& text, const std::string& field) {
  ListenAddress a;
  if (text.rfind("unix:", 0) == 0) {
    a.unix_socket = true;
    a.path = text.substr(5);
    if (a.path.empty() || a.path[0] != '/')
      throw ConfigError(field + ": unix: needs an absolute path (got '" + text + "')");
    if (a.path.size() >= sizeof(sockaddr_un::sun_path))
      throw ConfigError(field + ": socket path longer than " +
                        std::to_string(sizeof(sockaddr_un::sun_path) - 1) + " bytes (got '" + text +
                        "')");
    return a;
  }
  static const std::regex tcp_re(R"(^(\[([0-9a-fA-F:.]+)\]|([A-Za-z0-9._-]+)):([0-9]{1,5})$)");
  std::smatch m;
  if (!std::regex_match(text, m, tcp_re))
    throw ConfigError(field + ": expected unix:PATH or HOST:PORT (got '" + text + "')");
  a.host = m[2].matched ? m[2].str() : m[3].str();
  a.port = std::stoi(m[4].str());
  if (a.port > 65535) throw ConfigError(field + ": port must be 0..65535 (got '" + text + "')");
  return a;
}

namespace {

Status toStatus(const ServiceError& e) {
  StatusCode c = StatusCode::INTERNAL;
  switch (e.code()) {
    case ErrorCode::kInvalidArgument:
      c = StatusCode::INVALID_ARGUMENT;
      break;
    case ErrorCode::kFailedPrecondition:
      c = StatusCode::FAILED_PRECONDITION;
      break;
    case ErrorCode::kAlreadyExists:
      c = StatusCode::ALREADY_EXISTS;
      break;
    case ErrorCode::kNotFound:
      c = StatusCode::NOT_FOUND;
      break;
    case ErrorCode::kResourceExhausted:
      c = StatusCode::RESOURCE_EXHAUSTED;
      break;
    case ErrorCode::kInternal:
      c = StatusCode::INTERNAL;
      break;
  }
  return Status(c, e.what());
}

template <typename F>
Status guarded(F&& f) {
  try {
    f();
    return Status::OK;
  } catch (const ServiceError& e) {
    return toStatus(e);
  } catch (const std::exception& e) {
    spdlog::error("service: {}", e.what());
    return Status(StatusCode::INTERNAL, e.what());
  }
}

std::string metadata(const CallbackServerContext* ctx, const std::string& key) {
  const auto& md = ctx->client_metadata();
  const auto it = md.find(key);
  return it == md.end() ? std::string() : std::string(it->second.data(), it->second.size());
}

// Control calls that change things, one at a time, off gRPC's threads.
class ControlThread {
 public:
  ControlThread() : thread_([this] { run(); }) {}
  ~ControlThread() { stop(); }
  void post(std::function<void()> job) {
    {
      MutexLock lock(mutex_);
      jobs_.push_back(std::move(job));
    }
    ready_.notify_one();
  }
  void stop() {
    {
      MutexLock lock(mutex_);
      quit_ = true;
    }
    ready_.notify_one();
    if (thread_.joinable()) thread_.join();
  }

 private:
  void run() {
    for (;;) {
      std::function<void()> job;
      {
        MutexLock lock(mutex_);
        lock.wait(ready_, [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex_) {
          return quit_ || !jobs_.empty();
        });
        if (jobs_.empty()) return;  // quit, and every queued call answered
        job = std::move(jobs_.front());
        jobs_.pop_front();
      }
      job();
    }
  }
  Mutex mutex_;
  std::condition_variable ready_;
  std::deque<std::function<void()>> jobs_ ABSL_GUARDED_BY(mutex_);
  bool quit_ ABSL_GUARDED_BY(mutex_) = false;
  std::thread thread_;
};

struct Shared {
  RigController& rig;
  const ServiceConfig& config;
  // With service.tokens: the table in force, replaced whole by reloadTokens() (a renewed or
  // revoked token counts from the next call on). Null: no tokens configured.
  mutable Mutex tokens_mutex;
  std::shared_ptr<const TokenTable> tokens ABSL_GUARDED_BY(tokens_mutex);
  std::shared_ptr<const TokenTable> currentTokens() const {
    MutexLock lock(tokens_mutex);
    return tokens;
  }
  // Failed authentications, logged at most once a second with how many since the last line.
  mutable std::atomic<uint64_t> auth_failures{0};
  mutable std::atomic<int64_t> auth_logged_ns{0};
  mutable std::atomic<uint64_t> auth_failures_logged{0};
  void logAuthFailure(const CallbackServerContext* ctx, const char* why) const {
    const uint64_t n = ++auth_failures;
    const int64_t now = monotonicNowNs();
    int64_t last = auth_logged_ns.load();
    if (now - last < 1'000'000'000) return;
    if (!auth_logged_ns.compare_exchange_strong(last, now)) return;
    const uint64_t before = auth_failures_logged.exchange(n);
    spdlog::warn("service: authentication refused: {} (from {}; {} refused since the last line)",
                 why, printable(ctx->peer(), 64), n - before);
  }
  ControlThread control;
  ControlThread reads;  // heavy read-only calls (previews, meshes, the session listing)
  std::atomic<int> streams{0};
  Mutex slots_mutex;
  std::map<std::string, int> slots_by_caller ABSL_GUARDED_BY(slots_mutex);
  std::atomic<bool> stopping{false};

  // The caller, or the status that refuses it.
  Status authorize(const CallbackServerContext* ctx, bool need_operator, Caller* who) const {
    const auto table = currentTokens();
    if (!table) {
      who->name = metadata(ctx, "handscan-operator");
      if (who->name.empty()) who->name = "anonymous";
      who->role = Role::kOperator;
      return Status::OK;
    }
    const std::string auth = metadata(ctx, "authorization");
    if (auth.empty()) {
      logAuthFailure(ctx, "no token");
      return Status(StatusCode::UNAUTHENTICATED,
                    "no token: send 'authorization: Bearer TOKEN' (handscanctl --token-file)");
    }
    if (auth.rfind("Bearer ", 0) != 0) {
      logAuthFailure(ctx, "not a bearer token");
      return Status(StatusCode::UNAUTHENTICATED,
                    "authorization: expected 'Bearer TOKEN' (got another scheme)");
    }
    const auto c = table->find(auth.substr(7));
    if (!c) {
      logAuthFailure(ctx, "unknown token");
      return Status(StatusCode::UNAUTHENTICATED, "authorization: the token is not known");
    }
    if (!c->client.empty()) {
      // A token bound to a client certificate: the peer's verified certificate must be it.
      std::string cn;
      if (const auto auth_ctx = ctx->auth_context())
        for (const auto& v : auth_ctx->FindPropertyValues("x509_common_name"))
          cn.assign(v.data(), v.size());
      if (cn != c->client) {
        logAuthFailure(ctx, "token used without its client certificate");
        return Status(StatusCode::UNAUTHENTICATED,
                      "authorization: this token is bound to the client certificate '" + c->client +
                          "' (got " +
                          (cn.empty() ? std::string("none") : "'" + printable(cn, 64) + "'") + ")");
      }
    }
    if (need_operator && c->role != Role::kOperator)
      return Status(StatusCode::PERMISSION_DENIED,
                    c->name + " is a viewer: Control needs an operator's token");
    *who = *c;
    return Status::OK;
  }
};

// A stream's slot among service.max_streams. No caller may hold more than half of them, and
// viewers leave the last quarter to operators: a wall screen's idle streams never lock the
// operator's `monitor` out.
class StreamSlot {
 public:
  StreamSlot(Shared& s, const Caller& who) : s_(s), name_(who.name) {
    const int max = s.config.max_streams;
    const int per_caller = std::max(1, max / 2);
    const int for_viewers = who.role == Role::kOperator ? max : std::max(1, max - max / 4);
    MutexLock lock(s.slots_mutex);
    int& mine = s.slots_by_caller[name_];
    if (s.streams.load() >= max) {
      why_ = "too many streams open (service.max_streams " + std::to_string(max) + ")";
    } else if (mine >= per_caller) {
      why_ = printable(name_, 64) + " holds " + std::to_string(mine) +
             " streams already, the most one caller may (half of service.max_streams " +
             std::to_string(max) + ")";
    } else if (s.streams.load() >= for_viewers) {
      why_ = "the last " + std::to_string(max - for_viewers) +
             " streams are kept for operators (service.max_streams " + std::to_string(max) + ")";
    } else {
      ++mine;
      ++s.streams;
      ok_ = true;
    }
    if (!ok_ && mine == 0) s.slots_by_caller.erase(name_);
  }
  ~StreamSlot() {
    if (!ok_) return;
    MutexLock lock(s_.slots_mutex);
    --s_.streams;
    if (--s_.slots_by_caller[name_] == 0) s_.slots_by_caller.erase(name_);
  }
  bool ok() const { return ok_; }
  const std::string& why() const { return why_; }

 private:
  Shared& s_;
  std::string name_;
  bool ok_ = false;
  std::string why_;
};

// A server stream written by its own thread, one write in flight. `next` fills the next
// message (false: end the stream with `end`).
template <typename Message>
class StreamWriter : public grpc::ServerWriteReactor<Message> {
 public:
  using Next = std::function<bool(Message*, const std::function<bool()>& cancelled)>;
  StreamWriter(Shared& shared, const Caller& who, Next next)
      : slot_(shared, who), shared_(shared), next_(std::move(next)) {
    if (!slot_.ok()) {
      this->Finish(Status(StatusCode::RESOURCE_EXHAUSTED, slot_.why()));
      return;
    }
    thread_ = std::thread([this] { run(); });
  }
  void OnWriteDone(bool ok) override {
    {
      MutexLock lock(mutex_);
      in_flight_ = false;
      write_ok_ = ok;
    }
    wake_.notify_all();
  }
  void OnCancel() override {
    {
      MutexLock lock(mutex_);
      cancelled_ = true;
    }
    wake_.notify_all();
  }
  void OnDone() override {
    if (thread_.joinable()) {
      if (thread_.get_id() == std::this_thread::get_id())
        thread_.detach();  // Finish answered inline: run() touches nothing after it
      else
        thread_.join();
    }
    delete this;
  }

 private:
  bool cancelled() {
    MutexLock lock(mutex_);
    return cancelled_ || !write_ok_ || shared_.stopping.load();
  }
  void run() {
    const std::function<bool()> stop = [this] { return cancelled(); };
    Status end = Status::OK;
    while (!cancelled()) {
      if (!next_(&message_, stop)) break;
      if (cancelled()) break;
      MutexLock lock(mutex_);
      in_flight_ = true;
      this->StartWrite(&message_);
      lock.wait(wake_, [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex_) { return !in_flight_; });
    }
    if (shared_.stopping) end = Status(StatusCode::UNAVAILABLE, "handscand is shutting down");
    this->Finish(end);
  }

  StreamSlot slot_;
  Shared& shared_;
  Next next_;
  Message message_;
  Mutex mutex_;
  std::condition_variable wake_;
  bool in_flight_ ABSL_GUARDED_BY(mutex_) = false;
  bool write_ok_ ABSL_GUARDED_BY(mutex_) = true;
  bool cancelled_ ABSL_GUARDED_BY(mutex_) = false;
  std::thread thread_;
};

class ControlService final : public v1::Control::CallbackService {
 public:
  explicit ControlService(Shared& s) : s_(s) {}

  // A call answered on gRPC's thread.
  template <typename F>
  ServerUnaryReactor* now(CallbackServerContext* ctx, F&& f) {
    auto* r = ctx->DefaultReactor();
    Caller who;
    Status st = s_.authorize(ctx, true, &who);
    if (st.ok()) st = guarded([&] { f(who); });
    r->Finish(st);
    return r;
  }
  // A call that changes things, on the control thread.
  template <typename F>
  ServerUnaryReactor* queued(CallbackServerContext* ctx, F f) {
    auto* r = ctx->DefaultReactor();
    Caller who;
    Status st = s_.authorize(ctx, true, &who);
    if (!st.ok()) {
      r->Finish(st);
      return r;
    }
    s_.control.post([this, ctx, r, f = std::move(f), who] {
      // A call whose client has gone (deadline, cancel) or that waited out a shutdown does
      // nothing: its caller was told it failed.
      if (ctx->IsCancelled()) return r->Finish(Status(StatusCode::CANCELLED, "call cancelled"));
      if (s_.stopping)
        return r->Finish(Status(StatusCode::UNAVAILABLE, "handscand is shutting down"));
      r->Finish(guarded([&] { f(who); }));
    });
    return r;
  }

  ServerUnaryReactor* GetRig(CallbackServerContext* c, const v1::GetRigRequest*,
                             v1::Rig* out) override {
    return now(c, [&](const Caller&) { *out = s_.rig.rig(); });
  }
  ServerUnaryReactor* TakeControl(CallbackServerContext* c, const v1::TakeControlRequest* q,
                                  v1::ControlHolder* out) override {
    return queued(
        c, [this, q, out](const Caller& w) { *out = s_.rig.takeControl(w.name, q->force()); });
  }
  ServerUnaryReactor* ReleaseControl(CallbackServerContext* c, const v1::ReleaseControlRequest*,
                                     v1::ControlHolder* out) override {
    return queued(c, [this, out](const Caller& w) { *out = s_.rig.releaseControl(w.name); });
  }
  ServerUnaryReactor* StartSession(CallbackServerContext* c, const v1::StartSessionRequest* q,
                                   v1::SessionInfo* out) override {
    return queued(c, [this, q, out](const Caller& w) { *out = s_.rig.startSession(w.name, *q); });
  }
  ServerUnaryReactor* StopSession(CallbackServerContext* c, const v1::StopSessionRequest*,
                                  v1::SessionInfo* out) override {
    return queued(c, [this, out](const Caller& w) { *out = s_.rig.stopSession(w.name); });
  }
  ServerUnaryReactor* Trigger(CallbackServerContext* c, const v1::TriggerRequest* q,
                              v1::TriggerReply* out) override {
    return queued(c, [this, q, out](const Caller& w) { *out = s_.rig.trigger(w.name, *q); });
  }
  ServerUnaryReactor* SetTriggerRate(CallbackServerContext* c, const v1::SetTriggerRateRequest* q,
                                     v1::SetTriggerRateReply* out) override {
    return queued(c, [this, q, out](const Caller& w) { *out = s_.rig.setTriggerRate(w.name, *q); });
  }
  ServerUnaryReactor* SetCameraSettings(CallbackServerContext* c,
                                        const v1::SetCameraSettingsRequest* q,
                                        v1::SetCameraSettingsReply* out) override {
    return queued(c,
                  [this, q, out](const Caller& w) { *out = s_.rig.setCameraSettings(w.name, *q); });
  }
  ServerUnaryReactor* ListSessions(CallbackServerContext* c, const v1::ListSessionsRequest*,
                                   v1::ListSessionsReply* out) override {
    // Reads every session's manifest: off gRPC's threads.
    auto* r = c->DefaultReactor();
    Caller who;
    const Status st = s_.authorize(c, true, &who);
    if (!st.ok()) {
      r->Finish(st);
      return r;
    }
    s_.reads.post([this, r, out] { r->Finish(guarded([&] { *out = s_.rig.listSessions(); })); });
    return r;
  }
  ServerUnaryReactor* GetSession(CallbackServerContext* c, const v1::GetSessionRequest* q,
                                 v1::SessionInfo* out) override {
    return now(c, [&](const Caller&) { *out = s_.rig.session(q->name()); });
  }
  ServerUnaryReactor* Check(CallbackServerContext* c, const v1::CheckRequest* q,
                            v1::CheckReport* out) override {
    return queued(c, [this, q, out](const Caller& w) { *out = s_.rig.check(w.name, *q); });
  }

 private:
  Shared& s_;
};

class MonitorService final : public v1::Monitor::CallbackService {
 public:
  explicit MonitorService(Shared& s) : s_(s) {}
  ServerUnaryReactor* GetStatus(CallbackServerContext* c, const v1::GetStatusRequest*,
                                v1::Status* out) override {
    auto* r = c->DefaultReactor();
    Caller who;
    Status st = s_.authorize(c, false, &who);
    if (st.ok()) st = guarded([&] { *out = s_.rig.status(); });
    r->Finish(st);
    return r;
  }
  grpc::ServerWriteReactor<v1::Status>* WatchStatus(CallbackServerContext* c,
                                                    const v1::WatchStatusRequest* q) override {
    Caller who;
    const Status st = s_.authorize(c, false, &who);
    const double hz = q->rate_hz();
    if (st.ok() && !(std::isfinite(hz) && (hz == 0 || (hz >= 0.1 && hz <= 50))))
      return refused(
          Status(StatusCode::INVALID_ARGUMENT,
                 "rate_hz: must be 0.1..50, or 0 for 1 (got " + fmt::format("{}", hz) + ")"));
    if (!st.ok()) return refused(st);
    const auto period = std::chrono::nanoseconds(static_cast<int64_t>(1e9 / (hz > 0 ? hz : 1.0)));
    auto next =
        std::make_shared<std::chrono::steady_clock::time_point>(std::chrono::steady_clock::now());
    auto skipped = std::make_shared<uint64_t>(0);
    return new StreamWriter<v1::Status>(
        s_, who, [this, period, next, skipped](v1::Status* m, const std::function<bool()>& stop) {
          // Updates due while the last write was in flight are skipped, and counted.
          auto now = std::chrono::steady_clock::now();
          while (*next + period <= now) {
            *next += period;
            ++*skipped;
          }
          while (now < *next) {
            if (stop()) return false;
            std::this_thread::sleep_for(
                std::min<std::chrono::nanoseconds>(*next - now, std::chrono::milliseconds(50)));
            now = std::chrono::steady_clock::now();
          }
          *next += period;
          *m = s_.rig.status();
          m->set_skipped(*skipped);
          return true;
        });
  }

 private:
  grpc::ServerWriteReactor<v1::Status>* refused(const Status& st) {
    struct Refused : grpc::ServerWriteReactor<v1::Status> {
      explicit Refused(const Status& s) { Finish(s); }
      void OnDone() override { delete this; }
    };
    return new Refused(st);
  }
  Shared& s_;
};

class ResultsService final : public v1::Results::CallbackService {
 public:
  explicit ResultsService(Shared& s) : s_(s) {}

  template <typename F>
  ServerUnaryReactor* read(CallbackServerContext* c, F f) {
    auto* r = c->DefaultReactor();
    Caller who;
    const Status st = s_.authorize(c, false, &who);
    if (!st.ok()) {
      r->Finish(st);
      return r;
    }
    s_.reads.post([c, r, f = std::move(f)] {
      if (c->IsCancelled()) return r->Finish(Status(StatusCode::CANCELLED, "call cancelled"));
      r->Finish(guarded(f));
    });
    return r;
  }
  grpc::ServerWriteReactor<v1::FrameSetResult>* WatchResults(
      CallbackServerContext* c, const v1::WatchResultsRequest* q) override {
    Caller who;
    Status st = s_.authorize(c, false, &who);
    ResultComponents k{false, false, false, false};
    if (q->components_size() == 0) k = {true, true, true, false};
    for (int i = 0; i < q->components_size() && st.ok(); ++i) {
      switch (q->components(i)) {
        case v1::COMPONENT_MARKERS:
          k.markers = true;
          break;
        case v1::COMPONENT_SEGMENTS:
          k.segments = true;
          break;
        case v1::COMPONENT_ONESHOT:
          k.oneshot = true;
          break;
        case v1::COMPONENT_CAMERAS:
          k.cameras = true;
          break;
        default:
          st = Status(StatusCode::INVALID_ARGUMENT, "components[" + std::to_string(i) +
                                                        "]: unknown component " +
                                                        std::to_string(q->components(i)));
      }
    }
    if (st.ok() && q->queue() > 4096)
      st = Status(StatusCode::INVALID_ARGUMENT,
                  "queue: at most 4096 results (got " + std::to_string(q->queue()) + ")");
    if (!st.ok()) {
      struct Refused : grpc::ServerWriteReactor<v1::FrameSetResult> {
        explicit Refused(const Status& s) { Finish(s); }
        void OnDone() override { delete this; }
      };
      return new Refused(st);
    }
    const uint32_t every = std::max<uint32_t>(1, q->every());
    const bool processed_only = q->processed_only();
    auto sub = s_.rig.results().subscribe(q->queue() ? q->queue() : 256);
    // Unsubscribed when the stream's writer goes (its function object holds this).
    struct Unsubscribe {
      ResultBus& bus;
      std::shared_ptr<Subscription> sub;
      ~Unsubscribe() { bus.unsubscribe(sub); }
    };
    std::shared_ptr<Unsubscribe> guard(new Unsubscribe{s_.rig.results(), sub});
    const auto cameras = s_.rig.cameraNames();
    return new StreamWriter<v1::FrameSetResult>(
        s_, who,
        [sub, guard, every, processed_only, k, cameras](v1::FrameSetResult* m,
                                                        const std::function<bool()>& stop) {
          ResultPtr r;
          for (;;) {
            if (stop()) return false;
            if (!sub->pop(&r, std::chrono::milliseconds(100))) continue;
            if (r->seq % every != 0 || (processed_only && !r->processed)) continue;
            break;
          }
          m->Clear();
          encodeResult(*r, cameras, k, m);
          m->set_dropped(sub->dropped());
          return true;
        });
  }
  // Demosaicking, JPEG, mesh fusion: on the reader thread, one at a time, off gRPC's threads.
  ServerUnaryReactor* GetPreview(CallbackServerContext* c, const v1::GetPreviewRequest* q,
                                 v1::Preview* out) override {
    return read(c, [this, q, out] { *out = s_.rig.preview(*q); });
  }
  ServerUnaryReactor* GetMesh(CallbackServerContext* c, const v1::GetMeshRequest* q,
                              v1::Mesh* out) override {
    return read(c, [this, q, out] { *out = s_.rig.mesh(*q); });
  }

 private:
  Shared& s_;
};

std::string readFile(const fs::path& p, const std::string& field) {
  std::ifstream f(p);
  if (!f) throw ConfigError(field + ": cannot read '" + p.string() + "'");
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

// A socket file some process still answers on.
bool socketAnswers(const std::string& path) {
  const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return false;
  sockaddr_un a{};
  a.sun_family = AF_UNIX;
  std::snprintf(a.sun_path, sizeof a.sun_path, "%s", path.c_str());
  const bool ok = ::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
  ::close(fd);
  return ok;
}

}  // namespace

struct GrpcServer::Impl {
  Shared shared;
  ControlService control{shared};
  MonitorService monitor{shared};
  ResultsService results{shared};
  std::unique_ptr<grpc::Server> server;
  ListenAddress address;
  int port = 0;
  bool down = false;
  Impl(RigController& rig, const ServiceConfig& c) : shared{rig, c} {}
};

GrpcServer::GrpcServer(RigController& rig, const ServiceConfig& config)
    : impl_(std::make_unique<Impl>(rig, config)) {
  ListenAddress a = parseListenAddress(config.listen, "service.listen");
  if (!config.tokens.empty()) {
    try {
      impl_->shared.tokens = std::make_shared<const TokenTable>(TokenTable::load(config.tokens));
      if (impl_->shared.tokens->size() == 0)
        spdlog::warn(
            "service.tokens: {} holds no token: every call will be refused until one "
            "is added (deploy/make-credentials.sh; handscand reloads it on SIGHUP)",
            config.tokens.string());
    } catch (const TokenError& e) {
      throw ConfigError(std::string("service.tokens: ") + e.what());
    }
  }
  std::shared_ptr<grpc::ServerCredentials> creds;
  if (a.unix_socket) {
    fs::create_directories(fs::path(a.path).parent_path());
    if (fs::exists(a.path)) {
      if (!fs::is_socket(a.path))
        throw ConfigError("service.listen: " + a.path + " exists and is not a socket");
      if (socketAnswers(a.path))
        throw ConfigError("service.listen: another process answers on " + a.path +
                          " (is handscand already running?)");
      fs::remove(a.path);  // a stale socket a killed daemon left
    }
    creds = grpc::InsecureServerCredentials();
  } else {
    if (config.tls_cert.empty())
      throw ConfigError("service.listen: " + config.listen +
                        ": TCP needs TLS: set service.tls.cert and service.tls.key "
                        "(deploy/make-credentials.sh makes them)");
    if (!impl_->shared.tokens)
      throw ConfigError("service.listen: " + config.listen +
                        ": TCP needs tokens: set service.tokens (deploy/make-credentials.sh "
                        "--token NAME:operator)");
    grpc::SslServerCredentialsOptions o;
    o.pem_key_cert_pairs.push_back({readFile(config.tls_key, "service.tls.key"),
                                    readFile(config.tls_cert, "service.tls.cert")});
    if (!config.tls_client_ca.empty()) {
      o.pem_root_certs = readFile(config.tls_client_ca, "service.tls.client_ca");
      o.client_certificate_request = GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY;
    }
    creds = grpc::SslServerCredentials(o);
  }
  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder b;
  b.AddListeningPort(a.grpc(), creds, a.unix_socket ? nullptr : &impl_->port);
  b.RegisterService(&impl_->control);
  b.RegisterService(&impl_->monitor);
  b.RegisterService(&impl_->results);
  b.SetMaxSendMessageSize(64 << 20);  // meshes and previews
  // The socket is born 0660 (umask), never wider: nobody else can connect before the chmod.
  const mode_t old_umask = ::umask(0117);
  impl_->server = b.BuildAndStart();
  ::umask(old_umask);
  if (!impl_->server) throw ConfigError("service.listen: cannot listen on " + config.listen);
  if (!a.unix_socket && impl_->port == 0)
    throw ConfigError("service.listen: cannot listen on " + config.listen);
  if (a.unix_socket) {
    if (::chmod(a.path.c_str(), 0660) != 0)
      spdlog::warn("service: {}: chmod 0660: {}", a.path, std::strerror(errno));
    if (!config.socket_group.empty()) {
      if (const group* g = ::getgrnam(config.socket_group.c_str())) {
        if (::chown(a.path.c_str(), static_cast<uid_t>(-1), g->gr_gid) != 0)
          spdlog::warn("service: {}: cannot give the socket to group {}: {}", a.path,
                       config.socket_group, std::strerror(errno));
      } else {
        spdlog::warn("service: no group '{}' (service.socket_group): {} stays in group of {}",
                     config.socket_group, a.path, ::getuid() == 0 ? "root" : "this user");
      }
    }
  } else {
    a.port = impl_->port;
  }
  impl_->address = a;
  for (const char* s : {"", "handscan.v1.Control", "handscan.v1.Monitor", "handscan.v1.Results"})
    impl_->server->GetHealthCheckService()->SetServingStatus(s, true);
  spdlog::info("service: listening on {}{}{}", a.grpc(), a.unix_socket ? "" : " (TLS)",
               impl_->shared.tokens ? fmt::format(", {} tokens", impl_->shared.tokens->size())
                                    : std::string(", no tokens"));
}

GrpcServer::~GrpcServer() {
  shutdown();
}

void GrpcServer::shutdown() {
  if (impl_->down) return;
  impl_->down = true;
  impl_->shared.stopping = true;
  impl_->server->GetHealthCheckService()->Shutdown();
  impl_->server->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(2));
  impl_->shared.control.stop();
  impl_->shared.reads.stop();
  impl_->server->Wait();
  if (impl_->address.unix_socket) {
    std::error_code ec;
    fs::remove(impl_->address.path, ec);
  }
}

std::string GrpcServer::reloadTokens() {
  Shared& s = impl_->shared;
  if (s.config.tokens.empty()) return "no service.tokens configured: nothing to reload";
  std::shared_ptr<const TokenTable> fresh;
  try {
    fresh = std::make_shared<const TokenTable>(TokenTable::load(s.config.tokens));
  } catch (const TokenError& e) {
    throw ConfigError(std::string("service.tokens: ") + e.what() + " (the previous tokens stay)");
  }
  const size_t n = fresh->size();
  {
    MutexLock lock(s.tokens_mutex);
    s.tokens = std::move(fresh);
  }
  return fmt::format("service.tokens: {} reloaded, {} tokens{}", s.config.tokens.string(), n,
                     n == 0 ? " (every call will be refused)" : "");
}

std::shared_ptr<const TokenTable> GrpcServer::tokens() const {
  return impl_->shared.currentTokens();
}

std::string GrpcServer::address() const {
  return impl_->address.grpc();
}

int GrpcServer::port() const {
  return impl_->port;
}

}  // namespace handscan::service
