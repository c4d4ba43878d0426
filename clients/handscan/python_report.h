// The reports drawn by this tree's Python package (matplotlib): `/usr/bin/python3 -m MODULE
// ARG`, with the package (installed, or the source tree's) first on PYTHONPATH.
#pragma once

#include <filesystem>
#include <string>

namespace handscan::cli {

// Where the package is found: <prefix>/share/handscan/python beside an installed program,
// else this source tree's clients/python; empty when neither is there (PYTHONPATH then).
std::filesystem::path reportPackageDir();

// Returns the module's exit status (127: python3 could not be started). With `quiet`, the
// module's stdout goes to stderr, so that ours holds only our JSON.
int runPythonReport(const std::string& module, const std::filesystem::path& arg, bool quiet);

}  // namespace handscan::cli
