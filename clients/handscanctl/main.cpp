// handscanctl — the operator's client of handscand (gRPC): status, cameras, control, sessions,
// triggers and settings, the live monitor and results, previews and meshes, the preflight
// check and the rate test. Exit status: 0 done, 1 failed, 2 bad usage or input.
#include <sys/ioctl.h>
#include <unistd.h>

#include <iostream>

#include "clients/handscanctl/commands.h"

int main(int argc, char** argv) {
  handscan::ctl::Io io{std::cout, std::cerr, isatty(STDOUT_FILENO) == 1,
                       isatty(STDERR_FILENO) == 1};
  winsize ws{};
  if (io.out_tty && ioctl(STDOUT_FILENO, TIOCGWINSZ, &ws) == 0 && ws.ws_col > 0) {
    io.columns = ws.ws_col;
    io.rows = ws.ws_row;
  }
  return handscan::ctl::runCommandLine(argc, argv, io);
}
