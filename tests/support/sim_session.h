// Tests' simulated-rig sessions: the configuration of sim cameras serving a rendered clip, and a
// small tmpfs to fill (root only; the test skips without it).
#pragma once

#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <string>

#include "daemon/daemon_config.h"

namespace handscan::testing {

// One sim camera per camera of `clip`, its first `poses` poses served in turn, sessions under
// `storage`, no realtime scheduling (tests share the machine).
inline DaemonConfig simClipConfig(const std::filesystem::path& clip,
                                  const std::filesystem::path& storage, int poses) {
  DaemonConfig cfg;
  cfg.source = "test";
  cfg.storage_root = storage;
  cfg.sim_clip = clip;
  cfg.sim_poses = poses;
  cfg.cameras_from_clip = true;
  cfg.realtime = false;
  camerasFromClip(cfg);
  return cfg;
}

// A tmpfs of `size` (e.g. "100m") at `dir` for the object's lifetime. mount(8) rather than
// <sys/mount.h>, whose BLOCK_SIZE macro breaks the moodycamel queues' headers.
class TmpfsMount {
 public:
  TmpfsMount(const std::filesystem::path& dir, const std::string& size) : dir_(dir) {
    std::filesystem::create_directories(dir_);
    mounted_ =
        ::geteuid() == 0 &&
        std::system(("mount -t tmpfs -o size=" + size + " tmpfs " + dir_.string() + " 2>/dev/null")
                        .c_str()) == 0;
  }
  ~TmpfsMount() {
    if (mounted_) (void)std::system(("umount " + dir_.string()).c_str());
  }
  TmpfsMount(const TmpfsMount&) = delete;
  TmpfsMount& operator=(const TmpfsMount&) = delete;
  bool mounted() const { return mounted_; }

 private:
  std::filesystem::path dir_;
  bool mounted_ = false;
};

}  // namespace handscan::testing
