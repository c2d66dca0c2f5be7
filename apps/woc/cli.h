// The `woc` front end: builds the command line from CommandTable(), parses it, runs the chosen
// command and turns every outcome into a message and an exit status. main() is a thin wrapper,
// so tests run the whole front end in-process.
#pragma once

#include <ostream>
#include <string>
#include <vector>

#include "command.h"

namespace woc::cli {

// Runs `woc` with `args` (args[0] is the program name). Never throws; returns the exit status.
// `out` is flushed and checked at the end: a failed write (a full disk) turns success into 1.
int RunWoc(const std::vector<std::string>& args, std::ostream& out, std::ostream& err,
           bool err_is_terminal);

// The same with another command table (tests use it to check how outcomes are reported).
int RunWoc(const std::vector<CommandSpec>& table, const std::vector<std::string>& args,
           std::ostream& out, std::ostream& err, bool err_is_terminal);

}  // namespace woc::cli
