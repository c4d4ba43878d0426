// The command lines as a user meets them: bad options get exit status 2 and one message that
// names the option and the value as given (no CLI11 range up to DBL_MAX, no silent fallback).
#include <arpa/inet.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <ifaddrs.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>
#include <yaml-cpp/yaml.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "drivers/trigger/wire_trigger_line.h"
#include "tests/support/run_command.h"
#include "tests/support/temp_dir.h"

namespace handscan {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using ::testing::HasSubstr;
using ::testing::Not;

struct Outcome {
  int status = -1;
  std::string err;
};

Outcome run(const std::string& cmd) {
  const fs::path err = fs::temp_directory_path() / ("cli_test_" + std::to_string(::getpid()));
  const int s = std::system((cmd + " >/dev/null 2>" + err.string()).c_str());
  std::ifstream f(err);
  std::stringstream ss;
  ss << f.rdbuf();
  fs::remove(err);
  return {WIFEXITED(s) ? WEXITSTATUS(s) : -1, ss.str()};
}

using testing::Printed;
using testing::readAll;

// Runs `cmd` with stdout and stderr each kept.
Printed runKeepingStdout(const std::string& cmd) {
  return testing::run(cmd);
}

using testing::TempDir;

const std::string kDaemon = std::string(HANDSCAND_PATH) + " --config " + HANDSCAN_SOURCE_DIR +
                            "/deploy/sim-rig.yaml --session x ";
const std::string kTool = HANDSCAN_PATH;

TEST(CommandLine, ANegativeFrameCountIsRefusedNotRunForever) {
  const Outcome r = run(kDaemon + "--frames -5 --rate 10");
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("--frames: expected a whole number >= 0 (got '-5')"));
}

TEST(CommandLine, AZeroRateSaysSoWithoutA300DigitRange) {
  for (const std::string& cmd :
       {kDaemon + "--frames 5 --rate 0", kTool + " bench capture --rate 0 --seconds 1"}) {
    const Outcome r = run(cmd);
    EXPECT_EQ(r.status, 2) << cmd;
    EXPECT_THAT(r.err, HasSubstr("--rate: expected a number > 0 (got '0')")) << cmd;
    EXPECT_THAT(r.err, Not(HasSubstr("1797693"))) << cmd;
  }
}

TEST(CommandLine, UsageErrorsExitWithTwo) {
  EXPECT_EQ(run(kDaemon + "--no-such-option").status, 2);
  EXPECT_EQ(run(kTool + " --no-such-option").status, 2);
  EXPECT_EQ(run(kTool + " process /nonexistent --out /tmp/x").status, 2);
}

TEST(CommandLine, SimGenerateNamesABadPresetOrEffectAndWritesNothing) {
  const TempDir dir("cli_test_preset");
  const std::string out = " --out " + (dir / "clip").string();
  const struct {
    std::string args, message;
  } cases[] = {
      {" --preset blurry", "--preset: expected ideal or realistic, got 'blurry'"},
      {" --effects fog", "--effects: unknown effect 'fog' (one of: albedo"},
      {" --disable ''", "--disable: unknown effect ''"},
      {" --target charuco --effects scatter",
       "--target charuco: 'scatter' does not apply to a calibration board"},
      {" --target charuco --effects surface",
       "--target charuco: 'surface' does not apply to a calibration board"},
  };
  for (const auto& c : cases) {
    const Outcome r = run(kTool + " sim generate" + out + c.args);
    EXPECT_EQ(r.status, 2) << c.args;
    EXPECT_THAT(r.err, HasSubstr(c.message)) << c.args;
    EXPECT_FALSE(fs::exists(dir / "clip")) << c.args;
  }
}

