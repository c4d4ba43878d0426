// daemon/ops: the systemd notifications (against a fake NOTIFY_SOCKET), the Prometheus text
// and the metrics page over HTTP.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <httplib.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <regex>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "daemon/ops/metrics_page.h"
#include "daemon/ops/systemd_notify.h"

namespace handscan::ops {
namespace {

namespace fs = std::filesystem;
namespace v1 = handscan::v1;
using ::testing::HasSubstr;
using ::testing::StartsWith;
using namespace std::chrono_literals;

// A datagram socket standing in for systemd's notification socket; NOTIFY_SOCKET points at it
// for the fixture's lifetime.
class FakeNotifySocket {
 public:
  FakeNotifySocket() {
    char tmpl[] = "/tmp/handscan-ops-test-XXXXXX";
    dir_ = mkdtemp(tmpl);
    path_ = dir_ + "/notify";
    fd_ = socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    sockaddr_un addr{};
    addr.sun_family = AF_UNIX;
    std::strncpy(addr.sun_path, path_.c_str(), sizeof(addr.sun_path) - 1);
    if (bind(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0)
      ADD_FAILURE() << "bind " << path_ << ": " << std::strerror(errno);
    setenv("NOTIFY_SOCKET", path_.c_str(), 1);
  }
  ~FakeNotifySocket() {
    unsetenv("NOTIFY_SOCKET");
    unsetenv("WATCHDOG_USEC");
    unsetenv("WATCHDOG_PID");
    close(fd_);
    fs::remove_all(dir_);
  }
  // The next datagram, or "" after `timeout`.
  std::string receive(std::chrono::milliseconds timeout = 1000ms) {
    pollfd p{fd_, POLLIN, 0};
    if (poll(&p, 1, static_cast<int>(timeout.count())) <= 0) return "";
    char buf[4096];
    const ssize_t n = recv(fd_, buf, sizeof buf, 0);
    return n > 0 ? std::string(buf, static_cast<size_t>(n)) : "";
  }
  // Every datagram that arrives within `window`.
  std::vector<std::string> receiveFor(std::chrono::milliseconds window) {
    std::vector<std::string> got;
    const auto end = std::chrono::steady_clock::now() + window;
    for (;;) {
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
          end - std::chrono::steady_clock::now());
      if (left.count() <= 0) break;
      std::string m = receive(left);
      if (!m.empty()) got.push_back(m);
    }
    return got;
  }

