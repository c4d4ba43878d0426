// A small simulated clip for the tests that serve one through sim cameras: `poses` poses at
// width × height, no truth surfaces (the slow part), over anything at `out`; or as a suite's
// shared input, made once per ctest run.
#pragma once

#include <filesystem>

#include "simulator/clip.h"
#include "tests/support/shared_inputs.h"

namespace handscan::testing {

// The options of that clip, for a test that changes more of them before it renders.
inline sim::ClipOptions smallClipOptions(const std::filesystem::path& out, int poses, int width,
                                         int height) {
  sim::ClipOptions o;
  o.out = out;
  o.poses = poses;
  o.width = width;
  o.height = height;
  o.surface_truth = false;
  o.force = true;
  return o;
}

inline void renderSmallClip(const std::filesystem::path& out, int poses, int width, int height) {
  sim::generateClip(smallClipOptions(out, poses, width, height));
}

// `inputs` prepared with the clip as its "clip" (from SetUpTestSuite); the clip's path.
inline std::filesystem::path sharedSmallClip(SharedInputs& inputs, int poses, int width,
                                             int height) {
  inputs.prepare([&](const std::filesystem::path& dir) {
    renderSmallClip(dir / "clip", poses, width, height);
  });
  return inputs.dir() / "clip";
}

}  // namespace handscan::testing
