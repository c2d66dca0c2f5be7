#include "woc/toolkit/support/progress.h"

#include <csignal>
#include <unistd.h>

#include <cstdio>
#include <iomanip>
#include <sstream>

#include "woc/internal/stopwatch.h"
#include "woc/runtime/base/error.h"

namespace woc {
namespace {

std::string FormatDuration(double seconds) {
  const long total = static_cast<long>(seconds + 0.5);
  const long hours = total / 3600;
  const long minutes = (total / 60) % 60;
  const long secs = total % 60;
  std::ostringstream out;
  if (hours > 0) out << hours << ':' << std::setw(2) << std::setfill('0');
  out << minutes << ':' << std::setw(2) << std::setfill('0') << secs;
  return out.str();
}

// Seconds a step has to stop after SIGTERM before the process ends anyway.
constexpr unsigned kStopGraceSeconds = 10;

// The front end's exit status tells Ctrl-C (130) from SIGTERM (143).
volatile std::sig_atomic_t interrupt_signal = 0;

extern "C" void HandleInterrupt(int signal_number) {
  if (InterruptToken().IsCancelled()) {
    std::signal(signal_number, SIG_DFL);
    std::raise(signal_number);
    return;
  }
  interrupt_signal = signal_number;
  InterruptToken().Cancel();
  static const char kMessage[] =
      "\nwoc: stopping after the current step (press Ctrl-C again to quit at once)\n";
  // write() is async-signal-safe; stdio and iostreams are not.
  [[maybe_unused]] const auto written = ::write(STDERR_FILENO, kMessage, sizeof(kMessage) - 1);
  // A service manager sends SIGTERM once and then waits: a step blocked in a system call that
  // the signal did not end must not keep it waiting for ever.
  if (signal_number == SIGTERM) ::alarm(kStopGraceSeconds);
}

// The grace period after SIGTERM has passed and the step has not ended: end the process with
// the status SIGTERM gives. Written files are whole (atomic writes); temporaries of this
// process are removed by the next run that writes the same file.
extern "C" void HandleStopDeadline(int) {
  static const char kMessage[] =
      "woc: the current step did not stop within the grace period after SIGTERM; ending now\n";
  [[maybe_unused]] const auto written = ::write(STDERR_FILENO, kMessage, sizeof(kMessage) - 1);
  ::_exit(128 + SIGTERM);
}

// Without SA_RESTART a blocking system call in the main thread (a read, a wait) returns EINTR
// when the signal arrives, so the step ends there instead of waiting on.
void InstallHandler(int signal_number, void (*handler)(int)) {
  struct sigaction action {};
  action.sa_handler = handler;
  sigemptyset(&action.sa_mask);
  action.sa_flags = 0;
  ::sigaction(signal_number, &action, nullptr);
}

}  // namespace

std::string FormatProgressLine(std::string_view task, size_t done, size_t total,
                               double elapsed_seconds) {
  std::ostringstream line;
  line << '[' << done;
  if (total > 0) line << '/' << total;
  line << "] " << task << std::fixed;
  if (total > 0) {
    line << "  " << std::setprecision(1) << 100.0 * done / total << '%';
  }
  if (elapsed_seconds > 0 && done > 0) {
    const double rate = done / elapsed_seconds;
    line << "  " << std::setprecision(rate < 10 ? 2 : 1) << rate << "/s";
    if (total > done) line << "  ETA " << FormatDuration((total - done) / rate);
  }
  return line.str();
}

ConsoleProgress::ConsoleProgress(std::ostream& out, Options options, Clock clock)
    : out_(out),
      options_(options),
      clock_(clock ? std::move(clock) : Clock(internal::MonotonicSeconds)) {}

void ConsoleProgress::Start(std::string_view task, size_t total) {
  std::lock_guard<std::mutex> lock(mutex_);
  task_ = task;
  total_ = total;
  done_ = 0;
  start_time_ = clock_();
  last_print_time_ = start_time_;
  PrintLocked(false);
}

void ConsoleProgress::Advance(size_t items) {
  std::lock_guard<std::mutex> lock(mutex_);
  done_ += items;
  const double now = clock_();
  const double interval =
      options_.terminal ? options_.redraw_interval_seconds : options_.log_interval_seconds;
  if (now - last_print_time_ >= interval) {
    last_print_time_ = now;
    PrintLocked(false);
  }
}

void ConsoleProgress::Finish() {
  std::lock_guard<std::mutex> lock(mutex_);
  PrintLocked(true);
}

void ConsoleProgress::PrintLocked(bool final_line) {
  const std::string line = FormatProgressLine(task_, done_, total_, clock_() - start_time_);
  if (options_.terminal) {
    // \33[K clears what a longer previous line left behind.
    out_ << '\r' << line << "\33[K";
    if (final_line) out_ << '\n';
  } else {
    out_ << line << '\n';
  }
  out_.flush();
}

void CancellationToken::ThrowIfCancelled(std::string_view what_is_kept) const {
  if (!IsCancelled()) return;
  std::string message = "interrupted";
  if (!what_is_kept.empty()) message += "; " + std::string(what_is_kept);
  throw CancelledError(message);
}

CancellationToken& InterruptToken() {
  static CancellationToken token;
  return token;
}

int InterruptSignal() { return interrupt_signal; }

void InstallInterruptHandler() {
  InstallHandler(SIGINT, HandleInterrupt);
  InstallHandler(SIGTERM, HandleInterrupt);
  InstallHandler(SIGALRM, HandleStopDeadline);
}

}  // namespace woc
