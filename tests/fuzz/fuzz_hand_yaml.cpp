// A hand model (hand.yaml): the input is the file, read by HandModel::load. Only HandModelError
// may come out, its message naming the file.
#include "core/hand_model.h"
#include "tests/fuzz/fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace handscan;
  const std::filesystem::path file = fuzz::inputFile("hand.yaml", data, size);
  fuzz::expectOnly<HandModelError>(file.string(), [&] {
    const HandModel m = HandModel::load(file);
    // The tree it promises: parents before children, one root.
    int roots = 0;
    for (size_t i = 0; i < m.segments().size(); ++i) {
      const int p = m.segments()[i].parent;
      roots += p < 0;
      if (p >= static_cast<int>(i)) fuzz::finding("HandModel::load", "a parent after its child");
    }
    if (roots != 1) fuzz::finding("HandModel::load", "not exactly one root");
  });
  return 0;
}