TEST(CommandLine, SessionListShowsEverySessionOfARootAndWhyAManifestIsUnreadable) {
  const TempDir dir("cli_test_list");
  fs::create_directories(dir / "sessions" / "done");
  fs::create_directories(dir / "sessions" / "broken");
  fs::create_directories(dir / "sessions" / "bare");
  std::ofstream(dir / "sessions" / "done" / "manifest.json")
      << R"({"state": "finished", "started_by": "bob", "frame_sets": {"complete": 7, "partial": 1}})";
  std::ofstream(dir / "sessions" / "broken" / "manifest.json") << "{not json";
  const Printed p = runKeepingStdout(kTool + " session list --json " + dir.path().string());
  ASSERT_EQ(p.status, 0) << p.err;
  const auto j = nlohmann::json::parse(p.out);
  ASSERT_EQ(j.size(), 3u) << p.out;
  EXPECT_EQ(j[0]["name"], "bare");
  EXPECT_EQ(j[0]["error"], "no manifest.json");
  EXPECT_EQ(j[1]["name"], "broken");
  EXPECT_THAT(j[1]["error"].get<std::string>(), HasSubstr("manifest.json: unreadable"));
  EXPECT_EQ(j[2]["state"], "finished");
  EXPECT_EQ(j[2]["started_by"], "bob");
  EXPECT_EQ(j[2]["frame_sets"]["complete"], 7);
  const Printed t = runKeepingStdout(kTool + " session list " + dir.path().string());
  EXPECT_EQ(t.status, 0);
  EXPECT_THAT(t.out, HasSubstr("started by bob complete 7 partial 1"));
  EXPECT_EQ(run(kTool + " session list " + (dir / "nothing").string()).status, 2);
}

TEST(Handscand, ExitsTwoOnABadConfigNamingTheKey) {
  const TempDir dir("cli_test_cfg");
  std::ofstream(dir / "bad.yaml") << "cameras:\n  - {name: a, exposure_us: -3}\n";
  const Outcome r = run(std::string(HANDSCAND_PATH) + " --config " + (dir / "bad.yaml").string() +
                        " --session x");
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("cameras[0].exposure_us: must be 1..1e+06 us (got -3)"));
}

TEST(CommandLine, BenchCaptureRefusesATypoInAStageAndAZeroHertzSweepStep) {
  Outcome r = run(kTool + " bench capture --stages marker --seconds 1");
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("--stages: marker not in {frame-stats,markers,oneshot}"));
  r = run(kTool + " bench capture --sweep 0,10 --seconds 1");
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("--sweep: expected a number > 0 (got '0')"));
}

TEST(CommandLine, AContactSheetTileOfZeroIsRefusedBeforeOpenCVSeesIt) {
  const Outcome r =
      run(kTool + " sim contact-sheet " + HANDSCAN_SOURCE_DIR + " --tile 0 --out x.png");
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("--tile"));
  EXPECT_THAT(r.err, Not(HasSubstr("Assertion")));
}

TEST(CommandLine, ProcessRefusesANegativeSetCount) {
  const Outcome r = run(kTool + " process " + HANDSCAN_SOURCE_DIR + " --out /tmp/x --poses -3");
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("got '-3'"));
}

