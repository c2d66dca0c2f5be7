#include "woc/toolkit/support/system_info.h"

#include <gtest/gtest.h>

#include <opencv2/core.hpp>

#include "woc/runtime/base/build_info.h"

namespace woc {
namespace {

TEST(SystemInfoTest, NamesEveryLinkedLibrary) {
  const nlohmann::json info = DescribeToolkit();
  for (const char* library :
       {"opencv", "onednn", "eigen", "nlohmann_json", "nanoflann", "hdf5", "libsvm", "libcurl",
        "pugixml"}) {
    ASSERT_TRUE(info["libraries"].contains(library)) << library;
    EXPECT_FALSE(info["libraries"][library].get<std::string>().empty()) << library;
  }
  EXPECT_EQ(info["libraries"]["opencv"], cv::getVersionString());
  EXPECT_EQ(info["woc"]["version"], GetBuildInfo().version);
}

TEST(SystemInfoTest, DescribesOpenCvAndCpu) {
  const nlohmann::json info = DescribeToolkit();
  EXPECT_FALSE(info["opencv"]["parallel_framework"].get<std::string>().empty());
  EXPECT_FALSE(info["opencv"]["dnn_backends"].empty()) << "OpenCV's own dnn backend is always there";
  EXPECT_EQ(info["opencv"]["threads"], cv::getNumThreads());
  EXPECT_GE(info["cpu"]["hardware_threads"].get<int>(), 1);
}

TEST(SystemInfoTest, TextHasOneLinePerEntry) {
  const nlohmann::json info = {{"libraries", {{"opencv", "4.6.0"}}},
                               {"opencv", {{"dnn_backends", {{{"backend", "opencv"}, {"target", "cpu"}}}}}}};
  EXPECT_EQ(FormatSystemInfo(info), "libraries:\n  opencv: 4.6.0\nopencv:\n  dnn_backends: opencv/cpu\n");
}

}  // namespace
}  // namespace woc
