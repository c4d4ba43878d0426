// A mesh file (.ply, binary or ASCII): the input is the file, read by readPly, once for the
// mesh and once asking for named vertex properties. Only std::runtime_error naming the file may
// come out; a mesh it returns has every face index in range.
#include "core/mesh.h"
#include "tests/fuzz/fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace handscan;
  const std::filesystem::path file = fuzz::inputFile("mesh.ply", data, size);
  auto check = [](const TriangleMesh& m) {
    for (const auto& t : m.triangles)
      for (int k = 0; k < 3; ++k)
        if (t[k] < 0 || static_cast<size_t>(t[k]) >= m.vertices.size())
          handscan::fuzz::finding("readPly", "a face index out of range");
  };
  fuzz::expectOnly<std::runtime_error>(file.string(), [&] { check(readPly(file)); });
  fuzz::expectOnly<std::runtime_error>(file.string(), [&] {
    std::vector<std::vector<float>> props;
    const TriangleMesh m = readPly(file, {"confidence", "label"}, &props);
    check(m);
    for (const auto& p : props)
      if (p.size() != m.vertices.size()) handscan::fuzz::finding("readPly", "a property's size");
  });
  return 0;
}