 private:
  std::string dir_, path_;
  int fd_ = -1;
};

size_t countOf(const std::vector<std::string>& v, const std::string& s) {
  size_t n = 0;
  for (const auto& m : v)
    n += m == s;
  return n;
}

TEST(SystemdNotifier, OutsideSystemdIsSilentAndHasNoWatchdog) {
  unsetenv("NOTIFY_SOCKET");
  unsetenv("WATCHDOG_USEC");
  SystemdNotifier n;
  EXPECT_FALSE(n.enabled());
  EXPECT_EQ(n.watchdogInterval().count(), 0);
  n.ready("up");  // no socket: a no-op, not an error
  n.watchdog();
  WatchdogFeeder feeder(&n, [] { return true; });
  EXPECT_FALSE(feeder.feeding()) << "no watchdog asked for: no thread";
}

TEST(SystemdNotifier, SendsReadyStatusStoppingAndWatchdogDatagrams) {
  FakeNotifySocket sock;
  SystemdNotifier n;
  ASSERT_TRUE(n.enabled());
  n.ready("39 cameras streaming\nlistening on unix:/run/handscan/handscand.sock");
  EXPECT_EQ(sock.receive(),
            "READY=1\nSTATUS=39 cameras streaming listening on unix:/run/handscan/handscand.sock")
      << "a newline in the status would start a bogus assignment";
  n.status("session s1 running");
  EXPECT_EQ(sock.receive(), "STATUS=session s1 running");
  n.watchdog();
  EXPECT_EQ(sock.receive(), "WATCHDOG=1");
  n.stopping();
  EXPECT_EQ(sock.receive(), "STOPPING=1");
}

TEST(SystemdNotifier, WatchdogIntervalIsSystemdsForThisProcessOnly) {
  FakeNotifySocket sock;
  SystemdNotifier n;
  setenv("WATCHDOG_USEC", "10000000", 1);
  setenv("WATCHDOG_PID", std::to_string(getpid()).c_str(), 1);
  EXPECT_EQ(n.watchdogInterval(), std::chrono::microseconds(10'000'000));
  setenv("WATCHDOG_PID", std::to_string(getpid() + 1).c_str(), 1);
  EXPECT_EQ(n.watchdogInterval().count(), 0) << "another process's watchdog";
}

TEST(WatchdogFeeder, PingsEveryHalfIntervalWhileHealthyThenStopsForGood) {
  FakeNotifySocket sock;
  SystemdNotifier n;
  std::atomic<bool> healthy{true};
  // 100 ms interval: a ping every 50 ms; in 300 ms at least 2 even on a loaded machine.
  WatchdogFeeder feeder(&n, 100ms, [&] { return healthy.load(); });
  EXPECT_TRUE(feeder.feeding());
  const auto first = sock.receiveFor(300ms);
  EXPECT_GE(countOf(first, "WATCHDOG=1"), 2u);

  healthy = false;
  // The feeder notices at its next ping (within 50 ms; 500 ms allowed) and says why.
  const auto deadline = std::chrono::steady_clock::now() + 500ms;
  while (feeder.feeding() && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(5ms);
  EXPECT_FALSE(feeder.feeding());
  const auto after = sock.receiveFor(300ms);
  EXPECT_THAT(after, ::testing::Contains(StartsWith("STATUS=unhealthy")));
  // Drained: nothing more, even though 3 intervals passed.
  const auto later = sock.receiveFor(300ms);
  EXPECT_EQ(countOf(later, "WATCHDOG=1"), 0u);
  const uint64_t pings = feeder.pings();
  std::this_thread::sleep_for(150ms);
  EXPECT_EQ(feeder.pings(), pings);
}

TEST(WatchdogFeeder, StopEndsTheThreadPromptly) {
  FakeNotifySocket sock;
  SystemdNotifier n;
  WatchdogFeeder feeder(&n, 10s, [] { return true; });
  EXPECT_EQ(sock.receive(), "WATCHDOG=1");
  const auto t0 = std::chrono::steady_clock::now();
  feeder.stop();
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 1s) << "stop() must not wait for the 5 s tick";
  EXPECT_FALSE(feeder.feeding());
}

v1::Status filledStatus() {
  v1::Status s;
  s.set_daemon_version("0.1.0");
  s.set_uptime_s(12.5);
  s.set_session_running(true);
  v1::SessionInfo* i = s.mutable_session();
  i->set_name("s1");
  i->set_triggers(300);
  i->set_complete(298);
  i->set_partial(2);
  i->set_recorded(297);
  i->set_store_dropped(3);
  v1::CameraStatus* c = s.add_cameras();
  c->set_name("cam_07");
  c->set_role(v1::CAMERA_ROLE_MARKER);
  c->set_state(v1::CAMERA_STATE_STREAMING);
  c->set_fps(29.5);
  c->set_completed(298);
  c->set_packets_missing(17);
  c = s.add_cameras();
  c->set_name("odd \"cam\" \\ 2\nx");
  c->set_role(v1::CAMERA_ROLE_SCANNER);
  c->set_state(v1::CAMERA_STATE_LOST);
  c->set_reconnects(1);
  v1::Lateness* l = s.mutable_trigger_lateness();
  l->set_count(300);
  l->set_p50_us(34);
  l->set_p99_us(350);
  l->set_max_us(1200);
  s.set_trigger_rate_hz(30);
  v1::StageLatency* st = s.add_stages();
  st->set_stage("markers");
  st->set_count(256);
  st->set_p50_ms(12.5);
  st->set_p99_ms(40);
  v1::StoreStatus* store = s.mutable_store();
  store->set_recording(true);
  store->set_recorded(297);
  store->set_backlog_sets(4);
  store->set_backlog_mb(150.5);
  store->set_mb_per_s(900);
  store->set_compression(1.7);
  v1::StorageRoot* r = store->add_roots();
  r->set_path("/var/lib/handscan");
  r->set_free_gb(512.25);
  v1::Drops* d = s.mutable_drops();
  d->set_camera(5);
  d->set_assembler(2);
  d->set_stage(7);
  d->set_store(3);
  d->set_subscriber(11);
  s.set_subscribers(2);
  s.set_control_holder("operator@ws1");
  return s;
}

struct Sample {
  std::string name;
  std::map<std::string, std::string> labels;  // unescaped
  double value = 0;
};

// Parses `name{a="x",b="y"} value` with the format's escapes; false when malformed.
bool parseSample(const std::string& line, Sample* out) {
  size_t i = 0;
  auto nameChar = [](char c, bool first) {
    return std::isalpha(static_cast<unsigned char>(c)) || c == '_' || c == ':' ||
           (!first && std::isdigit(static_cast<unsigned char>(c)));
  };
  while (i < line.size() && nameChar(line[i], i == 0))
    ++i;
  if (i == 0) return false;
  out->name = line.substr(0, i);
  out->labels.clear();
  if (i < line.size() && line[i] == '{') {
    ++i;
    while (i < line.size() && line[i] != '}') {
      const size_t eq = line.find('=', i);
      if (eq == std::string::npos || eq + 1 >= line.size() || line[eq + 1] != '"') return false;
      const std::string key = line.substr(i, eq - i);
      std::string value;
      size_t j = eq + 2;
      for (; j < line.size() && line[j] != '"'; ++j) {
        if (line[j] == '\\') {
          if (++j >= line.size()) return false;
          if (line[j] == 'n')
            value += '\n';
          else if (line[j] == '\\' || line[j] == '"')
            value += line[j];
          else
            return false;
        } else {
          value += line[j];
        }
      }
      if (j >= line.size()) return false;
      out->labels[key] = value;
      i = j + 1;
      if (i < line.size() && line[i] == ',') ++i;
    }
    if (i >= line.size()) return false;
    ++i;
  }
  if (i >= line.size() || line[i] != ' ') return false;
  const std::string v = line.substr(i + 1);
  char* end = nullptr;
  out->value = std::strtod(v.c_str(), &end);
  return !v.empty() && *end == '\0';
}

struct Page {
  std::vector<Sample> samples;
  std::map<std::string, std::string> types;
};

Page parsePage(const std::string& text) {
  Page p;
  std::set<std::string> helped;
  std::istringstream in(text);
  std::string line;
  const std::regex type_re(
      "# TYPE ([a-zA-Z_:][a-zA-Z0-9_:]*) (counter|gauge|summary|histogram|untyped)");
  const std::regex help_re("# HELP ([a-zA-Z_:][a-zA-Z0-9_:]*) .+");
  while (std::getline(in, line)) {
    std::smatch m;
    if (std::regex_match(line, m, help_re)) {
      EXPECT_TRUE(helped.insert(m[1]).second) << "HELP twice: " << line;
    } else if (std::regex_match(line, m, type_re)) {
      EXPECT_TRUE(helped.count(m[1])) << "TYPE without HELP first: " << line;
      EXPECT_TRUE(p.types.emplace(m[1], m[2]).second) << "TYPE twice: " << line;
    } else {
      Sample s;
      EXPECT_TRUE(parseSample(line, &s)) << "malformed line: '" << line << "'";
      // A summary's _count and _sum belong to its family.
      for (const char* suffix : {"_count", "_sum"}) {
        const size_t n = std::strlen(suffix);
        if (s.name.size() > n && s.name.compare(s.name.size() - n, n, suffix) == 0) {
          const auto base = p.types.find(s.name.substr(0, s.name.size() - n));
          if (base != p.types.end() && base->second == "summary") p.types[s.name] = "summary";
        }
      }
      EXPECT_TRUE(p.types.count(s.name)) << "sample before (or without) its # TYPE: " << line;
      p.samples.push_back(s);
    }
  }
  return p;
}

const Sample* find(const Page& p, const std::string& name,
                   const std::map<std::string, std::string>& labels = {}) {
  for (const Sample& s : p.samples) {
    if (s.name != name) continue;
    bool match = true;
    for (const auto& [k, v] : labels) {
      auto it = s.labels.find(k);
      match = match && it != s.labels.end() && it->second == v;
    }
    if (match) return &s;
  }
  return nullptr;
}

TEST(PrometheusText, EverySampleHasATypeAndUnitsAreSecondsAndBytes) {
  const std::string text = prometheusText(filledStatus());
  ASSERT_FALSE(text.empty());
  EXPECT_EQ(text.back(), '\n') << "the format ends every line, the last one too";
  const Page p = parsePage(text);
  for (const Sample& s : p.samples) {
    EXPECT_THAT(s.name, StartsWith("handscan_"));
    const std::string& type = p.types.at(s.name);
    const bool total = s.name.size() > 6 && s.name.substr(s.name.size() - 6) == "_total";
    EXPECT_EQ(total, type == "counter") << s.name << " is a " << type;
  }
  auto value = [&](const std::string& name, std::map<std::string, std::string> labels = {}) {
    const Sample* s = find(p, name, labels);
    EXPECT_TRUE(s) << "missing " << name;
    return s ? s->value : -1;
  };
  EXPECT_EQ(value("handscan_session_running"), 1);
  EXPECT_EQ(value("handscan_session_triggers_total"), 300);
  EXPECT_EQ(value("handscan_store_recorded_sets_total"), 297);
  EXPECT_EQ(value("handscan_drops_total", {{"cause", "store"}}), 3);
  EXPECT_EQ(value("handscan_drops_total", {{"cause", "subscriber"}}), 11);
  EXPECT_EQ(value("handscan_camera_fps", {{"camera", "cam_07"}, {"role", "marker"}}), 29.5);
  EXPECT_EQ(value("handscan_camera_packets_missing_total", {{"camera", "cam_07"}}), 17);
  EXPECT_EQ(value("handscan_camera_state", {{"camera", "cam_07"}, {"state", "streaming"}}), 1);
  EXPECT_EQ(value("handscan_camera_state", {{"camera", "cam_07"}, {"state", "lost"}}), 0);
  // Within 1 ns / 1 µs: µs and ms become seconds.
  EXPECT_NEAR(value("handscan_trigger_lateness_seconds", {{"quantile", "0.99"}}), 350e-6, 1e-9);
  EXPECT_NEAR(value("handscan_trigger_lateness_seconds", {{"quantile", "1"}}), 1.2e-3, 1e-9);
  EXPECT_NEAR(value("handscan_stage_latency_seconds", {{"stage", "markers"}, {"quantile", "0.5"}}),
              0.0125, 1e-6);
  // Within 1 byte: decimal MB and GB.
  EXPECT_NEAR(value("handscan_store_free_bytes", {{"root", "/var/lib/handscan"}}), 512.25e9, 1);
  EXPECT_NEAR(value("handscan_store_backlog_bytes"), 150.5e6, 1);
  EXPECT_EQ(value("handscan_build_info", {{"version", "0.1.0"}}), 1);
  EXPECT_EQ(value("handscan_control_held"), 1);
}

TEST(PrometheusText, EscapesLabelValues) {
  const std::string text = prometheusText(filledStatus());
  EXPECT_THAT(text, HasSubstr("camera=\"odd \\\"cam\\\" \\\\ 2\\nx\",role=\"scanner\""));
  const Page p = parsePage(text);
  const Sample* s =
      find(p, "handscan_camera_reconnects_total", {{"camera", "odd \"cam\" \\ 2\nx"}});
  ASSERT_TRUE(s) << "the escaped name reads back as the camera's name";
  EXPECT_EQ(s->value, 1);
}

TEST(PrometheusText, AnEmptyStatusIsStillAValidPage) {
  const Page p = parsePage(prometheusText(v1::Status()));
  EXPECT_EQ(find(p, "handscan_session_running")->value, 0);
  EXPECT_FALSE(find(p, "handscan_session_triggers_total")) << "no session yet: no session counters";
  EXPECT_FALSE(find(p, "handscan_camera_fps"));
}

TEST(MetricsPage, ServesTheStatusOnAnEphemeralPort) {
  std::atomic<int> calls{0};
  MetricsPage page("127.0.0.1", 0, [&] {
    ++calls;
    return filledStatus();
  });
  ASSERT_GT(page.port(), 0);
  httplib::Client client("127.0.0.1", page.port());
  client.set_connection_timeout(2);
  client.set_read_timeout(2);
  auto res = client.Get("/metrics");
  ASSERT_TRUE(res) << httplib::to_string(res.error());
  EXPECT_EQ(res->status, 200);
  EXPECT_EQ(res->get_header_value("Content-Type"), kPrometheusContentType);
  EXPECT_EQ(res->body, prometheusText(filledStatus()));
  EXPECT_EQ(calls.load(), 1);
  auto hint = client.Get("/");
  ASSERT_TRUE(hint);
  EXPECT_EQ(hint->status, 200);
  EXPECT_THAT(hint->body, HasSubstr("/metrics"));
  auto missing = client.Get("/nothing");
  ASSERT_TRUE(missing);
  EXPECT_EQ(missing->status, 404);
}

// Prometheus's own checker on the page as served (Debian's prometheus package): quantiles are
// summaries, never gauges, and the lint finds nothing.
TEST(MetricsPage, PromtoolChecksTheServedPageClean) {
  if (::access("/usr/bin/promtool", X_OK) != 0) GTEST_SKIP() << "no promtool (Debian: prometheus)";
  MetricsPage page("127.0.0.1", 0, [] { return filledStatus(); });
  httplib::Client client("127.0.0.1", page.port());
  client.set_read_timeout(5);
  auto res = client.Get("/metrics");
  ASSERT_TRUE(res) << httplib::to_string(res.error());
  const std::string file = ::testing::TempDir() + "metrics_" + std::to_string(::getpid()) + ".txt";
  std::ofstream(file) << res->body;
  FILE* p = ::popen(("/usr/bin/promtool check metrics < " + file + " 2>&1").c_str(), "r");
  ASSERT_TRUE(p);
  std::string said;
  char buf[4096];
  size_t n = 0;
  while ((n = std::fread(buf, 1, sizeof buf, p)) > 0)
    said.append(buf, n);
  const int status = ::pclose(p);
  std::remove(file.c_str());
  EXPECT_EQ(WEXITSTATUS(status), 0) << said;
  EXPECT_EQ(said, "") << "promtool's lint";
}

// httplib gives each connection a thread while it reads: clients that connect and say nothing
// (half-open, a port scan) must not hold the scrapes off.
TEST(MetricsPage, HalfOpenConnectionsDoNotHoldOffAScrape) {
  MetricsPage page("127.0.0.1", 0, [] { return filledStatus(); });
  std::vector<int> idle;
  for (int i = 0; i < 6; ++i) {
    const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(static_cast<uint16_t>(page.port()));
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    ASSERT_EQ(::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
    idle.push_back(fd);
  }
  httplib::Client client("127.0.0.1", page.port());
  client.set_connection_timeout(2);
  client.set_read_timeout(3);
  const auto t0 = std::chrono::steady_clock::now();
  auto res = client.Get("/metrics");
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_TRUE(res) << httplib::to_string(res.error()) << " after " << s << " s";
  EXPECT_EQ(res->status, 200);
  for (int fd : idle)
    ::close(fd);
}

TEST(MetricsPage, AStatusThatThrowsIsA500NotACrash) {
  MetricsPage page("127.0.0.1", 0, []() -> v1::Status { throw std::runtime_error("no session"); });
  httplib::Client client("127.0.0.1", page.port());
  auto res = client.Get("/metrics");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 500);
  EXPECT_THAT(res->body, HasSubstr("no session"));
}

TEST(MetricsPage, APortInUseIsAnErrorNamingTheSettingAndAddress) {
  MetricsPage first("127.0.0.1", 0, [] { return v1::Status(); });
  const std::string where = "127.0.0.1:" + std::to_string(first.port());
  try {
    MetricsPage second("127.0.0.1", first.port(), [] { return v1::Status(); });
    FAIL() << "bound a port already listened on";
  } catch (const std::runtime_error& e) {
    EXPECT_THAT(e.what(), StartsWith("service.metrics: cannot listen on " + where + ": "));
    EXPECT_THAT(e.what(), HasSubstr("in use"));
  }
  try {
    // TEST-NET-1: an address of no interface here.
    MetricsPage bad("192.0.2.1", 9100, [] { return v1::Status(); });
    FAIL() << "bound an address of no interface";
  } catch (const std::runtime_error& e) {
    EXPECT_THAT(e.what(), StartsWith("service.metrics: cannot listen on 192.0.2.1:9100: "));
  }
}

TEST(MetricsPage, StopsPromptlyRightAfterStarting) {
  // The destructor must not hang when it runs before the listener's thread got going.
  const auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < 20; ++i)
    MetricsPage page("127.0.0.1", 0, [] { return v1::Status(); });
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 5s);
}

}  // namespace
}  // namespace handscan::ops
