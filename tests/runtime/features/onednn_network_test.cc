// The oneDNN engine against OpenCV dnn on the same networks: small generated ones that cover
// each layer kind and the fusion rules, and the real Tiny Darknet on real crops.
#include "woc/runtime/features/onednn_network.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <opencv2/dnn.hpp>
#include <opencv2/imgcodecs.hpp>
#include <random>
#include <set>

#include "engine_comparison.h"
#include "test_support.h"
#include "tiny_networks.h"

#include "woc/runtime/base/error.h"
#include "woc/runtime/features/dnn_feature_extractor.h"
#include "woc/runtime/features/model_description.h"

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

// The tests' tiny Caffe network with random weights (tiny_networks.h), written and read back.
struct TinyCaffeNet {
  explicit TinyCaffeNet(uint32_t seed) : tiny(testing::TinyNetwork::Random(seed)) {
    const testing::TinyModelFiles files = testing::WriteTinyModel(dir.path(), tiny);
    net = cv::dnn::readNetFromCaffe(files.prototxt.string(), files.caffemodel.string());
  }
  testing::TemporaryDirectory dir;
  testing::TinyNetwork tiny;
  cv::dnn::Net net;
};

// The real Tiny Darknet of ../shared/realdata, read by OpenCV.
cv::dnn::Net ReadRealTinyDarknet(const std::filesystem::path& real) {
  const std::filesystem::path model = real / "models" / "tiny-darknet";
  return cv::dnn::readNetFromDarknet((model / "tiny.cfg").string(),
                                     (model / "tiny.weights").string());
}

// The first `per_class` real crops of each class in `split`, preprocessed for Tiny Darknet.
cv::Mat RealCropsBlob(const std::filesystem::path& real, const char* split, size_t per_class) {
  const ModelDescription description =
      LoadModelDescription(testing::SourceDir() / "models" / "tiny-darknet.json");
  std::vector<cv::Mat> crops;
  for (const char* name : {"forklift", "pallet", "human"}) {
    const std::vector<cv::Mat> some = testing::LoadCrops(real / "crops" / split / name, per_class);
    crops.insert(crops.end(), some.begin(), some.end());
  }
  return PreprocessCrops(crops, description.preprocessing, 224, 224);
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
  const TinyCaffeNet model(7);
  const testing::TinyNetwork& tiny = model.tiny;
  cv::dnn::Net net = model.net;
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
  const TinyCaffeNet model(3);
  const testing::TinyNetwork& tiny = model.tiny;
  cv::dnn::Net net = model.net;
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
  cv::dnn::Net net = ReadRealTinyDarknet(*real);
  const cv::Mat blob = RealCropsBlob(*real, "test", 2);
  ASSERT_EQ(blob.size[0], 6);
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

// int8: calibrated on some crops, a network's outputs stay close to FP32's on others; the
// first convolution stays FP32 and every later weighted step is quantized.
TEST(OneDnnNetworkTest, Int8StaysCloseToFp32OnTheTinyCaffeNet) {
  const TinyCaffeNet model(11);
  const testing::TinyNetwork& tiny = model.tiny;
  cv::dnn::Net net = model.net;
  std::string unsupported;
  auto fp32 = OneDnnNetwork::Create(net, {1, 3, tiny.height, tiny.width}, {"relu7"}, &unsupported);
  ASSERT_NE(fp32, nullptr) << unsupported;
  EXPECT_EQ(fp32->QuantizableSteps(), std::vector<std::string>{"fc7+relu7"});

  Int8Calibration calibration;
  fp32->Calibrate(RandomBlob(16, 3, tiny.height, tiny.width, 4), 1, &calibration);
  EXPECT_EQ(calibration.samples, 16);
  ASSERT_EQ(calibration.input_ranges.count("fc7+relu7"), 1u);
  EXPECT_GT(calibration.input_ranges.at("fc7+relu7"), 0.0f);

  auto int8 = OneDnnNetwork::Create(net, {1, 3, tiny.height, tiny.width}, {"relu7"},
                                    &unsupported, &calibration);
  ASSERT_NE(int8, nullptr) << unsupported;
  EXPECT_TRUE(int8->int8());
  EXPECT_FALSE(fp32->int8());
  const std::vector<std::string> steps = int8->Describe();
  EXPECT_EQ(steps[1].find("int8"), std::string::npos) << steps[1];
  EXPECT_NE(steps[2].find("inner product int8"), std::string::npos) << steps[2];

  const cv::Mat other = RandomBlob(4, 3, tiny.height, tiny.width, 5);
  const cv::Mat expected = fp32->Forward(other, 1)[0];
  const cv::Mat actual = int8->Forward(other, 1)[0];
  const double error = MaxRelativeErrorPerSample(expected, actual);
  EXPECT_LT(error, 0.03);
  EXPECT_GT(error, 0.0) << "int8 gave FP32's values exactly: it did not run";
}

TEST(OneDnnNetworkTest, Int8RefusesACalibrationThatDoesNotFit) {
  const TinyCaffeNet model(12);
  const testing::TinyNetwork& tiny = model.tiny;
  cv::dnn::Net net = model.net;
  std::string unsupported;
  Int8Calibration other_network;
  other_network.input_ranges["conv_3+leaky_4"] = 2.0f;
  try {
    OneDnnNetwork::Create(net, {1, 3, tiny.height, tiny.width}, {"relu7"}, &unsupported,
                          &other_network);
    ADD_FAILURE() << "a calibration without the step's range was accepted";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("no input range for step \"fc7+relu7\""),
              std::string::npos) << error.what();
  }
  Int8Calibration zero;
  zero.input_ranges["fc7+relu7"] = 0.0f;
  try {
    OneDnnNetwork::Create(net, {1, 3, tiny.height, tiny.width}, {"relu7"}, &unsupported, &zero);
    ADD_FAILURE() << "a zero range was accepted";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("positive input range"), std::string::npos)
        << error.what();
  }
}

