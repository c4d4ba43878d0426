// Tests' CSV reader: the rows of a file with a header line, as strings (a trailing empty cell
// kept). Only for files our own code wrote.
#pragma once

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "core/csv.h"

namespace handscan::testing {

// The rows of the CSV file at `p` below its header line (into *header when given), each split at
// its commas; a line that ends in ',' has an empty last cell.
inline std::vector<std::vector<std::string>> csvRows(const std::filesystem::path& p,
                                                     std::string* header = nullptr) {
  std::ifstream f(p);
  std::vector<std::vector<std::string>> rows;
  std::string line;
  std::getline(f, line);
  if (header) *header = line;
  while (std::getline(f, line)) {
    rows.push_back(splitCsvLine(line));
  }
  return rows;
}

}  // namespace handscan::testing
