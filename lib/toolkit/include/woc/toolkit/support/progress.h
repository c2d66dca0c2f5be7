// Progress of long work (feature extraction, training, fetching) and a way to stop it.
//
// Library loops take a ProgressReporter* and a const CancellationToken*; either may be null.
// The command line passes a ConsoleProgress, which draws a bar on a terminal and writes plain
// "[i/N]" lines at a fixed interval otherwise (logs, CI).
#pragma once

#include <atomic>
#include <chrono>
#include <cstddef>
#include <functional>
#include <mutex>
#include <ostream>
#include <string>
#include <string_view>

namespace woc {

class ProgressReporter {
 public:
  virtual ~ProgressReporter() = default;
  // Begins a task of `total` items (0 when unknown).
  virtual void Start(std::string_view task, size_t total) = 0;
  // Marks `items` more as done. Thread-safe.
  virtual void Advance(size_t items = 1) = 0;
  // Ends the task; prints the final line.
  virtual void Finish() = 0;
};

// "[37/120] features  30.8%  12.4/s  ETA 0:06" (no ETA while nothing is done or total is 0).
std::string FormatProgressLine(std::string_view task, size_t done, size_t total,
                               double elapsed_seconds);

class ConsoleProgress : public ProgressReporter {
 public:
  using Clock = std::function<double()>;  // Seconds since an arbitrary origin.

  struct Options {
    bool terminal = false;             // Redraw one line with '\r' instead of printing lines.
    double log_interval_seconds = 10;  // Time between lines when not on a terminal.
    double redraw_interval_seconds = 0.1;  // Time between redraws on a terminal.
  };

  // `clock` defaults to a steady clock; tests pass their own.
  ConsoleProgress(std::ostream& out, Options options, Clock clock = {});

  void Start(std::string_view task, size_t total) override;
  void Advance(size_t items = 1) override;
  void Finish() override;

 private:
  void PrintLocked(bool final_line);

  std::ostream& out_;
  Options options_;
  Clock clock_;
  std::mutex mutex_;
  std::string task_;
  size_t total_ = 0;
  size_t done_ = 0;
  double start_time_ = 0;
  double last_print_time_ = 0;
};

// A flag a long loop polls between items. Set from a signal handler or another thread.
class CancellationToken {
 public:
  void Cancel() { cancelled_.store(true); }
  bool IsCancelled() const { return cancelled_.load(); }
  // Throws CancelledError mentioning `what_is_kept` (e.g. "412 finished rows are saved").
  void ThrowIfCancelled(std::string_view what_is_kept = {}) const;

 private:
  std::atomic<bool> cancelled_{false};
};

// The process-wide token that InstallInterruptHandler connects to SIGINT and SIGTERM. The first
// signal asks work to stop at the next safe point (and ends a blocking system call of the main
// thread with EINTR); a second one ends the process at once. After SIGTERM a step that has not
// stopped within 10 s ends the process with status 143 (128 + SIGTERM).
CancellationToken& InterruptToken();
void InstallInterruptHandler();
// The signal that cancelled InterruptToken() (SIGINT or SIGTERM), or 0 when none did.
int InterruptSignal();

}  // namespace woc
