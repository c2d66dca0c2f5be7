#include "woc/runtime/base/threading.h"

#include <gtest/gtest.h>

#include <opencv2/core.hpp>

#include "woc/runtime/base/error.h"

namespace woc {
namespace {

TEST(ThreadingTest, ZeroMeansAllHardwareThreads) {
  EXPECT_GE(HardwareThreadCount(), 1);
  EXPECT_EQ(ResolveThreadCount(0), HardwareThreadCount());
  EXPECT_EQ(ResolveThreadCount(3), 3);
}

TEST(ThreadingTest, NegativeCountIsAnInputError) {
  try {
    ResolveThreadCount(-3);
    FAIL() << "no error for -3 threads";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("found -3"), std::string::npos) << error.what();
  }
}

TEST(ThreadingTest, SetsOpenCvThreads) {
  EXPECT_EQ(SetLibraryThreadCount(1), 1);
  EXPECT_EQ(cv::getNumThreads(), 1);
  SetLibraryThreadCount(0);
}

}  // namespace
}  // namespace woc
