#pragma once

#include <CLI/CLI.hpp>

namespace handscan::cli {
// Registers `handscan bench capture` and `handscan bench record`.
void addBenchCommand(CLI::App& app);
}  // namespace handscan::cli
