// A calibration board's specification (board.h parseBoardSpec): the input as the --board text
// ("charuco:11x9:20:15:DICT_5X5_100:40"), and the same bytes as a board YAML file named by
// --board. Only BoardSpecError may come out; a spec it accepts must make a CharucoBoard.
#include <opencv2/core.hpp>

#include "processing/calibration/board.h"
#include "tests/fuzz/fuzz_support.h"

namespace {

void accepted(const handscan::calib::BoardSpec& spec) {
  try {
    const handscan::calib::CharucoBoard board(spec);
    if (board.corners().size() != static_cast<size_t>(spec.corners()))
      handscan::fuzz::finding("CharucoBoard", "corner count differs from the spec's");
  } catch (const std::exception& e) {
    handscan::fuzz::finding("CharucoBoard refused a spec parseBoardSpec accepted", e.what());
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace handscan;
  namespace fs = std::filesystem;
  const std::string text(reinterpret_cast<const char*>(data), size);
  // Text that names a file is read as one: never this machine's own files (nor a path cut at a
  // NUL), only the scratch file below.
  std::error_code ec;
  const bool names_a_file = text.find('\0') != std::string::npos || fs::exists(text, ec);
  if (text.rfind("charuco:", 0) == 0 || !names_a_file)
    fuzz::expectOnly<calib::BoardSpecError>("", [&] { accepted(calib::parseBoardSpec(text)); });

  const fs::path file = fuzz::scratch() / "board.yaml";
  fuzz::writeFile(file, text);
  fuzz::expectOnly<calib::BoardSpecError>(file.string(),
                                          [&] { accepted(calib::parseBoardSpec(file.string())); });
  return 0;
}
