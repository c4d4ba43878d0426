// The capture path over the real GigE Vision protocol on loopback: `handscan simrig` hosting
// Aravis fake cameras (wire trigger), and stock `arv-fake-gv-camera-0.8` processes (software
// trigger). Skips, saying why, where loopback addresses cannot be added.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <thread>

#include "daemon/daemon_config.h"
#include "daemon/rig_factory.h"
#include "daemon/session.h"
#include "simulator/clip.h"
#include "simulator/gige/fake_gige_host.h"
#include "tests/support/run_command.h"

namespace handscan {
namespace {

namespace fs = std::filesystem;

pid_t spawn(const std::vector<std::string>& argv, const fs::path& log) {
  const pid_t pid = fork();
  if (pid == 0) {
    FILE* f = std::fopen(log.c_str(), "w");
    if (f) {
      dup2(fileno(f), 1);
      dup2(fileno(f), 2);
    }
    testing::execArgv(argv);
  }
  return pid;
}

void terminate(pid_t pid) {
  if (pid <= 0) return;
  kill(pid, SIGTERM);
  int status;
  for (int i = 0; i < 50; ++i) {
    if (waitpid(pid, &status, WNOHANG) == pid) return;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  kill(pid, SIGKILL);
  waitpid(pid, &status, 0);
}

// Camera processes, ended (SIGTERM) when it goes. Declared before the rig, it outlives it: a
// rig closed after its cameras have gone waits out Aravis's timeouts for each (about 8 s).
struct CameraProcesses {
  std::vector<pid_t> pids;
  CameraProcesses() = default;
  CameraProcesses(const CameraProcesses&) = delete;
  CameraProcesses& operator=(const CameraProcesses&) = delete;
  ~CameraProcesses() {
    for (pid_t p : pids)
      terminate(p);
  }
};

class GigE : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("handscan_gige_" + std::to_string(::getpid()));
    fs::create_directories(dir_);
  }
  void TearDown() override {
    for (const auto& [path, value] : restore_)
      writeSysctl(path, value);
    lo_.reset();
    if (!std::getenv("HANDSCAN_KEEP")) fs::remove_all(dir_);
  }

  static long readSysctl(const fs::path& p) {
    std::ifstream in(p);
    long v = -1;
    in >> v;
    return v;
  }
  static bool writeSysctl(const fs::path& p, long v) {
    std::ofstream out(p);
    out << v << "\n";
    out.close();
    return static_cast<bool>(out);
  }
  // Raises a sysctl to at least `want` for this test (root), restoring it afterwards.
  void atLeast(const std::string& name, long want) {
    const fs::path p = "/proc/sys/net/core/" + name;
    const long old = readSysctl(p);
    if (old >= want || geteuid() != 0) return;
    if (writeSysctl(p, want)) restore_.emplace_back(p, old);
  }

  // Adds the addresses (root) or skips the test with the reason.
  bool addresses(const std::vector<std::string>& want) {
    lo_ = std::make_unique<sim::LoopbackAddresses>(want);  // removed again in TearDown
    if (!lo_->missing().empty()) {
      reason_ = "cannot add loopback camera addresses (needs root): " + lo_->missing().front();
      return false;
    }
    // Frames of 640×480 need more than the default socket buffers (PLATFORM-NOTES.md,
    // docs/capture.md): the receiver's, before Aravis enlarges it at the first packet, and the
    // fake camera's sender, which otherwise blocks mid-frame when loopback falls behind.
    atLeast("rmem_max", 33554432);
    atLeast("rmem_default", 4194304);
    atLeast("wmem_max", 8388608);
    atLeast("wmem_default", 4194304);
    return true;
  }

