// A rig calibration (rig.yaml, cv::FileStorage YAML): the input is the file, read by loadRig.
// calibration.h: CalibrationError naming the file and the field, for any bad input.
#include "core/calibration.h"
#include "tests/fuzz/fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace handscan;
  const std::filesystem::path file = fuzz::inputFile("rig.yaml", data, size);
  fuzz::expectOnly<CalibrationError>(file.string(), [&] {
    const RigCalibration rig = loadRig(file);
    // What loadRig promises of what it returns: positive sizes, named cameras.
    for (const auto& c : rig.cameras)
      if (c.width <= 0 || c.height <= 0 || c.name.empty())
        fuzz::finding("loadRig", "accepted a camera without a size or a name");
  });
  return 0;
}
