#include "woc/internal/stopwatch.h"

namespace woc::internal {

using Clock = std::chrono::steady_clock;

Stopwatch::Stopwatch() : start_(Clock::now()) {}

double Stopwatch::Seconds() const {
  return std::chrono::duration<double>(Clock::now() - start_).count();
}

double Stopwatch::Milliseconds() const {
  return std::chrono::duration<double, std::milli>(Clock::now() - start_).count();
}

void Stopwatch::Restart() { start_ = Clock::now(); }

double MonotonicSeconds() {
  return std::chrono::duration<double>(Clock::now().time_since_epoch()).count();
}

}  // namespace woc::internal
