#pragma once

#include <CLI/CLI.hpp>

namespace handscan::cli {
// Registers `handscan sim generate` and `handscan sim contact-sheet`.
void addSimCommand(CLI::App& app);
}  // namespace handscan::cli
