#pragma once

#include <CLI/CLI.hpp>

namespace handscan::cli {
// Registers `handscan export`: a recording's frames as PNG files, set by set.
void addExportCommand(CLI::App& app);
}  // namespace handscan::cli