TEST(CommandLine, TheDaemonSaysABadCalibrationOnceAndWithoutOpenCVsOwnLines) {
  const fs::path dir = fs::temp_directory_path() / ("cli_test_cfg_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  std::ofstream(dir / "rig.yaml") << "garbage: [\n";
  std::ofstream(dir / "handscand.yaml")
      << "calibration: rig.yaml\nhand_model: rig.yaml\nstorage: {root: " << dir.string()
      << "}\npipeline: {stages: [markers]}\nsim: {width: 64, height: 48}\n"
      << "cameras:\n  - {name: cam_00, driver: sim, width: 64, height: 48}\n";
  const Outcome r = run(std::string(HANDSCAND_PATH) + " --config " +
                        (dir / "handscand.yaml").string() + " --session s --frames 2 --rate 5");
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.err, HasSubstr("pipeline.stages: markers: " + (dir / "rig.yaml").string()));
  EXPECT_THAT(r.err, Not(HasSubstr("persistence.cpp")));
  const size_t first = r.err.find("rig.yaml: ");
  EXPECT_EQ(r.err.find("rig.yaml: ", first + 1), std::string::npos) << "said once:\n" << r.err;
  fs::remove_all(dir);
}

TEST(CommandLine, BenchCaptureWithJsonPrintsOneJsonDocumentAndNothingElse) {
  const fs::path out = fs::temp_directory_path() / ("cli_test_json_" + std::to_string(::getpid()));
  const int s =
      std::system((kTool + " bench capture --cameras 2 --width 64 --height 48 --rate 20 " +
                   "--seconds 0.5 --json > " + out.string() + " 2>/dev/null")
                      .c_str());
  EXPECT_EQ(WEXITSTATUS(s), 0);
  std::ifstream f(out);
  std::stringstream ss;
  ss << f.rdbuf();
  fs::remove(out);
  const std::string text = ss.str();
  ASSERT_FALSE(text.empty());
  EXPECT_EQ(text.front(), '{') << text;
  EXPECT_THAT(text, Not(HasSubstr("[info]"))) << "logs belong on stderr";
  EXPECT_EQ(text.find_last_not_of(" \n"), text.rfind('}')) << text;
}

// The smallest clip the tests need: one pose, three 160x120 cameras, the coarsest mesh, the
// ideal preset.
const std::string kTinyClip =
    " --poses 1 --width 160 --height 120 --cameras 3 --detail 1 --no-surface --preset ideal";

TEST(CommandLine, SimGenerateWithJsonPrintsTheClipSummaryAsOneJsonDocument) {
  const TempDir dir("cli_test_sim_generate");
  const fs::path clip = dir.path() / "clip";
  const Printed r =
      runKeepingStdout(kTool + " sim generate --out " + clip.string() + kTinyClip + " --json");
  ASSERT_EQ(r.status, 0) << r.err;
  json j;
  ASSERT_NO_THROW(j = json::parse(r.out)) << "stdout is not one JSON document:\n" << r.out;
  EXPECT_EQ(j.at("clip"), clip.string());
  EXPECT_EQ(j.at("poses"), 1);
  EXPECT_EQ(j.at("cameras"), 3);
  EXPECT_EQ(j.at("width"), 160);
  EXPECT_EQ(j.at("height"), 120);
  EXPECT_EQ(j.at("pixel_format"), "BayerRG8");
  EXPECT_GT(j.at("markers").get<int>(), 0);
  EXPECT_GT(j.at("files").get<int>(), 0);
  for (const char* key :
       {"motion", "seed", "scanners", "triangles", "max_deform_mm", "rays", "seconds"})
    EXPECT_TRUE(j.contains(key)) << key;
  EXPECT_TRUE(fs::exists(clip / "clip.yaml"));
  EXPECT_THAT(r.err, HasSubstr("rendered pose 1/1")) << "progress belongs on stderr";
}

// New clips are realistic unless told; a calibration clip is ideal unless told, and on
// `realistic` takes the models that apply to a board held still, recording which.
TEST(CommandLine, SimGenerateRecordsItsPresetAndACalibrationClipTheBoardsModels) {
  const TempDir dir("cli_test_sim_presets");
  const fs::path hand = dir.path() / "hand", board = dir.path() / "board",
                 plain = dir.path() / "plain";
  ASSERT_EQ(run(kTool + " sim generate --out " + hand.string() +
                " --poses 1 --width 160 --height 120 --cameras 3 --detail 1 --no-surface")
                .status,
            0);
  const YAML::Node h = YAML::LoadFile((hand / "clip.yaml").string());
  EXPECT_EQ(h["preset"].as<std::string>(), "realistic");
  for (const char* m :
       {"lens", "scatter", "sensor", "projection", "room", "motion_blur", "deformation", "surface"})
    EXPECT_TRUE(h["models"][m].IsMap()) << m;
  const std::string charuco =
      " sim generate --target charuco --cameras 2 --width 320 --height 240 "
      "--poses 2 --projector-poses 1 --out ";
  ASSERT_EQ(run(kTool + charuco + board.string() + " --preset realistic").status, 0);
  const YAML::Node b = YAML::LoadFile((board / "clip.yaml").string());
  for (const char* m : {"lens", "sensor", "projection"})
    EXPECT_TRUE(b["models"][m].IsMap()) << m;
  for (const char* m : {"scatter", "room", "motion_blur", "deformation", "surface"})
    EXPECT_TRUE(b["models"][m].IsNull()) << m << ": not a board's";
  ASSERT_EQ(run(kTool + charuco + plain.string()).status, 0);
  const YAML::Node c = YAML::LoadFile((plain / "clip.yaml").string());
  for (const auto& m : c["models"])
    EXPECT_TRUE(m.second.IsNull()) << m.first.as<std::string>() << ": the ideal preset has none";
}

// A damaged clip is said, file by file, and the exit status is 1: a missing or truncated PNG, a
// frame of another size than rig.yaml gives, a rig.yaml width no camera has (issue 21).
TEST(CommandLine, ExportAndProcessOfADamagedClipSayWhatIsWrongAndExitOne) {
  const TempDir dir("cli_test_damaged_clip");
  const fs::path clip = dir.path() / "clip";
  ASSERT_EQ(run(kTool + " sim generate --out " + clip.string() + kTinyClip).status, 0);
  const fs::path pose = clip / "frames" / "pose_0000";
  ASSERT_EQ(run(kTool + " export " + clip.string() + " --frames png --out " +
                (dir.path() / "ok").string())
                .status,
            0)
      << "the intact clip exports";
  const std::string cam0 = (pose / "cam_00.png").string(), cam1 = (pose / "cam_01.png").string(),
                    cam2 = (pose / "cam_02.png").string();
  const std::string png = readAll(cam1);
  fs::remove(cam0);                                                       // missing
  std::ofstream(cam1, std::ios::trunc) << png.substr(0, png.size() / 2);  // truncated
  ASSERT_EQ(run("cp " + cam2 + " " + cam2 + ".keep").status, 0);
  // cam_02 as a 320x240 PNG (a valid image of the wrong size).
  const std::string convert =
      "/usr/bin/python3 -c \"import numpy,sys;"
      "from PIL import Image;Image.fromarray(numpy.zeros((240,320),"
      "numpy.uint8)).save(sys.argv[1])\" " +
      cam2;
  if (run(convert).status != 0) GTEST_SKIP() << "needs python3-pil and numpy";
  for (const char* cmd : {"export", "process"}) {
    const fs::path out = dir.path() / (std::string(cmd) + "_out");
    const Printed r = runKeepingStdout(
        kTool + " " + cmd + " " + clip.string() + " --out " + out.string() +
        (std::string(cmd) == "process" ? " --no-truth --no-oneshot" : " --frames png"));
    EXPECT_EQ(r.status, 1) << cmd << "\n" << r.err;
    EXPECT_THAT(r.err, HasSubstr("cam_00.png: missing")) << cmd;
    EXPECT_THAT(r.err, HasSubstr("cam_01.png: not a readable PNG")) << cmd;
    EXPECT_THAT(r.err, HasSubstr("cam_02.png: 320x240 where rig.yaml gives cam_02 160x120")) << cmd;
    EXPECT_THAT(r.err, HasSubstr("the recording is incomplete")) << cmd;
  }
  // rig.yaml with a width no camera has is refused by the field before any image is made.
  const std::string rig = readAll(clip / "rig.yaml");
  const size_t at = rig.find("width: 160");
  ASSERT_NE(at, std::string::npos);
  std::ofstream(clip / "rig.yaml", std::ios::trunc)
      << rig.substr(0, at) << "width: 64000" << rig.substr(at + 10);
  const Printed r = runKeepingStdout(kTool + " export " + clip.string() + " --frames png --out " +
                                     (dir.path() / "wide").string());
  EXPECT_NE(r.status, 0);
  EXPECT_THAT(r.err, HasSubstr("width: must be at most 16384, got 64000"));
}

TEST(CommandLine, SimContactSheetWithJsonPrintsTheSheetAsOneJsonDocument) {
  const TempDir dir("cli_test_contact_sheet");
  const fs::path clip = dir.path() / "clip", png = dir.path() / "sheet.png";
  ASSERT_EQ(runKeepingStdout(kTool + " sim generate --out " + clip.string() + kTinyClip).status, 0);
  const Printed r = runKeepingStdout(kTool + " sim contact-sheet " + clip.string() +
                                     " --tile 64 --out " + png.string() + " --json");
  ASSERT_EQ(r.status, 0) << r.err;
  json j;
  ASSERT_NO_THROW(j = json::parse(r.out)) << "stdout is not one JSON document:\n" << r.out;
  EXPECT_EQ(j.at("output"), png.string());
  EXPECT_EQ(j.at("clip"), clip.string());
  EXPECT_EQ(j.at("pose"), 0);
  EXPECT_EQ(j.at("views"), 3);
  EXPECT_EQ(j.at("tile_width"), 64);
  EXPECT_TRUE(fs::exists(png));
}

bool onAnInterface(const std::string& address) {
  ifaddrs* list = nullptr;
  if (getifaddrs(&list) != 0) return false;
  bool found = false;
  for (ifaddrs* i = list; i && !found; i = i->ifa_next) {
    if (!i->ifa_addr || i->ifa_addr->sa_family != AF_INET) continue;
    char buf[INET_ADDRSTRLEN];
    inet_ntop(AF_INET, &reinterpret_cast<sockaddr_in*>(i->ifa_addr)->sin_addr, buf, sizeof buf);
    found = address == buf;
  }
  freeifaddrs(list);
  return found;
}

// Reads one line from `fd` (without its newline), or what came before EOF or `timeout`.
std::string readLine(int fd, std::chrono::milliseconds timeout) {
  std::string line;
  const auto end = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < end) {
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, 100) <= 0) continue;
    char c;
    if (::read(fd, &c, 1) != 1 || c == '\n') break;
    line += c;
  }
  return line;
}

