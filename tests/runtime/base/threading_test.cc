#include "woc/runtime/base/threading.h"

#include <Eigen/Core>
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

TEST(ThreadingTest, SetsOpenCvAndEigenThreads) {
  EXPECT_EQ(SetLibraryThreadCount(1), 1);
  EXPECT_EQ(cv::getNumThreads(), 1);
  EXPECT_EQ(Eigen::nbThreads(), 1);
  EXPECT_EQ(SetLibraryThreadCount(3), 3);
  EXPECT_EQ(cv::getNumThreads(), 3);
#ifdef EIGEN_HAS_OPENMP
  EXPECT_EQ(Eigen::nbThreads(), 3);
#else
  // Eigen parallelises only on OpenMP, which this build does not give it: it stays at one
  // thread whatever it is told, and reports so.
  EXPECT_EQ(Eigen::nbThreads(), 1);
#endif
  EXPECT_EQ(SetLibraryThreadCount(0), HardwareThreadCount());
  EXPECT_EQ(cv::getNumThreads(), HardwareThreadCount());
}

}  // namespace
}  // namespace woc
