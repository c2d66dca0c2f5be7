#include <csignal>
#include <cstdlib>
#include <iostream>
#include <string>
#include <unistd.h>
#include <vector>

#include "cli.h"

#include "woc/toolkit/support/progress.h"

namespace {

// GNU OpenMP, which runs oneDNN, makes idle threads spin for a while at every layer; where other
// processes share the cores (a CI machine, a truck's other nodes) that spinning starves the
// thread everyone waits for, and a forward pass gets several times slower. A short spin keeps
// the quiet-machine speed (measured in the README's speed section). libgomp reads its settings
// once, when it loads, so the only way to choose them for ourselves is to start again with them
// set. A user who set either variable keeps it; if the restart fails, woc runs as it is.
void RestartWithShortOpenMpSpin(char** argv) {
  if (std::getenv("OMP_WAIT_POLICY") != nullptr || std::getenv("GOMP_SPINCOUNT") != nullptr) return;
  if (::setenv("GOMP_SPINCOUNT", "10000", 0) != 0) return;
  ::execv("/proc/self/exe", argv);
}

}  // namespace

int main(int argc, char** argv) {
  RestartWithShortOpenMpSpin(argv);
  woc::InstallInterruptHandler();
  // Beyond `ulimit -f` a write would end the process with SIGXFSZ; ignored, it fails with EFBIG
  // and ends as an I/O error naming the file, with the temporary removed.
  std::signal(SIGXFSZ, SIG_IGN);
  const std::vector<std::string> args(argv, argv + argc);
  return woc::cli::RunWoc(args, std::cout, std::cerr, ::isatty(STDERR_FILENO) != 0);
}
