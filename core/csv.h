// A line of the CSV files our tools write, split at its commas: no quoting (no cell of ours
// holds a comma), and a line that ends in ',' has an empty last cell.
#pragma once

#include <sstream>
#include <string>
#include <vector>

namespace handscan {

inline std::vector<std::string> splitCsvLine(const std::string& line) {
  std::vector<std::string> cells;
  std::string c;
  std::istringstream s(line);
  while (std::getline(s, c, ','))
    cells.push_back(c);
  if (!line.empty() && line.back() == ',') cells.emplace_back();
  return cells;
}

}  // namespace handscan
