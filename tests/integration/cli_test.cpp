// The command lines as a user meets them: bad options get exit status 2 and one message that
// names the option and the value as given (no CLI11 range up to DBL_MAX, no silent fallback).
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace handscan {
namespace {

namespace fs = std::filesystem;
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

}  // namespace
}  // namespace handscan