// conv_a reads the input (FP32); conv_b -> max pool -> conv_c and conv_c -> fc run on int8 and
// hand int8 to each other; fc is requested, so it gives FP32.
constexpr char kChainPrototxt[] = R"(
name: "chain"
input: "data"
input_shape { dim: 1 dim: 3 dim: 20 dim: 20 }
layer { name: "conv_a" type: "Convolution" bottom: "data" top: "conv_a"
        convolution_param { num_output: 8 kernel_size: 3 pad: 1 } }
layer { name: "relu_a" type: "ReLU" bottom: "conv_a" top: "conv_a" }
layer { name: "conv_b" type: "Convolution" bottom: "conv_a" top: "conv_b"
        convolution_param { num_output: 16 kernel_size: 3 pad: 1 } }
layer { name: "relu_b" type: "ReLU" bottom: "conv_b" top: "conv_b" relu_param { negative_slope: 0.1 } }
layer { name: "pool_b" type: "Pooling" bottom: "conv_b" top: "pool_b"
        pooling_param { pool: MAX kernel_size: 2 stride: 2 } }
layer { name: "conv_c" type: "Convolution" bottom: "pool_b" top: "conv_c"
        convolution_param { num_output: 16 kernel_size: 1 } }
layer { name: "relu_c" type: "ReLU" bottom: "conv_c" top: "conv_c" }
layer { name: "fc" type: "InnerProduct" bottom: "conv_c" top: "fc" inner_product_param { num_output: 10 } }
)";