void sendPulse(const fs::path& socket_path, uint64_t seq) {
  const int fd = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  std::strncpy(addr.sun_path, socket_path.c_str(), sizeof addr.sun_path - 1);
  WirePulse w;
  w.seq = seq;
  ::sendto(fd, &w, sizeof w, 0, reinterpret_cast<sockaddr*>(&addr), sizeof addr);
  ::close(fd);
}

// A child process, killed if the test leaves early.
struct Child {
  pid_t pid = -1;
  ~Child() {
    if (pid <= 0) return;
    kill(pid, SIGKILL);
    waitpid(pid, nullptr, 0);
  }
  int wait() {
    int status = 0;
    waitpid(pid, &status, 0);
    pid = -1;
    return status;
  }
};

// Needs Aravis (the simrig is built with it) and root, for simrig to add the camera's loopback
// address, or the address already on an interface. What simrig added, it removes when stopped.
TEST(CommandLine, SimrigWithJsonPrintsOneLineWhenUpAndOneWithItsCountersWhenStopped) {
  if (runKeepingStdout(kTool + " simrig --help").status != 0)
    GTEST_SKIP() << "handscan built without Aravis: no simrig";
  const std::string address = "127.0.0.250";
  const bool there_before = onAnInterface(address);
  if (!there_before && geteuid() != 0)
    GTEST_SKIP() << address << " is not on an interface and only root can add it (ip addr add "
                 << address << "/8 dev lo)";
  const TempDir dir("cli_test_simrig");
  const fs::path clip = dir.path() / "clip", sock = dir.path() / "wire.sock",
                 err = dir.path() / "err";
  ASSERT_EQ(runKeepingStdout(kTool + " sim generate --out " + clip.string() + kTinyClip).status, 0);
  int out[2];
  ASSERT_EQ(::pipe(out), 0);
  const std::vector<std::string> argv = {
      kTool,       "simrig",      "--clip",         clip.string(),
      "--cameras", "1",           "--base-address", address,
      "--socket",  sock.string(), "--poses",        "1",
      "--poll-hz", "50",          "--no-realtime",  "--json"};
  Child child;
  child.pid = fork();
  if (child.pid == 0) {
    dup2(out[1], 1);
    if (FILE* f = std::fopen(err.c_str(), "w")) dup2(fileno(f), 2);
    ::close(out[0]);
    ::close(out[1]);
    testing::execArgv(argv);
  }
  ::close(out[1]);
  const std::string up = readLine(out[0], std::chrono::seconds(30));
  json ready;
  EXPECT_NO_THROW(ready = json::parse(up)) << "first line: " << up << "\n" << readAll(err);
  if (ready.is_object()) {
    EXPECT_EQ(ready.value("event", ""), "ready");
    EXPECT_EQ(ready.at("cameras"),
              json::parse(R"([{"address": ")" + address + R"(", "serial": "SIMRIG0"}])"));
    EXPECT_EQ(ready.at("trigger_socket"), sock.string());
    EXPECT_TRUE(ready.contains("realtime"));
    sendPulse(sock, 0);
    sendPulse(sock, 1);
    // simrig looks at the wire every 10 ms; let it take both pulses before it is stopped.
    std::this_thread::sleep_for(std::chrono::seconds(1));
  }
  kill(child.pid, SIGTERM);
  std::vector<std::string> rest;
  for (std::string l = readLine(out[0], std::chrono::seconds(10)); !l.empty();
       l = readLine(out[0], std::chrono::seconds(10)))
    rest.push_back(l);
  ::close(out[0]);
  const int status = child.wait();
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << readAll(err);
  if (!there_before) {
    EXPECT_FALSE(onAnInterface(address)) << "simrig left the address it added on lo";
  }
  ASSERT_EQ(rest.size(), 1u) << "one JSON line after the first, and nothing else";
  json stopped;
  ASSERT_NO_THROW(stopped = json::parse(rest[0])) << rest[0];
  EXPECT_EQ(stopped.value("event", ""), "stopped");
  EXPECT_EQ(stopped.at("pulses"), 2);
  EXPECT_TRUE(stopped.contains("camera_pulses_late"));
  EXPECT_TRUE(stopped.contains("camera_pulses_dropped"));
}

}  // namespace
}  // namespace handscan
