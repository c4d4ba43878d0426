#pragma once

#include <CLI/CLI.hpp>

namespace handscan::cli {
// Registers `handscan bench deformation` under the `bench` group.
void addDeformationBench(CLI::App* bench);
}  // namespace handscan::cli
