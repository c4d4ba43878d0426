#pragma once

#include <CLI/CLI.hpp>

namespace handscan::cli {
// Registers `handscan simrig` (when built with Aravis).
void addSimrigCommand(CLI::App& app);
}  // namespace handscan::cli
