#include "daemon/web/web_page.h"

#include <arpa/inet.h>
#include <google/protobuf/util/json_util.h>
#include <spdlog/spdlog.h>
#include <sys/socket.h>

#include <cerrno>
#include <charconv>
#include <cstdint>
#include <cstring>
#include <nlohmann/json.hpp>

#include "daemon/daemon_config.h"
#include "daemon/service/requests.h"
#include "daemon/service/result_encoding.h"
#include "daemon/service/rig_controller.h"
#include "daemon/web/web_assets.h"

// Last: httplib.h brings <resolv.h>, whose `_res` macro breaks Eigen's headers included after it.
#include <httplib.h>

namespace handscan::web {
namespace {

using Clock = std::chrono::steady_clock;
constexpr const char* kCookie = "hs_session";
constexpr const char* kJson = "application/json";
constexpr uint64_t kMaxBody = 64 * 1024;  // bytes of a request body

std::string toJson(const google::protobuf::Message& m) {
  google::protobuf::util::JsonPrintOptions o;
  o.always_print_primitive_fields = true;
  o.preserve_proto_field_names = true;
  std::string s;
  if (!google::protobuf::util::MessageToJsonString(m, &s, o).ok())
    throw std::runtime_error("JSON of " + m.GetTypeName());
  return s;
}

void jsonError(httplib::Response& res, int status, const std::string& what) {
  res.status = status;
  res.set_content(nlohmann::json{{"error", what}}.dump(), kJson);
}

int httpStatusOf(service::ErrorCode code) {
  switch (code) {
    case service::ErrorCode::kInvalidArgument:
      return 400;
    case service::ErrorCode::kFailedPrecondition:
    case service::ErrorCode::kAlreadyExists:
      return 409;
    case service::ErrorCode::kNotFound:
      return 404;
    case service::ErrorCode::kResourceExhausted:
      return 429;
    default:
      return 500;
  }
}

std::string htmlEscape(const std::string& s) {
  std::string out;
  for (char c : s)
    switch (c) {
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '&':
        out += "&amp;";
        break;
      case '"':
        out += "&quot;";
        break;
      default:
        out += c;
    }
  return out;
}

void serveAsset(httplib::Response& res, std::string_view url, int status = 200,
                const std::string& message = "") {
  const Asset* a = findAsset(url);
  if (!a) {
    res.status = 404;
    res.set_content("not found\n", "text/plain");
    return;
  }
  std::string body(a->data);
  const size_t m = body.find("<!--MESSAGE-->");
  if (m != std::string::npos) body.replace(m, 14, htmlEscape(message));
  res.status = status;
  res.set_content(body, std::string(a->type));
}

// The body's JSON object; throws ServiceError(kInvalidArgument) naming what is wrong.
nlohmann::json bodyObject(const httplib::Request& req) {
  if (req.body.empty()) return nlohmann::json::object();
  nlohmann::json j = nlohmann::json::parse(req.body, nullptr, false);
  if (j.is_discarded() || !j.is_object())
    throw service::ServiceError(service::ErrorCode::kInvalidArgument,
                                "body: expected a JSON object");
  return j;
}

double numberField(const nlohmann::json& j, const char* key, double fallback) {
  if (!j.contains(key)) return fallback;
  if (!j[key].is_number())
    throw service::ServiceError(
        service::ErrorCode::kInvalidArgument,
        std::string(key) + ": expected a number (got " + j[key].dump() + ")");
  return j[key].get<double>();
}

}  // namespace

struct WebPage::Preview {
  Mutex mutex;
  std::string jpeg ABSL_GUARDED_BY(mutex);
  Clock::time_point encoded ABSL_GUARDED_BY(mutex);
};

bool isLoopbackHost(const std::string& host) {
  if (host == "localhost" || host == "::1" || host == "[::1]") return true;
  in_addr a{};
  if (::inet_pton(AF_INET, host.c_str(), &a) == 1) return (ntohl(a.s_addr) >> 24) == 127;
  return false;
}

void checkWebAddress(const WebOptions& o) {
  if (o.port < 0 || o.port > 65535)
    throw ConfigError("service.web: port " + std::to_string(o.port) + " is not 0..65535");
  if (isLoopbackHost(o.host)) return;
  if (o.tls_cert.empty() || o.tls_key.empty() || o.tokens.empty())
    throw ConfigError("service.web: " + o.host + ":" + std::to_string(o.port) +
                      " is not a loopback address: serving the page there needs service.tls "
                      "(cert and key) and service.tokens, or a loopback address such as "
                      "127.0.0.1");
}

WebPage::WebPage(service::RigController& rig, WebOptions options, TokenSource tokens)
    : rig_(rig),
      options_(std::move(options)),
      tls_(!options_.tls_cert.empty() && !options_.tls_key.empty()),
      tokens_(std::move(tokens)),
      open_csrf_(randomHex32()) {
  checkWebAddress(options_);
  if (tls_) {
    auto s =
        std::make_unique<httplib::SSLServer>(options_.tls_cert.c_str(), options_.tls_key.c_str());
    if (!s->is_valid())
      throw ConfigError("service.web: cannot use the TLS certificate " +
                        options_.tls_cert.string() + " and key " + options_.tls_key.string() +
                        " (unreadable or not a pair)");
    server_ = std::move(s);
  } else {
    server_ = std::make_unique<httplib::Server>();
  }
  for (size_t i = 0; i < rig_.cameraNames().size(); ++i) {
    thumbs_.push_back(std::make_unique<Preview>());
    fulls_.push_back(std::make_unique<Preview>());
  }
  // Each connection holds a thread while it is open (an event stream for as long as it is
  // watched): room for every viewer, and for connections that say nothing besides. A client
  // that opens connections and sends nothing holds a thread each for the 2 s read timeout.
  const int threads = options_.max_viewers + 96;
  server_->new_task_queue = [threads] { return new httplib::ThreadPool(threads); };
  server_->set_read_timeout(2, 0);
  server_->set_write_timeout(2, 0);  // a viewer that stops reading is dropped after 2 s
  server_->set_keep_alive_timeout(2);
  server_->set_payload_max_length(kMaxBody);
  server_->set_socket_options([](socket_t sock) {
    const int yes = 1;
    setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
  });
  routes();

  errno = 0;
  port_ = options_.port == 0
              ? server_->bind_to_any_port(options_.host)
              : (server_->bind_to_port(options_.host, options_.port) ? options_.port : -1);
  if (port_ <= 0) {
    const int err = errno;
    throw ConfigError("service.web: cannot listen on " + options_.host + ":" +
                      std::to_string(options_.port) + ": " +
                      (err ? std::strerror(err) : "address not found or not bindable"));
  }
  listener_ = std::thread([this] {
    if (!server_->listen_after_bind())
      spdlog::error("service.web: the web page on port {} stopped serving", port_);
    served_ = true;
  });
  status_thread_ = std::jthread([this](std::stop_token stop) { statusLoop(stop); });
  results_thread_ = std::jthread([this](std::stop_token stop) { resultsLoop(stop); });
}

WebPage::~WebPage() {
  {
    MutexLock lock(status_mutex_);
    stopping_ = true;
  }
  status_changed_.notify_all();
  status_thread_.request_stop();
  results_thread_.request_stop();
  while (listener_.joinable() && !served_ && !server_->is_running())
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  server_->stop();
  if (listener_.joinable()) listener_.join();
}

std::string WebPage::url() const {
  const bool v6 = options_.host.find(':') != std::string::npos && options_.host.front() != '[';
  return std::string(tls_ ? "https" : "http") + "://" +
         (v6 ? "[" + options_.host + "]" : options_.host) + ":" + std::to_string(port_) + "/";
}

std::optional<SignedIn> WebPage::who(const std::string& cookie_header) {
  const auto tokens = tokens_();
  if (!tokens)
    return SignedIn{service::Caller{"web", service::Role::kOperator, ""}, "", open_csrf_};
  const std::string id = cookieValue(cookie_header, kCookie);
  if (id.empty()) return std::nullopt;
  auto s = sessions_.find(id, Clock::now());
  if (!s) return std::nullopt;
  // The token must still be in the file, with the same role.
  const auto now = tokens->find(s->token);
  if (!now || now->role != s->caller.role || now->name != s->caller.name) {
    sessions_.close(id);
    return std::nullopt;
  }
  return s;
}

bool WebPage::authorised(const httplib::Request& req, httplib::Response& res, SignedIn* out) {
  auto w = who(req.get_header_value("Cookie"));
  if (!w) {
    jsonError(res, 401, "sign in first (POST /login with a viewer's or operator's token)");
    return false;
  }
  *out = std::move(*w);
  return true;
}

bool WebPage::mayControl(const httplib::Request& req, httplib::Response& res, SignedIn* out) {
  if (!authorised(req, res, out)) return false;
  if (out->caller.role != service::Role::kOperator) {
    jsonError(res, 403,
              out->caller.name + " is a viewer: only an operator's sign-in controls the rig");
    return false;
  }
  if (!equalConstantTime(req.get_header_value("X-CSRF-Token"), out->csrf)) {
    jsonError(res, 403,
              "X-CSRF-Token: missing or wrong (the page sends it; a request from "
              "another site does not have it)");
    return false;
  }
  return true;
}

void WebPage::routes() {
  auto& s = *server_;
  // Before any body is read: one that is too long, or of no stated length, is refused at once
  // and the connection closed. (The server would otherwise read a too-long body to its end
  // before refusing it, and a client sending a byte a second would hold its thread for ever.)
  s.set_pre_routing_handler([](const httplib::Request& req, httplib::Response& res) {
    if (req.method != "POST" && req.method != "PUT" && req.method != "PATCH")
      return httplib::Server::HandlerResponse::Unhandled;
    const std::string length = req.get_header_value("Content-Length");
    uint64_t n = 0;
    const auto [end, ec] = std::from_chars(length.data(), length.data() + length.size(), n);
    const bool stated =
        !length.empty() && ec == std::errc() && end == length.data() + length.size();
    if (stated && n <= kMaxBody) return httplib::Server::HandlerResponse::Unhandled;
    res.set_header("Connection", "close");
    jsonError(res, stated ? 413 : 411,
              stated ? "the request body is over " + std::to_string(kMaxBody) + " bytes"
                     : "a request body needs its Content-Length");
    return httplib::Server::HandlerResponse::Handled;
  });
  s.set_post_routing_handler([](const httplib::Request&, httplib::Response& res) {
    res.set_header("X-Content-Type-Options", "nosniff");
    res.set_header("X-Frame-Options", "DENY");
    res.set_header("Referrer-Policy", "no-referrer");
    res.set_header("Content-Security-Policy",
                   "default-src 'self'; img-src 'self' data: blob:; style-src 'self'; "
                   "frame-ancestors 'none'; form-action 'self'");
    if (!res.has_header("Cache-Control")) res.set_header("Cache-Control", "no-store");
  });
  s.set_exception_handler(
      [](const httplib::Request&, httplib::Response& res, std::exception_ptr ep) {
        std::string what = "internal error";
        try {
          if (ep) std::rethrow_exception(ep);
        } catch (const service::ServiceError& e) {
          jsonError(res, httpStatusOf(e.code()), e.what());
          return;
        } catch (const std::exception& e) {
          what = e.what();
        } catch (...) {
        }
        jsonError(res, 500, what);
      });

  s.Get("/", [this](const httplib::Request& req, httplib::Response& res) {
    if (!who(req.get_header_value("Cookie"))) {
      res.status = 303;
      res.set_header("Location", "/login");
      return;
    }
    serveAsset(res, "/index.html");
  });
  for (const char* path :
       {"/app.js", "/style.css", "/view3d.js", "/chart.js", "/three.js", "/orbit.js", "/ply.js"})
    s.Get(path, [path](const httplib::Request&, httplib::Response& res) {
      if (!findAsset(path))  // Chart.js or three.js was not installed when handscand was built
        res.set_content("// not installed when handscand was built: the page goes without\n",
                        "text/javascript");
      else
        serveAsset(res, path);
      res.set_header("Cache-Control", "max-age=300");
    });
  s.Get("/login", [this](const httplib::Request&, httplib::Response& res) {
    if (!tokens_()) {
      res.status = 303;
      res.set_header("Location", "/");
      return;
    }
    serveAsset(res, "/login.html");
  });
  s.Post("/login", [this](const httplib::Request& req, httplib::Response& res) {
    const auto tokens = tokens_();
    if (!tokens) {
      res.status = 303;
      res.set_header("Location", "/");
      return;
    }
    const std::string from = req.remote_addr;
    const auto wait = brake_.delay(from, Clock::now());
    if (wait > Clock::duration::zero()) std::this_thread::sleep_for(wait);
    const std::string token = req.get_param_value("token");
    const auto caller = tokens->find(token);
    // A token bound to a client certificate is for gRPC with that certificate only.
    if (!caller || !caller->client.empty()) {
      brake_.failed(from, Clock::now());
      spdlog::warn("web: a sign-in from {} with a token that is not accepted", from);
      serveAsset(res, "/login.html", 401, "That token is not accepted.");
      return;
    }
    brake_.succeeded(from);
    const std::string id = sessions_.open(*caller, token, Clock::now());
    spdlog::info("web: {} ({}) signed in from {}", caller->name, service::toString(caller->role),
                 from);
    res.status = 303;
    res.set_header("Location", "/");
    res.set_header("Set-Cookie", std::string(kCookie) + "=" + id +
                                     "; Path=/; HttpOnly; SameSite=Strict" +
                                     (tls_ ? "; Secure" : ""));
  });
  s.Post("/logout", [this](const httplib::Request& req, httplib::Response& res) {
    SignedIn w;
    if (!authorised(req, res, &w)) return;
    if (!equalConstantTime(req.get_header_value("X-CSRF-Token"), w.csrf))
      return jsonError(res, 403, "X-CSRF-Token: missing or wrong");
    sessions_.close(cookieValue(req.get_header_value("Cookie"), kCookie));
    res.set_header("Set-Cookie", std::string(kCookie) +
                                     "=; Path=/; Max-Age=0; HttpOnly; SameSite=Strict" +
                                     (tls_ ? "; Secure" : ""));
    res.set_content("{}", kJson);
  });

  s.Get("/api/me", [this](const httplib::Request& req, httplib::Response& res) {
    SignedIn w;
    if (!authorised(req, res, &w)) return;
    const bool tokens = tokens_() != nullptr;
    res.set_content(nlohmann::json{{"name", w.caller.name},
                                   {"role", service::toString(w.caller.role)},
                                   {"csrf", w.csrf},
                                   {"tokens", tokens}}
                        .dump(),
                    kJson);
  });
  s.Get("/api/status", [this](const httplib::Request& req, httplib::Response& res) {
    SignedIn w;
    if (!authorised(req, res, &w)) return;
    res.set_content(toJson(rig_.status()), kJson);
  });
  s.Get("/api/rig", [this](const httplib::Request& req, httplib::Response& res) {
    SignedIn w;
    if (!authorised(req, res, &w)) return;
    res.set_content(toJson(rig_.rig()), kJson);
  });
  s.Get("/api/sessions", [this](const httplib::Request& req, httplib::Response& res) {
    SignedIn w;
    if (!authorised(req, res, &w)) return;
    res.set_content(toJson(rig_.listSessions()), kJson);
  });
  // The steps of the newest rate test the daemon ran (handscanctl ratetest), as /api/sessions.
  s.Get("/api/ratetest", [this](const httplib::Request& req, httplib::Response& res) {
    SignedIn w;
    if (!authorised(req, res, &w)) return;
    res.set_content(toJson(rig_.lastRatetest()), kJson);
  });
  s.Get(R"(/api/(thumb|camera)/(\d{1,4}))",
        [this](const httplib::Request& req, httplib::Response& res) {
          SignedIn w;
          if (!authorised(req, res, &w)) return;
          const size_t c = std::stoul(req.matches[2]);
          if (c >= thumbs_.size())
            return jsonError(res, 404,
                             "camera " + std::to_string(c) + ": the rig has " +
                                 std::to_string(thumbs_.size()) + " cameras (0.." +
                                 std::to_string(thumbs_.size() - 1) + ")");
          servePreview(c, req.matches[1] == "camera", res);
        });
  // The newest fused one-shot mesh as binary PLY; 204 when there is none (no session, no
  // oneshot stage, the projector unlit).
  s.Get("/api/mesh", [this](const httplib::Request& req, httplib::Response& res) {
    SignedIn w;
    if (!authorised(req, res, &w)) return;
    std::string ply;
    {
      MutexLock lock(mesh_mutex_);
      if (Clock::now() - mesh_taken_ >= std::chrono::seconds(2)) {
        mesh_taken_ = Clock::now();
        try {
          mesh_ply_ = rig_.mesh(v1::GetMeshRequest()).ply();
        } catch (const service::ServiceError&) {
          mesh_ply_.clear();
        }
      }
      ply = mesh_ply_;
    }
    if (ply.empty()) {
      res.status = 204;
      return;
    }
    res.set_content(std::move(ply), "application/octet-stream");
  });
  s.Get("/api/events", [this](const httplib::Request& req, httplib::Response& res) {
    SignedIn w;
    if (!authorised(req, res, &w)) return;
    if (viewers_.fetch_add(1) >= options_.max_viewers) {
      viewers_.fetch_sub(1);
      return jsonError(res, 503,
                       "service.web: " + std::to_string(options_.max_viewers) +
                           " viewers already watch; try again later");
    }
    status_changed_.notify_all();  // wakes the status thread
    const std::string cookie = req.get_header_value("Cookie");
    res.set_header("Cache-Control", "no-store");
    res.set_chunked_content_provider(
        "text/event-stream",
        [this, cookie, last = uint64_t(0), last_markers = uint64_t(0), checked = Clock::now()](
            size_t, httplib::DataSink& sink) mutable {
          std::string msg;
          {
            MutexLock lock(status_mutex_);
            lock.waitFor(status_changed_, std::chrono::seconds(1),
                         [&]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(status_mutex_) {
                           return stopping_ || status_version_ != last;
                         });
            if (stopping_) return false;
            if (status_version_ == last) {
              msg = ": idle\n\n";
            } else {
              if (last != 0 && status_version_ > last + 1)
                rig_.countSubscriberDrops(status_version_ - last - 1);
              last = status_version_;
              msg = "data: " + status_json_ + "\n\n";
            }
            if (markers_version_ != last_markers) {
              last_markers = markers_version_;
              msg += "event: markers\ndata: " + markers_json_ + "\n\n";
            }
          }
          // A revoked token or a signed-out session ends its stream within a second or so.
          if (Clock::now() - checked > std::chrono::seconds(1)) {
            checked = Clock::now();
            if (!who(cookie)) return false;
          }
          return sink.write(msg.data(), msg.size());
        },
        [this](bool) { viewers_.fetch_sub(1); });
  });

  auto control = [this](const char* path, auto act) {
    server_->Post(path, [this, act](const httplib::Request& req, httplib::Response& res) {
      SignedIn w;
      if (!mayControl(req, res, &w)) return;
      const nlohmann::json body = bodyObject(req);
      res.set_content(act(w.caller.name, body), kJson);
    });
  };
  control("/api/control/start", [this](const std::string& who, const nlohmann::json& b) {
    v1::StartSessionRequest q;
    if (b.contains("name")) {
      if (!b["name"].is_string())
        throw service::ServiceError(service::ErrorCode::kInvalidArgument,
                                    "name: expected a string (got " + b["name"].dump() + ")");
      q.set_name(b["name"].get<std::string>());
    }
    q.set_rate_hz(numberField(b, "rate_hz", 30));
    q.set_duration_s(numberField(b, "duration_s", 0));
    if (b.contains("record_frames")) {
      if (!b["record_frames"].is_boolean())
        throw service::ServiceError(
            service::ErrorCode::kInvalidArgument,
            "record_frames: expected true or false (got " + b["record_frames"].dump() + ")");
      q.set_record_frames(b["record_frames"].get<bool>());
    }
    (*q.mutable_metadata())["started_from"] = "web page";
    return toJson(rig_.startSession(who, q));
  });
  control("/api/control/stop", [this](const std::string& who, const nlohmann::json&) {
    return toJson(rig_.stopSession(who));
  });
  control("/api/control/rate", [this](const std::string& who, const nlohmann::json& b) {
    v1::SetTriggerRateRequest q;
    q.set_rate_hz(numberField(b, "rate_hz", -1));
    return toJson(rig_.setTriggerRate(who, q));
  });
  control("/api/control/trigger", [this](const std::string& who, const nlohmann::json& b) {
    v1::TriggerRequest q;
    const double n = numberField(b, "count", 1);
    if (n < 1 || n > 100 || n != static_cast<double>(static_cast<int>(n)))
      throw service::ServiceError(service::ErrorCode::kInvalidArgument,
                                  "count: expected a whole number 1..100 (got " +
                                      b.value("count", nlohmann::json(n)).dump() + ")");
    q.set_count(static_cast<uint32_t>(n));
    return toJson(rig_.trigger(who, q));
  });
}

void WebPage::servePreview(size_t camera, bool full, httplib::Response& res) {
  Preview& p = full ? *fulls_[camera] : *thumbs_[camera];
  const auto refresh = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(full ? 1.0 : options_.thumb_refresh_s));
  std::string jpeg;
  {
    MutexLock lock(p.mutex);
    if (p.jpeg.empty() || Clock::now() - p.encoded >= refresh) {
      v1::GetPreviewRequest q;
      q.set_camera(std::to_string(camera));
      q.set_quality(full ? 85 : 70);
      q.set_max_width(full ? 0 : options_.thumb_width);
      try {
        p.jpeg = rig_.preview(q).jpeg();
        p.encoded = Clock::now();
      } catch (const service::ServiceError& e) {
        if (p.jpeg.empty()) return jsonError(res, 503, e.what());
        p.encoded = Clock::now();  // keep the last picture; try again next refresh
      }
    }
    jpeg = p.jpeg;
  }
  res.set_content(std::move(jpeg), "image/jpeg");
}

