// A NumPy array file (.npy): the input is the file, read by readNpy. Only std::runtime_error
// naming the file may come out; an image it returns holds rows × cols values.
#include "core/npy.h"
#include "tests/fuzz/fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace handscan;
  const std::filesystem::path file = fuzz::inputFile("depth.npy", data, size);
  fuzz::expectOnly<std::runtime_error>(file.string(), [&] {
    const FloatImage img = readNpy(file);
    if (img.rows < 0 || img.cols < 0 ||
        img.data.size() != static_cast<size_t>(img.rows) * static_cast<size_t>(img.cols))
      fuzz::finding("readNpy", "rows × cols differs from the values read");
  });
  return 0;
}
