// Where a command writes: `out` (stdout) holds its result, one JSON document with --json (one
// object per line for streams); `err` (stderr) holds errors and progress.
#pragma once

#include <ostream>

namespace handscan::ctl {

struct Io {
  std::ostream& out;
  std::ostream& err;
  bool out_tty = false;  // live views redraw in place
  bool err_tty = false;  // progress lines redraw with \r
  int columns = 80;      // the terminal's size, when out_tty
  int rows = 24;
};

}  // namespace handscan::ctl