  // Runs a session; returns the fraction of complete sets. Every frame the cameras completed
  // reaches its set or is counted with its cause: a frame placed in another camera's slot or no
  // set (orphan, duplicate) at most one in `misplace_per`; a frame that came after its set had
  // left (late) or found the assembler's ring full (dropped) — what a stall of this VM's 2
  // shared cores does — at most one in `late_per`.
  double run(DaemonConfig cfg, uint64_t frames, double rate, uint64_t misplace_per,
             uint64_t late_per, std::string* detail) {
    cfg.storage_root = dir_ / "sessions";
    auto rig = buildRig(cfg);
    Session s(cfg, rig.get());
    SessionSpec spec;
    spec.name = "gige";
    spec.frames = frames;
    spec.rate_hz = rate;
    spec.record = std::getenv("HANDSCAN_KEEP") != nullptr;  // keep the session to look at
    s.start(spec);
    s.waitTriggers(static_cast<int64_t>(frames / rate * 1000) + 10000);
    s.stop();
    uint64_t delivered = 0, matched = 0, dropped = 0, malformed = 0;
    for (size_t i = 0; i < rig->cameras.size(); ++i) {
      const CameraCounters& cc = rig->cameras[i]->counters();
      delivered += cc.completed.load();
      dropped += cc.dropped.load();
      malformed += cc.malformed.load();
      matched += s.assembler()->framesMatched(static_cast<int>(i));
    }
    const AssemblerCounters& a = s.assembler()->counters();
    // simrig primes each camera with one frame before the first pulse, which the daemon drops.
    delivered -= std::min(delivered, a.frames_before_start.load());
    const uint64_t late = a.frames_late.load(), orphan = a.frames_orphan.load(),
                   duplicate = a.frames_duplicate.load();
    EXPECT_EQ(delivered - matched, late + orphan + duplicate + dropped + malformed)
        << "frames the cameras delivered, not placed and not counted with a cause";
    EXPECT_LE(orphan + duplicate, misplace_per ? delivered / misplace_per : 0)
        << "frames placed in no set or in another frame's";
    EXPECT_LE(late + dropped, late_per ? delivered / late_per : 0)
        << "frames that came after their set had left, or found the ring full";
    EXPECT_EQ(malformed, 0u);
    const SessionCounts c = s.counts();
    char buf[384];
    std::snprintf(
        buf, sizeof buf,
        "%llu of %llu sets complete, %llu partial, %llu skipped by the stages; of %llu "
        "frames %llu late, %llu dropped, %llu orphan, %llu duplicate",
        static_cast<unsigned long long>(c.complete), static_cast<unsigned long long>(c.pulses),
        static_cast<unsigned long long>(c.partial), static_cast<unsigned long long>(c.skipped),
        static_cast<unsigned long long>(delivered), static_cast<unsigned long long>(late),
        static_cast<unsigned long long>(dropped), static_cast<unsigned long long>(orphan),
        static_cast<unsigned long long>(duplicate));
    *detail = buf;
    return c.pulses ? static_cast<double>(c.complete) / static_cast<double>(c.pulses) : 0;
  }

