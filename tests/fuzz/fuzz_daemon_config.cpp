// handscand's configuration file: the input is the YAML file, read by loadDaemonConfig. Only
// ConfigError may come out, its message naming the file.
#include "daemon/daemon_config.h"
#include "tests/fuzz/fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace handscan;
  const std::filesystem::path file = fuzz::inputFile("handscand.yaml", data, size);
  fuzz::expectOnly<ConfigError>(file.string(), [&] { loadDaemonConfig(file); });
  return 0;
}
