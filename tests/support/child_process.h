// Running the woc binary as a child under conditions a test sets: a deadline (so a hang fails
// the test instead of hanging it), stdout sent to a given file (/dev/full), a file size limit
// (RLIMIT_FSIZE), and a signal sent after a delay.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "test_support.h"

namespace woc::testing {

struct ChildOptions {
  double deadline_seconds = 60;       // Then the child is killed (SIGKILL) and timed_out set.
  std::filesystem::path stdout_path;  // Where stdout goes; empty: captured into `out`.
  long long max_file_bytes = 0;       // RLIMIT_FSIZE of the child when > 0.
  int signal = 0;                     // Sent once, signal_after_seconds after the start.
  double signal_after_seconds = 0;
};

struct ChildResult : ProcessResult {
  bool timed_out = false;  // The deadline passed; exit_code is then 128 + SIGKILL.
  double seconds = 0;      // From the start until the child ended (or was killed).
};

// Runs `args` (args[0] is the program) as RunProcess does, with `options`.
ChildResult RunChild(const std::vector<std::string>& args, const ChildOptions& options);

// Runs the woc executable under test with `args` (without the program name).
ChildResult RunWocChild(std::vector<std::string> args, const ChildOptions& options);

}  // namespace woc::testing
