// The pieces every `woc` subcommand is made of. A command parses its options into members
// (Configure), then calls one library function and reports its summary (Run). Commands hold no
// logic that belongs in the libraries.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <map>
#include <memory>
#include <ostream>
#include <string>
#include <string_view>
#include <vector>

#include "woc/toolkit/support/progress.h"

namespace woc::cli {

// Exit status of the woc command.
enum ExitCode : int {
  kExitSuccess = 0,
  kExitFailure = 1,         // Bad input or I/O: a file (the --config file too), a download.
  kExitUsage = 2,           // A command-line value is wrong; the message names its flag.
  kExitPartialFailure = 3,  // A batch finished but some items failed; the summary says which.
  kExitInterrupted = 130,   // Stopped by Ctrl-C (128 + SIGINT; SIGTERM gives 143).
};

// The status of a run that finished: 3 when its summary says some items failed (partial()).
template <typename Summary>
int ExitStatusOf(const Summary& summary) {
  return summary.partial() ? kExitPartialFailure : kExitSuccess;
}

// Options every command accepts. Defaults live here and nowhere else.
struct CommonOptions {
  bool verbose = false;     // More detail; stack traces with errors.
  bool quiet = false;       // Errors and warnings only, no progress.
  int threads = 0;          // Worker threads; 0 = all cores.
  std::string config_file;  // JSON file of options (keys = long option names).
};

// Where a command writes, and how it reports progress.
class Console {
 public:
  Console(std::ostream& out, std::ostream& err, bool err_is_terminal, const CommonOptions& common)
      : out_(out), err_(err), err_is_terminal_(err_is_terminal), common_(common) {}

  std::ostream& out() { return out_; }
  std::ostream& err() { return err_; }
  const CommonOptions& common() const { return common_; }

  // A status line on stderr, unless --quiet.
  void Status(std::string_view message);

  // A progress reporter for a long task: a bar on a terminal, periodic lines otherwise, nothing
  // with --quiet.
  std::unique_ptr<ProgressReporter> MakeProgress();

 private:
  std::ostream& out_;
  std::ostream& err_;
  bool err_is_terminal_;
  const CommonOptions& common_;
};

class Command {
 public:
  virtual ~Command() = default;
  // Adds options and positionals to `app`, bound to members of the command.
  virtual void Configure(CLI::App& app) = 0;
  // Runs the command after a successful parse; returns an ExitCode. Errors are thrown as
  // woc::Error and turned into messages and exit codes by the front end.
  virtual int Run(Console& console) = 0;
  // When an options Check() fails, the front end names the flag that sets the field (and exits
  // with kExitUsage): the field's name with '-' for '_', with or without its unit (max_depth_m
  // is --max-depth). A flag named otherwise is listed here, field to flag, e.g.
  // {"sigma_per_m2", "--noise"}.
  virtual std::map<std::string, std::string> FlagsOfFields() const { return {}; }
};

struct CommandSpec {
  std::string name;
  std::string summary;
  std::function<std::unique_ptr<Command>()> make;
  std::vector<CommandSpec> children;  // Nested commands, e.g. `woc model check`.
};

// The table of commands `woc` offers, in the order `woc --help` lists them. Only commands that
// exist are listed.
const std::vector<CommandSpec>& CommandTable();

}  // namespace woc::cli
