#pragma once

#include <CLI/CLI.hpp>

namespace handscan::cli {
// Registers `handscan analyze`: segment shapes, non-rigid deformation, pose parameters, figures.
void addAnalyzeCommand(CLI::App& app);
}  // namespace handscan::cli
