#pragma once

#include <CLI/CLI.hpp>

namespace handscan::cli {
// Registers `handscan bench record` under the `bench` group.
void addRecordBench(CLI::App* bench);
}  // namespace handscan::cli
