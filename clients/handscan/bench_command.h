#pragma once

#include <CLI/CLI.hpp>

namespace handscan::cli {
// Registers `handscan bench capture`, `handscan bench record` and `handscan bench deformation`.
void addBenchCommand(CLI::App& app);
}  // namespace handscan::cli
