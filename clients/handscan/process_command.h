#pragma once

#include <CLI/CLI.hpp>

namespace handscan::cli {
// Registers `handscan process`: the marker pipeline over a clip or a session.
void addProcessCommand(CLI::App& app);
}  // namespace handscan::cli
