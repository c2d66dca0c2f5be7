// The oneDNN engine on threads other than the one that created it: a network planned on one
// thread and run on another, and two networks run at once, each on its own thread, must give
// the values of a serial run. CaffeNet's int8 fc6 -> fc7 (an int8 inner product whose int8
// output feeds the next one) needs a scratchpad, which is what once failed on a second thread
// with "could not execute a primitive".
#include <gtest/gtest.h>
#include <opencv2/dnn.hpp>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "woc/runtime/features/onednn_network.h"

namespace woc {
namespace {

// CaffeNet's shape in small: a first convolution on the input (FP32), a convolution and a max
// pooling, then fc6 on the 4-D pooled blob and fc7 on fc6, both quantized; fc6 hands int8 to fc7.
constexpr char kSmallCaffeNetPrototxt[] = R"(
name: "small_caffenet"
input: "data"
input_shape { dim: 1 dim: 3 dim: 27 dim: 27 }
layer { name: "conv1" type: "Convolution" bottom: "data" top: "conv1"
        convolution_param { num_output: 16 kernel_size: 5 stride: 2 } }
layer { name: "relu1" type: "ReLU" bottom: "conv1" top: "conv1" }
layer { name: "conv2" type: "Convolution" bottom: "conv1" top: "conv2"
        convolution_param { num_output: 32 kernel_size: 3 pad: 1 } }
layer { name: "relu2" type: "ReLU" bottom: "conv2" top: "conv2" }
layer { name: "pool2" type: "Pooling" bottom: "conv2" top: "pool2"
        pooling_param { pool: MAX kernel_size: 3 stride: 2 } }
layer { name: "fc6" type: "InnerProduct" bottom: "pool2" top: "fc6"
        inner_product_param { num_output: 256 } }
layer { name: "relu6" type: "ReLU" bottom: "fc6" top: "fc6" }
layer { name: "fc7" type: "InnerProduct" bottom: "fc6" top: "fc7"
        inner_product_param { num_output: 128 } }
layer { name: "relu7" type: "ReLU" bottom: "fc7" top: "fc7" }
)";

cv::Mat RandomBlob(int batch, uint32_t seed) {
  const int sizes[] = {batch, 3, 27, 27};
  cv::Mat blob(4, sizes, CV_32F);
  std::mt19937 random(seed);
  std::uniform_real_distribution<float> value(-1.0f, 1.0f);
  for (size_t i = 0; i < blob.total(); ++i) blob.ptr<float>()[i] = value(random);
  return blob;
}

// The network with random weights of a fixed seed (a prototxt alone gives layers without
// weights).
cv::dnn::Net SmallCaffeNet() {
  cv::dnn::Net net = cv::dnn::readNetFromCaffe(
      kSmallCaffeNetPrototxt, sizeof(kSmallCaffeNetPrototxt) - 1, nullptr, 0);
  struct Weights {
    const char* layer;
    std::vector<int> sizes;
  };
  const Weights weights[] = {{"conv1", {16, 3, 5, 5}},
                             {"conv2", {32, 16, 3, 3}},
                             {"fc6", {256, 32 * 6 * 6}},
                             {"fc7", {128, 256}}};
  cv::RNG rng(22);
  for (const Weights& w : weights) {
    cv::Mat values(static_cast<int>(w.sizes.size()), w.sizes.data(), CV_32F);
    cv::Mat bias(1, w.sizes[0], CV_32F);
    rng.fill(values, cv::RNG::NORMAL, 0, 0.1);
    rng.fill(bias, cv::RNG::NORMAL, 0, 0.05);
    net.getLayer(net.getLayerId(w.layer))->blobs = {values, bias};
  }
  return net;
}

struct Networks {
  std::unique_ptr<OneDnnNetwork> fp32;
  Int8Calibration calibration;
};

Networks CalibratedSmallCaffeNet(cv::dnn::Net& net) {
  Networks networks;
  std::string unsupported;
  networks.fp32 = OneDnnNetwork::Create(net, {1, 3, 27, 27}, {"fc7"}, &unsupported);
  EXPECT_NE(networks.fp32, nullptr) << unsupported;
  if (networks.fp32 != nullptr)
    networks.fp32->Calibrate(RandomBlob(8, 1), 1, &networks.calibration);
  return networks;
}

std::unique_ptr<OneDnnNetwork> Int8SmallCaffeNet(cv::dnn::Net& net,
                                                 const Int8Calibration& calibration) {
  std::string unsupported;
  auto int8 = OneDnnNetwork::Create(net, {1, 3, 27, 27}, {"fc7"}, &unsupported, &calibration);
  EXPECT_NE(int8, nullptr) << unsupported;
  return int8;
}

bool SameValues(const cv::Mat& a, const cv::Mat& b) {
  return a.size == b.size && a.type() == b.type() && cv::norm(a, b, cv::NORM_INF) == 0;
}

TEST(OneDnnThreadsTest, TheSmallCaffeNetChainsInt8InnerProducts) {
  cv::dnn::Net net = SmallCaffeNet();
  Networks networks = CalibratedSmallCaffeNet(net);
  ASSERT_NE(networks.fp32, nullptr);
  const auto int8 = Int8SmallCaffeNet(net, networks.calibration);
  ASSERT_NE(int8, nullptr);
  const std::vector<std::string> steps = int8->Describe();
  ASSERT_EQ(steps.size(), 6u);
  EXPECT_NE(steps[4].find("inner product int8 (int8 out)"), std::string::npos) << steps[4];
  EXPECT_NE(steps[5].find("inner product int8 ->"), std::string::npos) << steps[5];
}

// Planned (batch 1 at Create, batch 8 by the first pass) on this thread, run on another.
TEST(OneDnnThreadsTest, Int8NetworkRunsOnAnotherThreadThanTheOneThatPlannedIt) {
  cv::dnn::Net net = SmallCaffeNet();
  Networks networks = CalibratedSmallCaffeNet(net);
  ASSERT_NE(networks.fp32, nullptr);
  const auto int8 = Int8SmallCaffeNet(net, networks.calibration);
  ASSERT_NE(int8, nullptr);
  const cv::Mat blob = RandomBlob(8, 2);
  const cv::Mat expected = int8->Forward(blob, 1).at(0);
  for (const int batch : {8, 1}) {
    const cv::Mat input = batch == 8 ? blob : RandomBlob(1, 3);
    const cv::Mat serial = batch == 8 ? expected : int8->Forward(input, 1).at(0);
    cv::Mat on_thread;
    std::string error;
    std::thread worker([&] {
      try {
        on_thread = int8->Forward(input, 1).at(0);
      } catch (const std::exception& failure) {
        error = failure.what();
      }
    });
    worker.join();
    ASSERT_EQ(error, "") << "batch " << batch;
    EXPECT_TRUE(SameValues(serial, on_thread)) << "batch " << batch;
  }
}

// Two networks of the same calibration, as two workers or two cameras have: each on its own
// thread, several passes at once, each pass equal to the serial one.
TEST(OneDnnThreadsTest, TwoInt8NetworksRunAtOnceOnTwoThreads) {
  cv::dnn::Net net = SmallCaffeNet();
  Networks networks = CalibratedSmallCaffeNet(net);
  ASSERT_NE(networks.fp32, nullptr);
  std::vector<std::unique_ptr<OneDnnNetwork>> int8;
  std::vector<cv::Mat> inputs, expected;
  for (uint32_t w = 0; w < 2; ++w) {
    int8.push_back(Int8SmallCaffeNet(net, networks.calibration));
    ASSERT_NE(int8.back(), nullptr);
    inputs.push_back(RandomBlob(8, 10 + w));
    expected.push_back(int8.back()->Forward(inputs.back(), 1).at(0));
  }
  constexpr int kPasses = 20;
  std::vector<int> mismatches(2, 0);
  std::vector<std::string> errors(2);
  std::vector<std::thread> workers;
  for (size_t w = 0; w < 2; ++w) {
    workers.emplace_back([&, w] {
      try {
        for (int pass = 0; pass < kPasses; ++pass) {
          if (!SameValues(expected[w], int8[w]->Forward(inputs[w], 1).at(0))) ++mismatches[w];
        }
      } catch (const std::exception& failure) {
        errors[w] = failure.what();
      }
    });
  }
  for (std::thread& worker : workers) worker.join();
  for (size_t w = 0; w < 2; ++w) {
    EXPECT_EQ(errors[w], "") << "worker " << w;
    EXPECT_EQ(mismatches[w], 0) << "worker " << w << ": passes unlike the serial one";
  }
}

}  // namespace
}  // namespace woc
