#pragma once

#include <CLI/CLI.hpp>

namespace handscan::cli {
// Registers `handscan session repair` and `handscan session show`.
void addSessionCommand(CLI::App& app);
}  // namespace handscan::cli
