// Tests' simulated-rig sessions: the configuration of sim cameras serving a rendered clip, the
// specs of the sessions they run and a run to the last trigger, and a small tmpfs to fill (root
// only; the test skips without it).
#pragma once

#include <unistd.h>

#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "daemon/daemon_config.h"
#include "daemon/session.h"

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

// A session `name` of `frames` triggers at `rate_hz` (0 and 0: manual triggers until stopped).
inline SessionSpec sessionSpec(const std::string& name, uint64_t frames, double rate_hz) {
  SessionSpec spec;
  spec.name = name;
  spec.frames = frames;
  spec.rate_hz = rate_hz;
  return spec;
}

// The same, recording every frame set's frames in the session store.
inline SessionSpec rawFramesSpec(const std::string& name, uint64_t frames, double rate_hz) {
  SessionSpec spec = sessionSpec(name, frames, rate_hz);
  spec.raw_frames = true;
  return spec;
}

// Starts `s` on `spec`, waits up to `timeout_ms` for its last trigger and stops it; false when
// the triggers did not all come in time (the session is stopped all the same, as its
// destructor would).
inline bool runToLastTrigger(Session& s, const SessionSpec& spec, int64_t timeout_ms) {
  s.start(spec);
  const bool triggered = s.waitTriggers(timeout_ms);
  s.stop();
  return triggered;
}

// The message of the SessionError with which `s` refuses to start `spec`; "" when it starts.
inline std::string startRefusal(Session& s, const SessionSpec& spec) {
  try {
    s.start(spec);
  } catch (const SessionError& e) {
    return e.what();
  }
  return "";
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