TEST(OneDnnNetworkTest, Int8StepsHandInt8ToEachOtherAndStayCloseToFp32) {
  cv::dnn::Net net = ReadPrototxt(kChainPrototxt);
  cv::RNG rng(21);
  for (const char* name : {"conv_a", "conv_b", "conv_c", "fc"}) {
    const auto layer = net.getLayer(net.getLayerId(name));
    const bool fc = std::string(name) == "fc";
    const int outputs = std::string(name) == "conv_a" ? 8 : fc ? 10 : 16;
    const int inputs = std::string(name) == "conv_a" ? 3 : std::string(name) == "conv_b" ? 8 : 16;
    const int kernel = std::string(name) == "conv_c" ? 1 : 3;
    const int conv_sizes[] = {outputs, inputs, kernel, kernel};
    const int fc_sizes[] = {outputs, 16 * 10 * 10};
    cv::Mat weights = fc ? cv::Mat(2, fc_sizes, CV_32F) : cv::Mat(4, conv_sizes, CV_32F);
    cv::Mat bias(1, outputs, CV_32F);
    rng.fill(weights, cv::RNG::NORMAL, 0, 0.3);
    rng.fill(bias, cv::RNG::NORMAL, 0, 0.1);
    layer->blobs = {weights, bias};
  }
  std::string unsupported;
  auto fp32 = OneDnnNetwork::Create(net, {1, 3, 20, 20}, {"fc"}, &unsupported);
  ASSERT_NE(fp32, nullptr) << unsupported;
  Int8Calibration calibration;
  fp32->Calibrate(RandomBlob(8, 3, 20, 20, 6), 1, &calibration);
  auto int8 = OneDnnNetwork::Create(net, {1, 3, 20, 20}, {"fc"}, &unsupported, &calibration);
  ASSERT_NE(int8, nullptr) << unsupported;
  const std::vector<std::string> steps = int8->Describe();
  ASSERT_EQ(steps.size(), 6u);
  EXPECT_EQ(steps[1].find("int8"), std::string::npos) << steps[1];
  EXPECT_NE(steps[2].find("convolution int8 (int8 out)"), std::string::npos) << steps[2];
  EXPECT_NE(steps[4].find("convolution int8 (int8 out)"), std::string::npos) << steps[4];
  EXPECT_NE(steps[5].find("inner product int8 ->"), std::string::npos) << steps[5];

  for (const int batch : {1, 4}) {
    const cv::Mat other = RandomBlob(batch, 3, 20, 20, 7);
    const cv::Mat expected = fp32->Forward(other, 1)[0];
    const cv::Mat actual = int8->Forward(other, 1)[0];
    for (int row = 0; row < batch; ++row) {
      const double error = cv::norm(expected.row(row), actual.row(row)) / cv::norm(expected.row(row));
      EXPECT_LT(error, 0.05) << "batch " << batch << ", crop " << row;
      EXPECT_GT(error, 0.0);
    }
  }
}

// Every int8 kernel of the real Tiny Darknet, one at a time: with one step on int8 and the rest
// FP32, the features stay within 10 % (relative L2, mean over crops) of FP32's. A wrong scale,
// bias or compensation would move them by far more; how far all steps together may go is
// DnnFeatureExtractor::CalibrateInt8's choice (tested with the extractor).
TEST(OneDnnNetworkTest, EachInt8StepAloneStaysCloseToFp32OnTheRealTinyDarknet) {
  const auto real = testing::RealDataDir();
  if (!real) GTEST_SKIP() << testing::RealDataMissingMessage();
  cv::dnn::Net net = ReadRealTinyDarknet(*real);
  std::string unsupported;
  auto fp32 = OneDnnNetwork::Create(net, {1, 3, 224, 224}, {"leaky_18"}, &unsupported);
  ASSERT_NE(fp32, nullptr) << unsupported;
  Int8Calibration calibration;
  fp32->Calibrate(RealCropsBlob(*real, "train", 8), 0, &calibration);
  const std::vector<std::string> steps = fp32->QuantizableSteps();
  ASSERT_EQ(steps.size(), 13u);  // Every convolution but the first.
  EXPECT_EQ(calibration.input_ranges.size(), steps.size());
  const cv::Mat test = RealCropsBlob(*real, "test", 4);
  const cv::Mat expected = PoolBlob(fp32->Forward(test, 0)[0], FeaturePooling::kSpatialMean);
  for (const std::string& step : steps) {
    Int8Calibration alone = calibration;
    alone.fp32_steps = std::set<std::string>(steps.begin(), steps.end());
    alone.fp32_steps.erase(step);
    auto int8 = OneDnnNetwork::Create(net, {1, 3, 224, 224}, {"leaky_18"}, &unsupported, &alone);
    ASSERT_NE(int8, nullptr) << unsupported;
    const cv::Mat actual = PoolBlob(int8->Forward(test, 0)[0], FeaturePooling::kSpatialMean);
    double error = 0;
    for (int row = 0; row < expected.rows; ++row) {
      error += cv::norm(expected.row(row), actual.row(row)) / cv::norm(expected.row(row));
    }
    error /= expected.rows;
    EXPECT_LT(error, 0.1) << step;
    EXPECT_GT(error, 0.0) << step << " gave FP32's values exactly: it did not run on int8";
  }
}

}  // namespace
}  // namespace woc
