// A C3D file of marker trajectories: the input is the file, read by readC3d. Only
// std::runtime_error naming the file may come out; what it returns has one point per label in
// every frame.
#include "processing/markers/c3d.h"
#include "tests/fuzz/fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace handscan;
  const std::filesystem::path file = fuzz::inputFile("trial.c3d", data, size);
  fuzz::expectOnly<std::runtime_error>(file.string(), [&] {
    const C3dTrajectories t = readC3d(file);
    for (const auto& f : t.frames)
      if (f.size() != t.labels.size()) fuzz::finding("readC3d", "a frame's points ≠ its labels");
  });
  return 0;
}
