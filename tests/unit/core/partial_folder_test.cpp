// PartialFolder: an output folder appears only complete, an existing one is kept unless forced,
// and what an interrupted run leaves is cleaned up (by its signal handler, or by the next run).
#include "core/partial_folder.h"

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fstream>
#include <stdexcept>

#include "tests/support/temp_dir.h"

namespace handscan {
namespace {

namespace fs = std::filesystem;

class PartialFolderTest : public ::testing::Test {
 protected:
  static void touch(const fs::path& p, const std::string& text = "x") { std::ofstream(p) << text; }
  static std::string read(const fs::path& p) {
    std::ifstream f(p);
    return {std::istreambuf_iterator<char>(f), {}};
  }
  testing::TempDir tmp_{"handscan_partial"};
  const fs::path& dir_ = tmp_.path();
};

TEST_F(PartialFolderTest, TheOutputAppearsOnlyAtCommit) {
  const fs::path out = dir_ / "out";
  {
    PartialFolder f(out, false);
    EXPECT_EQ(f.path(), PartialFolder::partialPath(out, ::getpid()));
    touch(f.path() / "a.csv");
    EXPECT_FALSE(fs::exists(out));
    f.commit();
  }
  EXPECT_TRUE(fs::exists(out / "a.csv"));
  EXPECT_FALSE(fs::exists(PartialFolder::partialPath(out, ::getpid())));
}

TEST_F(PartialFolderTest, AnExistingOutputIsRefusedUnlessForcedAndKeptUntilTheNewOneIsComplete) {
  const fs::path out = dir_ / "out";
  fs::create_directories(out);
  touch(out / "old.csv", "old");
  try {
    PartialFolder f(out, false);
    ADD_FAILURE() << "an existing --out was not refused";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("--force"), std::string::npos) << e.what();
  }
  EXPECT_EQ(read(out / "old.csv"), "old");
  {
    PartialFolder f(out, true);  // forced, but the run fails before commit: the old one stays
    touch(f.path() / "new.csv");
  }
  EXPECT_EQ(read(out / "old.csv"), "old");
  {
    PartialFolder f(out, true);
    touch(f.path() / "new.csv");
    f.commit();
  }
  EXPECT_FALSE(fs::exists(out / "old.csv")) << "a forced output replaces, never mixes";
  EXPECT_TRUE(fs::exists(out / "new.csv"));
}

TEST_F(PartialFolderTest, ATrailingSlashNamesTheSameFolder) {
  EXPECT_EQ(PartialFolder::partialPath(dir_ / "out/", 7), dir_ / "out.partial-7");
  EXPECT_THROW(PartialFolder(fs::path("."), true), std::invalid_argument);
}

TEST_F(PartialFolderTest, APartialFolderOfADeadProcessGoesAtTheNextRunALiveOneStays) {
  const pid_t child = ::fork();
  if (child == 0) ::_exit(0);
  ASSERT_GT(child, 0);
  ::waitpid(child, nullptr, 0);  // its pid is free now
  const fs::path out = dir_ / "out";
  const fs::path dead = PartialFolder::partialPath(out, child);
  const fs::path live = PartialFolder::partialPath(out, ::getppid());
  fs::create_directories(dead);
  fs::create_directories(live);
  touch(dead / "half.csv");
  PartialFolder f(out, false);
  EXPECT_FALSE(fs::exists(dead));
  EXPECT_TRUE(fs::exists(live)) << "another running process's work";
}

TEST_F(PartialFolderTest, SigtermRemovesThePartialFolderAndEndsTheProcessWithTheSignal) {
  const fs::path out = dir_ / "out";
  int ready[2];
  ASSERT_EQ(::pipe(ready), 0);
  const pid_t child = ::fork();
  if (child == 0) {
    PartialFolder f(out, false);
    touch(f.path() / "half.csv");
    const char b = 1;
    [[maybe_unused]] const ssize_t n = ::write(ready[1], &b, 1);
    for (;;)
      ::pause();
  }
  ASSERT_GT(child, 0);
  char b = 0;
  ASSERT_EQ(::read(ready[0], &b, 1), 1);
  EXPECT_TRUE(fs::exists(PartialFolder::partialPath(out, child)));
  ::kill(child, SIGTERM);
  int status = 0;
  ::waitpid(child, &status, 0);
  EXPECT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGTERM) << status;
  EXPECT_FALSE(fs::exists(PartialFolder::partialPath(out, child)));
  EXPECT_FALSE(fs::exists(out));
  ::close(ready[0]);
  ::close(ready[1]);
}

}  // namespace
}  // namespace handscan
