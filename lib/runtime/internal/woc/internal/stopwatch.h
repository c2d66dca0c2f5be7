// Elapsed time for the timings in summaries and deadlines in loops, on the monotonic clock
// (std::chrono::steady_clock: never goes back when the system clock is set). Internal: not
// installed (see ARCHITECTURE.md, "Internal support").
#pragma once

#include <chrono>

namespace woc::internal {

// Measures time since it was made or last restarted. Reading it is thread-safe; Restart is not.
class Stopwatch {
 public:
  Stopwatch();  // Starts at once.

  // Seconds (milliseconds) since the start, >= 0.
  double Seconds() const;
  double Milliseconds() const;

  // Starts again from now.
  void Restart();

 private:
  std::chrono::steady_clock::time_point start_;
};

// Seconds on the monotonic clock since an arbitrary origin, for code that keeps deadlines or
// compares several readings; only differences between two readings mean anything.
double MonotonicSeconds();

}  // namespace woc::internal
