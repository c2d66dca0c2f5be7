#include "woc/internal/stopwatch.h"

#include <chrono>
#include <gtest/gtest.h>
#include <thread>

namespace woc::internal {
namespace {

// sleep_for waits at least this long on the steady clock, so every bound below is a lower one
// that holds however busy the machine is. A little below 20 ms, for rounding to double.
constexpr auto kSleep = std::chrono::milliseconds(20);
constexpr double kSleepSeconds = 0.0199;

TEST(StopwatchTest, CountsSecondsAndMillisecondsFromItsStart) {
  const Stopwatch stopwatch;
  const double at_start = stopwatch.Seconds();
  EXPECT_GE(at_start, 0.0);
  std::this_thread::sleep_for(kSleep);
  const double milliseconds = stopwatch.Milliseconds();
  const double seconds = stopwatch.Seconds();
  const double milliseconds_later = stopwatch.Milliseconds();
  EXPECT_GE(milliseconds, kSleepSeconds * 1000);
  EXPECT_GE(seconds, kSleepSeconds);
  EXPECT_GE(seconds, at_start);
  // Three readings in turn, so each is at least the one before: this pins the units. The slack
  // is for rounding, as seconds and milliseconds of one reading round differently.
  constexpr double kRounding = 1e-12;
  EXPECT_LE(milliseconds, seconds * 1000 * (1 + kRounding));
  EXPECT_LE(seconds * 1000, milliseconds_later * (1 + kRounding));
}

TEST(StopwatchTest, RestartCountsFromNow) {
  const Stopwatch outer;
  Stopwatch restarted;
  std::this_thread::sleep_for(kSleep);
  restarted.Restart();
  const double since_restart = restarted.Seconds();
  const double since_outer_start = outer.Seconds();
  EXPECT_GE(since_restart, 0.0);
  // The restarted one lost at least the sleep against one that kept running.
  EXPECT_LE(since_restart, since_outer_start - kSleepSeconds);
}

TEST(StopwatchTest, MonotonicSecondsAdvanceAcrossASleep) {
  const double before = MonotonicSeconds();
  std::this_thread::sleep_for(kSleep);
  const double after = MonotonicSeconds();
  EXPECT_GE(after - before, kSleepSeconds);
}

}  // namespace
}  // namespace woc::internal