  fs::path dir_;
  std::string reason_;
  std::vector<std::pair<fs::path, long>> restore_;
  std::unique_ptr<sim::LoopbackAddresses> lo_;
};

CameraEntry aravisCamera(const std::string& name, const std::string& address) {
  CameraEntry e;
  e.driver = "aravis";
  e.config.name = name;
  e.config.id = address;
  e.config.width = 640;
  e.config.height = 480;
  e.config.exposure_us = 2000;
  e.config.trigger = TriggerSource::kSoftware;  // fake cameras ignore Line0 (PLATFORM-NOTES.md)
  e.config.packet_socket = false;               // a packet socket receives nothing on loopback
  return e;
}

// The daemon's configuration of software-triggered Aravis cameras <prefix>0, <prefix>1... at
// `addrs`.
DaemonConfig softwareTriggered(const std::vector<std::string>& addrs, const std::string& prefix) {
  DaemonConfig cfg;
  cfg.source = "gige_test";
  cfg.trigger_driver = "software";
  for (size_t i = 0; i < addrs.size(); ++i)
    cfg.cameras.push_back(aravisCamera(prefix + std::to_string(i), addrs[i]));
  return cfg;
}

constexpr const char* kStockCamera = "/usr/bin/arv-fake-gv-camera-0.8";

// Aravis's stock fake camera at `address` with `serial`, its output in `log`.
pid_t stockCamera(const std::string& address, const std::string& serial, const fs::path& log) {
  return spawn({kStockCamera, "-i", address, "-s", serial}, log);
}

TEST_F(GigE, SimrigWithEightFakeCamerasAtTwentyHertz) {
  const auto addrs = sim::loopbackAddresses("127.0.0.2", 8);
  if (!addresses(addrs)) GTEST_SKIP() << reason_;
  sim::ClipOptions o;
  o.out = dir_ / "clip";
  o.cameras = 8;
  o.poses = 2;
  o.width = 640;
  o.height = 480;
  o.surface_truth = false;
  sim::generateClip(o);
  const fs::path sock = dir_ / "wire.sock";
  const pid_t rig =
      spawn({HANDSCAN_PATH, "simrig", "--clip", o.out.string(), "--cameras", "8", "--base-address",
             "127.0.0.2", "--socket", sock.string(), "--poll-hz", "40"},
            dir_ / "simrig.log");
  for (int i = 0; i < 100 && !fs::exists(sock); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  ASSERT_TRUE(fs::exists(sock)) << "simrig did not come up";
  DaemonConfig cfg;
  cfg.source = "gige_test";
  cfg.trigger_driver = "wire";
  cfg.wire_socket = sock.string();
  // The fake cameras start streaming up to ~100 ms after acquisition starts and deliver their
  // first frames in a burst: give them time to settle, and their sets time to fill.
  cfg.arm_ms = 1000;
  cfg.set_timeout_ms = 1000;
  for (int i = 0; i < 8; ++i)
    cfg.cameras.push_back(aravisCamera("cam_0" + std::to_string(i), addrs[i]));
  // The fake camera threads share this VM's 2 cores with the daemon and now and then stall for
  // a slot or two; simrig's latched trigger still answers every pulse with a frame stamped at
  // its pulse (it prints how many it answered late), as a real camera would. Every frame the
  // cameras deliver lands in its own set; one in 400 may come after its set had left when the
  // host stalls for over the 1 s set timeout (seen once in CI, with the tests run two at a time).
  std::string detail;
  const double complete = run(cfg, 200, 20, 0, 400, &detail);
  std::printf("simrig, 8 cameras, wire trigger, 20 Hz: %s (%.1f%%)\n", detail.c_str(),
              100 * complete);
  terminate(rig);
  std::ifstream log(dir_ / "simrig.log");
  for (std::string line; std::getline(log, line);)
    if (line.find("stopped") != std::string::npos) std::printf("%s\n", line.c_str());
  EXPECT_GE(complete, 0.99) << detail;
}

// The suite puts back what it changes: the addresses it added come off `lo` again, and those
// that were there stay.
TEST_F(GigE, LoopbackAddressesAddedAreRemovedAndOthersKept) {
  if (geteuid() != 0) GTEST_SKIP() << "adding loopback addresses needs root";
  const std::string added = "127.0.0.251", kept = "127.0.0.1";
  ASSERT_FALSE(sim::addressOnInterface(added)) << added << " is already on an interface";
  {
    const sim::LoopbackAddresses lo({kept, added});
    ASSERT_TRUE(lo.missing().empty()) << lo.missing().front();
    EXPECT_EQ(lo.added(), std::vector<std::string>{added});
    EXPECT_TRUE(sim::addressOnInterface(added));
  }
  EXPECT_FALSE(sim::addressOnInterface(added)) << "left on lo";
  EXPECT_TRUE(sim::addressOnInterface(kept)) << "removed an address it had not added";
}

TEST_F(GigE, StockFakeCameraProcessesWithSoftwareTrigger) {
  const auto addrs = sim::loopbackAddresses("127.0.0.20", 2);
  if (!addresses(addrs)) GTEST_SKIP() << reason_;
  if (!fs::exists(kStockCamera)) GTEST_SKIP() << "arv-fake-gv-camera-0.8 not installed";
  CameraProcesses cams;
  for (size_t i = 0; i < addrs.size(); ++i)
    cams.pids.push_back(stockCamera(addrs[i], "STOCK" + std::to_string(i),
                                    dir_ / ("fake" + std::to_string(i) + ".log")));
  std::this_thread::sleep_for(std::chrono::seconds(1));
  const DaemonConfig cfg = softwareTriggered(addrs, "stock_");
  // The stock camera stamps a frame when it gets round to a trigger (up to a slot late), so a
  // rare frame can be misplaced: at most 1 in 200.
  std::string detail;
  const double complete = run(cfg, 40, 8, 200, 200, &detail);
  std::printf("stock fake cameras, software trigger, 8 Hz: %s (%.1f%%)\n", detail.c_str(),
              100 * complete);
  EXPECT_GE(complete, 0.90) << detail;
}

// Packet loss injected at a known ratio (the stock fake camera's --gvsp-lost-ratio drops each
// stream packet independently) is counted as it happened: the packets missing are
// Binomial(packets sent, ratio), every frame that did not complete is counted under exactly one
// cause, and the complete ones are Binomial(frames, (1 - ratio)^packets per frame). The stock
// camera answers no resend request, so what Aravis asks for again never comes.
//
// What the camera sent is what its own log says it sent ("Send frame", at -d stream-thread),
// not the pulses: it keeps a software trigger in one register that it polls every 40 ms, so
// two triggers that come while it is held off the CPU give one frame. A loaded fresh clone's
// make test saw 198 and 199 of 200 frames that way; which side lost them could not be told
// until the camera said what it sent.
TEST_F(GigE, PacketLossAtOneAndFivePercentIsCountedWithinItsStatisticalBound) {
  const auto addrs = sim::loopbackAddresses("127.0.0.40", 2);
  if (!addresses(addrs)) GTEST_SKIP() << reason_;
  if (!fs::exists(kStockCamera)) GTEST_SKIP() << "arv-fake-gv-camera-0.8 not installed";
  const double ratios[] = {0.01, 0.05};
  std::vector<pid_t> cams;
  for (size_t i = 0; i < addrs.size(); ++i)
    cams.push_back(
        spawn({kStockCamera, "-i", addrs[i], "-s", "LOSSY" + std::to_string(i), "-r",
               std::to_string(static_cast<int>(ratios[i] * 1000)), "-d", "stream-thread"},
              dir_ / ("lossy" + std::to_string(i) + ".log")));
  std::this_thread::sleep_for(std::chrono::seconds(1));
  DaemonConfig cfg = softwareTriggered(addrs, "lossy_");
  // 160×120 Mono8 in 1500-byte packets: 19200 bytes in blocks of 1500 - 20 (IP) - 8 (UDP) -
  // 8 (GVSP) = 1464, 14 data packets, plus the leader and the trailer.
  constexpr uint64_t kPacketsPerFrame = (19200 + 1463) / 1464 + 2;
  for (auto& c : cfg.cameras) {
    c.config.width = 160;
    c.config.height = 120;
    c.config.pixel_format = PixelFormat::kMono8;
    c.config.packet_size = 1500;
  }
  cfg.storage_root = dir_ / "sessions";
  auto rig = buildRig(cfg);
  Session s(cfg, rig.get());
  SessionSpec spec;
  spec.name = "lossy";
  spec.frames = 200;
  spec.rate_hz = 10;
  spec.record = false;
  s.start(spec);
  s.waitTriggers(40000);
  s.stop();
  // The cameras end before the counters and their logs are read. The rig, closed after them,
  // then waits out Aravis's timeouts (8 s).
  for (pid_t p : cams)
    terminate(p);
  const uint64_t pulses = s.counts().pulses;
  ASSERT_EQ(pulses, 200u);
  for (size_t i = 0; i < addrs.size(); ++i) {
    const double p = ratios[i];
    const CameraCounts k = read(rig->cameras[i]->counters());
    const uint64_t began = k.completed + k.framesLost();
    uint64_t frames = 0;  // what the camera says it sent
    std::ifstream log(dir_ / ("lossy" + std::to_string(i) + ".log"));
    for (std::string line; std::getline(log, line);)
      frames += line.find("Send frame") != std::string::npos;
    std::printf("%.0f%% camera: %llu pulses, %llu frames sent\n", 100 * ratios[i],
                static_cast<unsigned long long>(pulses), static_cast<unsigned long long>(frames));
    EXPECT_LE(frames, pulses);
    // A trigger merged now and then; a camera that stopped answering them is another matter.
    EXPECT_GE(frames, pulses * 95 / 100) << "the camera answered too few triggers";
    const double sent = static_cast<double>(frames * kPacketsPerFrame);
    // Four standard deviations either side: a false alarm about once in 16,000 runs.
    const double mean = sent * p, sd = std::sqrt(sent * p * (1 - p));
    const double q = std::pow(1 - p, static_cast<double>(kPacketsPerFrame));
    const double whole = static_cast<double>(frames) * q,
                 whole_sd = std::sqrt(static_cast<double>(frames) * q * (1 - q));
    std::printf(
        "%.0f%% packets lost: %llu frames, %llu complete (expected %.0f ± %.0f), %llu "
        "incomplete, %llu timed out; packets %llu received, %llu missing (expected %.0f ± %.0f), "
        "%llu asked for again, %llu resent\n",
        100 * p, static_cast<unsigned long long>(frames),
        static_cast<unsigned long long>(k.completed), whole, whole_sd,
        static_cast<unsigned long long>(k.incomplete), static_cast<unsigned long long>(k.timeouts),
        static_cast<unsigned long long>(k.packets_received),
        static_cast<unsigned long long>(k.packets_missing), mean, sd,
        static_cast<unsigned long long>(k.resend_requests),
        static_cast<unsigned long long>(k.packets_resent));
    // Every frame the camera sent is complete or lost under one cause; the last may be cut
    // short by stopping the stream, which counts it under none.
    EXPECT_LE(began, frames);
    EXPECT_GE(began + 1, frames) << "frames the camera sent, not counted";
    EXPECT_NEAR(static_cast<double>(k.packets_missing), mean, 4 * sd);
    EXPECT_NEAR(static_cast<double>(k.completed), whole, 4 * whole_sd + 1);
    // What the link carried plus what it lost is what the camera sent (the last frame aside).
    EXPECT_NEAR(static_cast<double>(k.packets_received + k.packets_missing), sent,
                static_cast<double>(kPacketsPerFrame));
    EXPECT_GT(k.resend_requests, 0u) << "Aravis asks for the missing packets again";
    EXPECT_EQ(k.packets_resent, 0u) << "the stock fake camera resends nothing";
    EXPECT_EQ(k.underruns + k.dropped + k.malformed, 0u);
  }
}

TEST_F(GigE, AStockFakeCameraThatDiesGoesLostAndIsReconnected) {
  const auto addrs = sim::loopbackAddresses("127.0.0.30", 2);
  if (!addresses(addrs)) GTEST_SKIP() << reason_;
  if (!fs::exists(kStockCamera)) GTEST_SKIP() << "arv-fake-gv-camera-0.8 not installed";
  CameraProcesses cams;
  cams.pids = {stockCamera(addrs[0], "DIES0", dir_ / "keep.log"),
               stockCamera(addrs[1], "DIES1", dir_ / "dies.log")};
  std::this_thread::sleep_for(std::chrono::seconds(1));
  DaemonConfig cfg = softwareTriggered(addrs, "cam_");
  cfg.storage_root = dir_ / "sessions";
  auto rig = buildRig(cfg);
  Session s(cfg, rig.get());
  SessionSpec spec;
  spec.name = "dies";
  spec.frames = 0;  // until stopped
  spec.rate_hz = 8;
  spec.record = false;
  s.start(spec);
  auto waitFor = [&](CameraState want, int seconds) {
    for (int i = 0; i < seconds * 10 && rig->cameras[1]->state() != want; ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    return rig->cameras[1]->state() == want;
  };
  std::this_thread::sleep_for(std::chrono::seconds(2));
  terminate(cams.pids[1]);
  cams.pids[1] = -1;
  EXPECT_TRUE(waitFor(CameraState::kLost, 15)) << "the daemon did not notice the camera died";
  const uint64_t partial_while_lost = s.counts().partial;
  cams.pids[1] = stockCamera(addrs[1], "DIES1", dir_ / "back.log");
  EXPECT_TRUE(waitFor(CameraState::kStreaming, 20)) << "not reconnected";
  const uint64_t complete_before = s.counts().complete;
  std::this_thread::sleep_for(std::chrono::seconds(3));
  const SessionCounts end = s.counts();
  s.stop();
  std::printf("camera died and came back: %llu reconnects; %llu sets complete after it\n",
              static_cast<unsigned long long>(rig->cameras[1]->counters().reconnects.load()),
              static_cast<unsigned long long>(end.complete - complete_before));
  EXPECT_GE(rig->cameras[1]->counters().reconnects.load(), 1u);
  EXPECT_GT(partial_while_lost + end.partial, 0u) << "sets without the dead camera are partial";
  EXPECT_GE(end.complete - complete_before, 16u) << "complete again once back (8 Hz, 3 s)";
}

}  // namespace
}  // namespace handscan
