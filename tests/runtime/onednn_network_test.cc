// The oneDNN engine against OpenCV dnn on the same networks: small generated ones that cover
// each layer kind and the fusion rules, and the real Tiny Darknet on real crops.
#include "woc/runtime/onednn_network.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <opencv2/dnn.hpp>
#include <opencv2/imgcodecs.hpp>
#include <random>

#include "engine_comparison.h"
#include "test_support.h"
#include "tiny_networks.h"

#include "woc/runtime/dnn_feature_extractor.h"
#include "woc/runtime/error.h"
#include "woc/runtime/model_description.h"

namespace woc {
namespace {

cv::Mat RandomBlob(int batch, int channels, int height, int width, uint32_t seed) {
  const int sizes[] = {batch, channels, height, width};
  cv::Mat blob(4, sizes, CV_32F);
  std::mt19937 random(seed);
  std::uniform_real_distribution<float> value(-1.0f, 1.0f);
  for (size_t i = 0; i < blob.total(); ++i) blob.ptr<float>()[i] = value(random);
  return blob;
}

using testing::MaxRelativeErrorPerSample;

std::vector<cv::Mat> OpenCvForward(cv::dnn::Net& net, const cv::Mat& blob,
                                   const std::vector<std::string>& outputs) {
  net.setInput(blob);
  std::vector<cv::Mat> results;
  net.forward(results, std::vector<cv::String>(outputs.begin(), outputs.end()));
  return results;
}

std::vector<int> ShapeOf(const cv::Mat& blob) {
  return std::vector<int>(blob.size.p, blob.size.p + blob.dims);
}

// Runs both engines on `blob` and checks every output to `tolerance` (relative, per sample).
void ExpectSameOutputs(cv::dnn::Net& net, const cv::Mat& blob,
                       const std::vector<std::string>& outputs, double tolerance = 1e-5) {
  std::string unsupported;
  const std::vector<int> input_shape = {1, blob.size[1], blob.size[2], blob.size[3]};
  auto onednn = OneDnnNetwork::Create(net, input_shape, outputs, &unsupported);
  ASSERT_NE(onednn, nullptr) << unsupported;
  const std::vector<cv::Mat> expected = OpenCvForward(net, blob, outputs);
  const std::vector<cv::Mat> actual = onednn->Forward(blob, 0);
  ASSERT_EQ(actual.size(), outputs.size());
  for (size_t i = 0; i < outputs.size(); ++i) {
    EXPECT_EQ(ShapeOf(actual[i]), ShapeOf(expected[i])) << outputs[i];
    EXPECT_LT(MaxRelativeErrorPerSample(expected[i], actual[i]), tolerance) << outputs[i];
  }
}

TEST(OneDnnNetworkTest, MatchesOpenCvOnTheTinyCaffeNetAndFusesWhatItMay) {
  testing::TemporaryDirectory dir;
  const testing::TinyNetwork tiny = testing::TinyNetwork::Random(7);
  const testing::TinyModelFiles files = testing::WriteTinyModel(dir.path(), tiny);
  cv::dnn::Net net = cv::dnn::readNetFromCaffe(files.prototxt.string(), files.caffemodel.string());
  const cv::Mat blob = RandomBlob(3, tiny.channels, tiny.height, tiny.width, 1);

  ExpectSameOutputs(net, blob, {"relu7"});
  ExpectSameOutputs(net, blob, {"prob", "relu1", "relu7"});

  std::string unsupported;
  auto fused = OneDnnNetwork::Create(net, {1, 3, tiny.height, tiny.width}, {"relu7"}, &unsupported);
  ASSERT_NE(fused, nullptr) << unsupported;
  const std::vector<std::string> steps = fused->Describe();
  ASSERT_EQ(steps.size(), 3u);
  EXPECT_EQ(steps[1].rfind("conv1+relu1: convolution", 0), 0u) << steps[1];
  EXPECT_EQ(steps[2].rfind("fc7+relu7: inner product", 0), 0u) << steps[2];
  EXPECT_EQ(fused->multiply_adds_per_sample(),
            int64_t{tiny.conv_filters} * tiny.height * tiny.width * tiny.channels * 9 +
                int64_t{tiny.fc7_outputs} * tiny.fc7_inputs());

  // Asking for the blob before the ReLU keeps the ReLU a step of its own.
  auto apart = OneDnnNetwork::Create(net, {1, 3, tiny.height, tiny.width}, {"fc7", "relu7"},
                                     &unsupported);
  ASSERT_NE(apart, nullptr) << unsupported;
  EXPECT_EQ(apart->Describe().size(), 4u);
  ExpectSameOutputs(net, blob, {"fc7", "relu7"});
}

TEST(OneDnnNetworkTest, EachBatchSizeGivesTheRowsOfSingleCrops) {
  testing::TemporaryDirectory dir;
  const testing::TinyNetwork tiny = testing::TinyNetwork::Random(3);
  const testing::TinyModelFiles files = testing::WriteTinyModel(dir.path(), tiny);
  cv::dnn::Net net = cv::dnn::readNetFromCaffe(files.prototxt.string(), files.caffemodel.string());
  std::string unsupported;
  auto onednn = OneDnnNetwork::Create(net, {1, 3, tiny.height, tiny.width}, {"relu7"}, &unsupported);
  ASSERT_NE(onednn, nullptr) << unsupported;
  const cv::Mat batch = RandomBlob(5, 3, tiny.height, tiny.width, 2);
  for (const int threads : {1, 2}) {
    const cv::Mat together = onednn->Forward(batch, threads)[0];
    for (int n = 0; n < 5; ++n) {
      const cv::Range rows[] = {cv::Range(n, n + 1), cv::Range::all(), cv::Range::all(),
                                cv::Range::all()};
      const cv::Mat one = onednn->Forward(batch(rows).clone(), threads)[0];
      // Kernels for different batch sizes may sum in another order: equal to rounding.
      EXPECT_LT(MaxRelativeErrorPerSample(one, together.row(n)), 1e-5) << "crop " << n;
    }
  }
}

// A parameterless Caffe net: pooling with Caffe's ceil rounding (pool_a: 13 -> 7 with a window
// past the edge) and with explicit padding (pool_b), LRN, concat, global average, softmax.
constexpr char kPoolingPrototxt[] = R"(
name: "pools"
input: "data"
input_shape { dim: 1 dim: 4 dim: 13 dim: 13 }
layer { name: "pool_a" type: "Pooling" bottom: "data" top: "pool_a"
        pooling_param { pool: MAX kernel_size: 2 stride: 2 } }
layer { name: "norm_a" type: "LRN" bottom: "pool_a" top: "norm_a"
        lrn_param { local_size: 3 alpha: 0.5 beta: 0.75 k: 2 } }
layer { name: "pool_b" type: "Pooling" bottom: "data" top: "pool_b"
        pooling_param { pool: MAX kernel_size: 3 stride: 2 pad: 1 } }
layer { name: "relu_b" type: "ReLU" bottom: "pool_b" top: "relu_b"
        relu_param { negative_slope: 0.25 } }
layer { name: "both" type: "Concat" bottom: "norm_a" bottom: "relu_b" top: "both" }
layer { name: "global" type: "Pooling" bottom: "both" top: "global"
        pooling_param { pool: AVE global_pooling: true } }
layer { name: "prob" type: "Softmax" bottom: "global" top: "prob" }
)";

cv::dnn::Net ReadPrototxt(const std::string& text) {
  return cv::dnn::readNetFromCaffe(text.data(), text.size(), nullptr, 0);
}

TEST(OneDnnNetworkTest, MatchesOpenCvOnPoolingLrnConcatAndSoftmax) {
  cv::dnn::Net net = ReadPrototxt(kPoolingPrototxt);
  const cv::Mat blob = RandomBlob(2, 4, 13, 13, 5);
  ExpectSameOutputs(net, blob, {"pool_a", "norm_a", "pool_b", "relu_b", "both", "global", "prob"});
}

TEST(OneDnnNetworkTest, RefusesWhatItCannotRunWithTheLayerAndTheReason) {
  std::string unsupported;
  const std::string tanh = R"(
input: "data"
input_shape { dim: 1 dim: 2 dim: 4 dim: 4 }
layer { name: "squash" type: "TanH" bottom: "data" top: "squash" }
)";
  cv::dnn::Net tanh_net = ReadPrototxt(tanh);
  EXPECT_EQ(OneDnnNetwork::Create(tanh_net, {1, 2, 4, 4}, {"squash"}, &unsupported), nullptr);
  EXPECT_EQ(unsupported, "layer squash (TanH): this engine has no such layer");

