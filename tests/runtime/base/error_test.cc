#include "woc/runtime/base/error.h"

#include <gtest/gtest.h>
#include <sstream>
#include <string>
#include <vector>

#include "woc/runtime/base/threading.h"

namespace woc {
namespace {

TEST(ErrorTest, WhatNamesFileLineAndRecord) {
  const InputError error(ExpectedFound("a class name", "an empty string"),
                         {"manifests/pallet.jsonl", 12, "record 'img_0042'"});
  EXPECT_STREQ(error.what(),
               "manifests/pallet.jsonl:12: record 'img_0042': expected a class name, found an "
               "empty string");
  EXPECT_EQ(error.reason(), "expected a class name, found an empty string");
  EXPECT_EQ(error.context().line, 12);
}

TEST(ErrorTest, LocationSkipsEmptyParts) {
  EXPECT_EQ(FormatErrorLocation({}), "");
  EXPECT_EQ(FormatErrorLocation({"calibration.json", 0, ""}), "calibration.json: ");
  EXPECT_EQ(FormatErrorLocation({"", 7, ""}), "line 7: ");
  EXPECT_EQ(FormatErrorLocation({"", 0, "frame 3"}), "frame 3: ");
  EXPECT_EQ(FormatErrorLocation({"a.txt", 3, "x"}), "a.txt:3: x: ");
}

TEST(ErrorTest, ErrorKindsAreCatchableAsError) {
  EXPECT_THROW(throw IoError("disk full"), Error);
  EXPECT_THROW(throw UsageError("--split: unknown"), Error);
  EXPECT_THROW(throw CancelledError("interrupted"), Error);
  EXPECT_THROW(throw InputError("bad"), std::runtime_error);
}

TEST(ErrorTest, CheckThrowsInternalErrorWithSourceLine) {
  try {
    WOC_CHECK(1 + 1 == 3, "arithmetic is broken");
    FAIL() << "WOC_CHECK did not throw";
  } catch (const InternalError& error) {
    const std::string what = error.what();
    EXPECT_NE(what.find("1 + 1 == 3"), std::string::npos) << what;
    EXPECT_NE(what.find("error_test.cc"), std::string::npos) << what;
    EXPECT_NE(what.find("arithmetic is broken"), std::string::npos) << what;
  }
  EXPECT_NO_THROW(WOC_CHECK(true, ""));
}

TEST(ErrorTest, NumberTextIsCompactAndKeepsWholeNumbers) {
  EXPECT_EQ(NumberText(2000000000), "2000000000");
  EXPECT_EQ(NumberText(-1), "-1");
  EXPECT_EQ(NumberText(0.0016), "0.0016");
  EXPECT_EQ(NumberText(1e308), "1e+308");
  EXPECT_EQ(NumberText(1e-100), "1e-100");
  EXPECT_EQ(NumberText(1e15), "1e+15");
}

// The trace of an error thrown inside the runtime starts in the runtime library (the thrower),
// goes on through this test program (its caller), reaches the program's start, and numbers its
// frames from 1 without a gap.
TEST(ErrorTest, BacktraceListsTheFramesFromTheThrowerToTheStart) {
  try {
    ResolveThreadCount(-1);
    FAIL() << "no error";
  } catch (const InputError& error) {
    const std::string trace = error.Backtrace();
    std::istringstream lines(trace);
    std::vector<std::string> frames;
    for (std::string line; std::getline(lines, line);) {
      const std::string number = "  #" + std::to_string(frames.size() + 1) + ' ';
      ASSERT_EQ(line.rfind(number, 0), 0u) << "frame " << frames.size() + 1 << " of\n" << trace;
      frames.push_back(line.substr(number.size()));
    }
    ASSERT_GE(frames.size(), 3u) << trace;
    EXPECT_NE(frames[0].find("libwoc_runtime"), std::string::npos) << trace;
    EXPECT_NE(frames[1].find("runtime_base_error_test"), std::string::npos) << trace;
    EXPECT_NE(trace.find("__libc_start_main"), std::string::npos) << trace;
  }
}

}  // namespace
}  // namespace woc
