// The rig's web page (docs/web.md): handscand's Status, the cameras' previews and the operator's
// controls in a browser, served over cpp-httplib at service.web (HOST:PORT, --web).
//
// * Loopback addresses may serve plain HTTP; any other address needs service.tls (HTTPS) and
//   service.tokens, or the daemon refuses to start (checkWebAddress).
// * With tokens, a sign-in page takes a viewer's or operator's token and sets an HttpOnly,
//   SameSite=Strict session cookie (Secure under TLS); no token ever goes in a URL. After 5 wrong
//   tokens from an address each sign-in from it waits 2 s (web_auth.h). Without tokens (loopback
//   only) every visitor is an operator named "web".
// * Read-only for viewers. An operator's POSTs to /api/control/* go through the same
//   RigController calls (and control hold) as gRPC, each with the session's CSRF token in
//   X-CSRF-Token.
// * Never costs capture: one thread takes the Status at 5 Hz while anyone watches and every
//   event stream sends the newest (a slow viewer skips updates, counted in drops.subscriber);
//   while anyone watches, the page is one more subscriber of the results (a queue of 8 that
//   drops its oldest, counted in drops.subscriber) whose newest markers go to every stream;
//   a camera's preview is encoded at most once per refresh whatever the number of viewers; at
//   most max_viewers event streams at once (503 beyond).
#pragma once

#include <atomic>
#include <condition_variable>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "core/mutex.h"
#include "daemon/service/tokens.h"
#include "daemon/web/web_auth.h"

namespace httplib {
class Server;
struct Request;
struct Response;
}  // namespace httplib

namespace handscan::service {
class RigController;
}

namespace handscan::web {

struct WebOptions {
  std::string host = "127.0.0.1";
  int port = 0;                             // 0: any free port (see WebPage::port)
  std::filesystem::path tls_cert, tls_key;  // both set: HTTPS
  std::filesystem::path tokens;             // set: sign-in required (the table: TokenSource)
  int max_viewers = 48;                     // event streams at once
  double status_hz = 5;                     // Status updates per second on the event streams
  double thumb_refresh_s = 0.4;             // a camera's thumbnail is re-encoded at most this often
  int thumb_width = 160;
};

// Throws ConfigError "service.web: ..." when `host` is not a loopback address and TLS or tokens
// are missing.
void checkWebAddress(const WebOptions& options);

// True for 127.0.0.0/8, ::1 and localhost.
bool isLoopbackHost(const std::string& host);

// \context Construct and destroy from one thread; port() and url() are \threadsafe. Serves
// from its own threads from construction to destruction.
class WebPage {
 public:
  // The tokens in force, null without service.tokens: the gRPC service's table
  // (GrpcServer::tokens), so that both read, reload and revoke the same tokens. \threadsafe
  using TokenSource = std::function<std::shared_ptr<const service::TokenTable>()>;

  // Listens at once. Throws ConfigError naming service.web (address, TLS files).
  WebPage(service::RigController& rig, WebOptions options, TokenSource tokens);
  ~WebPage();
  WebPage(const WebPage&) = delete;
  WebPage& operator=(const WebPage&) = delete;

  int port() const { return port_; }
  std::string url() const;

 private:
  struct Preview;
  // Who sends this Cookie header; sessions opened with a token that is no longer in force end.
  std::optional<SignedIn> who(const std::string& cookie_header);
  bool authorised(const httplib::Request& req, httplib::Response& res, SignedIn* out);
  bool mayControl(const httplib::Request& req, httplib::Response& res, SignedIn* out);
  void routes();
  // Waits up to half a second for an event stream to be open.
  enum class Watch { kWatched, kNobody, kStopping };
  Watch awaitViewers();
  void statusLoop(std::stop_token stop);
  void resultsLoop(std::stop_token stop);
  void servePreview(size_t camera, bool full, httplib::Response& res);

  service::RigController& rig_;
  const WebOptions options_;
  const bool tls_;
  std::unique_ptr<httplib::Server> server_;
  int port_ = -1;

  const TokenSource tokens_;
  const std::string open_csrf_;  // without tokens: the one CSRF token of every visitor
  WebSessions sessions_;
  SignInBrake brake_;

  // The newest Status as JSON, shared by every event stream.
  Mutex status_mutex_;
  std::condition_variable status_changed_;
  std::string status_json_ ABSL_GUARDED_BY(status_mutex_);
  uint64_t status_version_ ABSL_GUARDED_BY(status_mutex_) = 0;
  bool stopping_ ABSL_GUARDED_BY(status_mutex_) = false;
  // The newest set's markers and segment frames (at most 2 a second), for the 3-D view.
  std::string markers_json_ ABSL_GUARDED_BY(status_mutex_);
  uint64_t markers_version_ ABSL_GUARDED_BY(status_mutex_) = 0;
  std::atomic<int> viewers_{0};
  Mutex mesh_mutex_;  // the newest fused one-shot mesh, taken at most every 2 s
  std::string mesh_ply_ ABSL_GUARDED_BY(mesh_mutex_);
  std::chrono::steady_clock::time_point mesh_taken_ ABSL_GUARDED_BY(mesh_mutex_);

  std::vector<std::unique_ptr<Preview>> thumbs_, fulls_;

  std::atomic<bool> served_{false};
  std::thread listener_;
  std::jthread status_thread_, results_thread_;
};

}  // namespace handscan::web
