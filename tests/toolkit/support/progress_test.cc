#include "woc/toolkit/support/progress.h"

#include <gtest/gtest.h>

#include <sstream>

#include "woc/runtime/base/error.h"

namespace woc {
namespace {

TEST(ProgressTest, LineShowsCountPercentRateAndEta) {
  EXPECT_EQ(FormatProgressLine("features", 30, 120, 10.0), "[30/120] features  25.0%  3.00/s  ETA 0:30");
  EXPECT_EQ(FormatProgressLine("fetch", 0, 10, 0.0), "[0/10] fetch  0.0%");
  EXPECT_EQ(FormatProgressLine("scan", 5, 0, 1.0), "[5] scan  5.00/s");
  EXPECT_EQ(FormatProgressLine("train", 100, 7300, 2.0), "[100/7300] train  1.4%  50.0/s  ETA 2:24");
  EXPECT_EQ(FormatProgressLine("big", 1, 10000, 1.0), "[1/10000] big  0.0%  1.00/s  ETA 2:46:39");
}

TEST(ProgressTest, PlainLinesAtTheLogInterval) {
  double now = 0;
  std::ostringstream out;
  ConsoleProgress::Options options;
  options.terminal = false;
  options.log_interval_seconds = 10;
  ConsoleProgress progress(out, options, [&] { return now; });
  progress.Start("crops", 4);
  now = 1;
  progress.Advance();  // Too soon for a line.
  now = 11;
  progress.Advance();
  now = 12;
  progress.Advance(2);
  progress.Finish();
  EXPECT_EQ(out.str(),
            "[0/4] crops  0.0%\n"
            "[2/4] crops  50.0%  0.18/s  ETA 0:11\n"
            "[4/4] crops  100.0%  0.33/s\n");
}

TEST(ProgressTest, TerminalRedrawsOneLine) {
  double now = 0;
  std::ostringstream out;
  ConsoleProgress::Options options;
  options.terminal = true;
  ConsoleProgress progress(out, options, [&] { return now; });
  progress.Start("x", 2);
  now = 1;
  progress.Advance(2);
  progress.Finish();
  const std::string text = out.str();
  EXPECT_EQ(text.find('\n'), text.size() - 1) << "a terminal gets one line, ended once";
  EXPECT_NE(text.find('\r'), std::string::npos);
}

TEST(ProgressTest, CancellationTokenThrowsOnlyOnceCancelled) {
  CancellationToken token;
  EXPECT_NO_THROW(token.ThrowIfCancelled());
  token.Cancel();
  try {
    token.ThrowIfCancelled("12 rows saved");
    FAIL() << "no error";
  } catch (const CancelledError& error) {
    EXPECT_STREQ(error.what(), "interrupted; 12 rows saved");
  }
}

}  // namespace
}  // namespace woc