WebPage::Watch WebPage::awaitViewers() {
  MutexLock lock(status_mutex_);
  lock.waitFor(status_changed_, std::chrono::milliseconds(500),
               [&]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(status_mutex_) {
                 return stopping_ || viewers_.load() > 0;
               });
  if (stopping_) return Watch::kStopping;
  return viewers_.load() > 0 ? Watch::kWatched : Watch::kNobody;
}

void WebPage::resultsLoop(std::stop_token stop) {
  const service::ResultComponents only{
      .markers = true, .segments = true, .oneshot = false, .cameras = false};
  while (!stop.stop_requested()) {
    const Watch w = awaitViewers();
    if (w == Watch::kStopping) return;
    if (w == Watch::kNobody) continue;
    auto sub = rig_.results().subscribe(8);
    auto sent = Clock::now() - std::chrono::seconds(1);
    while (!stop.stop_requested() && viewers_.load() > 0) {
      ResultPtr r;
      if (!sub->pop(&r, std::chrono::milliseconds(200)) || !r || !r->markers) continue;
      if (Clock::now() - sent < std::chrono::milliseconds(500)) continue;
      sent = Clock::now();
      v1::FrameSetResult m;
      service::encodeResult(*r, rig_.cameraNames(), only, &m);
      std::string json = toJson(m);
      MutexLock lock(status_mutex_);
      markers_json_ = std::move(json);
      ++markers_version_;
    }
    rig_.results().unsubscribe(sub);
  }
}

void WebPage::statusLoop(std::stop_token stop) {
  const auto period = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(1.0 / options_.status_hz));
  auto next = Clock::now();
  while (!stop.stop_requested()) {
    // Nobody watching: no Status taken.
    const Watch w = awaitViewers();
    if (w == Watch::kStopping) return;
    if (w == Watch::kNobody) continue;
    std::string json;
    try {
      json = toJson(rig_.status());
    } catch (const std::exception& e) {
      spdlog::warn("web: no status: {}", e.what());
    }
    if (!json.empty()) {
      MutexLock lock(status_mutex_);
      status_json_ = std::move(json);
      ++status_version_;
    }
    status_changed_.notify_all();
    next += period;
    const auto now = Clock::now();
    if (next < now) next = now;
    std::this_thread::sleep_until(next);
  }
}

}  // namespace handscan::web