  const std::string padded_average = R"(
input: "data"
input_shape { dim: 1 dim: 2 dim: 5 dim: 5 }
layer { name: "smooth" type: "Pooling" bottom: "data" top: "smooth"
        pooling_param { pool: AVE kernel_size: 3 stride: 2 pad: 1 } }
)";
  cv::dnn::Net average_net = ReadPrototxt(padded_average);
  EXPECT_EQ(OneDnnNetwork::Create(average_net, {1, 2, 5, 5}, {"smooth"}, &unsupported), nullptr);
  EXPECT_NE(unsupported.find("layer smooth (Pooling): average pooling with padding"),
            std::string::npos)
      << unsupported;

  EXPECT_THROW(OneDnnNetwork::Create(tanh_net, {1, 2, 4, 4}, {"absent"}, &unsupported), InputError);
}

TEST(OneDnnNetworkTest, MatchesOpenCvOnTheRealTinyDarknet) {
  const auto real = testing::RealDataDir();
  if (!real) GTEST_SKIP() << testing::RealDataMissingMessage();
  const std::filesystem::path model = *real / "models" / "tiny-darknet";
  cv::dnn::Net net = cv::dnn::readNetFromDarknet((model / "tiny.cfg").string(),
                                                 (model / "tiny.weights").string());
  const ModelDescription description =
      LoadModelDescription(testing::SourceDir() / "models" / "tiny-darknet.json");
  std::vector<cv::Mat> crops;
  for (const char* name : {"forklift", "pallet", "human"}) {
    const std::vector<cv::Mat> two = testing::LoadCrops(*real / "crops" / "test" / name, 2);
    crops.insert(crops.end(), two.begin(), two.end());
  }
  ASSERT_EQ(crops.size(), 6u);
  const cv::Mat blob = PreprocessCrops(crops, description.preprocessing, 224, 224);
  // 20 layers deep, the two engines' sums differ in order: the issue's 1e-4 per vector.
  ExpectSameOutputs(net, blob, {"leaky_18", "avgpool_20", "softmax_21"}, 1e-4);

  std::string unsupported;
  auto onednn = OneDnnNetwork::Create(net, {1, 3, 224, 224}, {"leaky_18"}, &unsupported);
  ASSERT_NE(onednn, nullptr) << unsupported;
  // Every convolution takes its batch norm and leaky ReLU with it.
  const std::vector<std::string> steps = onednn->Describe();
  EXPECT_EQ(steps[1].rfind("conv_0+bn_0+leaky_1: convolution", 0), 0u) << steps[1];
  EXPECT_EQ(steps.back().rfind("conv_17+bn_17+leaky_18: convolution", 0), 0u) << steps.back();
}

}  // namespace
}  // namespace woc
