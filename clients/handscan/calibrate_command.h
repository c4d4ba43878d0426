#pragma once

#include <CLI/CLI.hpp>

namespace handscan::cli {

// `handscan calibrate INPUT --out rig.yaml`, and `calibrate compare A B`.
void addCalibrateCommand(CLI::App& app);

}  // namespace handscan::cli
