// CNN features through OpenCV's dnn module, checked against the tiny networks' reference forward
// pass: preprocessing, Caffe's in-place ReLU, pooling, ONNX == Caffe, batching, refused inputs.
#include "woc/runtime/features/dnn_feature_extractor.h"

#include <functional>
#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>
#include <random>

#include "error_message.h"
#include "test_support.h"
#include "tiny_networks.h"

#include "woc/runtime/base/error.h"

namespace woc {
namespace {

using Json = nlohmann::json;

std::vector<cv::Mat> RandomCrops(int count, int width, int height, uint32_t seed) {
  cv::RNG rng(seed);
  std::vector<cv::Mat> crops;
  for (int i = 0; i < count; ++i) {
    cv::Mat crop(height, width, CV_8UC3);
    rng.fill(crop, cv::RNG::UNIFORM, 0, 256);
    crops.push_back(crop);
  }
  return crops;
}

// The tiny model's input for a crop of exactly the input size, computed here from the
// description's rule: (pixel - mean[c]) * scale in BGR order, C,H,W layout.
std::vector<float> ExpectedInput(const cv::Mat& crop) {
  std::vector<float> input;
  for (int c = 0; c < 3; ++c) {
    for (int y = 0; y < crop.rows; ++y) {
      for (int x = 0; x < crop.cols; ++x) {
        input.push_back((crop.at<cv::Vec3b>(y, x)[c] - testing::kTinyMean[c]) *
                        testing::kTinyScale);
      }
    }
  }
  return input;
}

void ExpectRowNear(const cv::Mat& features,
                   int row,
                   const std::vector<float>& expected,
                   double tolerance,
                   const std::string& what) {
  ASSERT_EQ(features.cols, static_cast<int>(expected.size())) << what;
  for (int j = 0; j < features.cols; ++j) {
    EXPECT_NEAR(features.at<float>(row, j), expected[j], tolerance)
        << what << " row " << row << " col " << j;
  }
}

class DnnFeatureExtractorTest : public ::testing::Test {
 protected:
  void SetUp() override { files_ = testing::WriteTinyModel(dir_.path(), net_); }

  ResolvedModel Resolve() const {
    return ResolveModel(LoadModelDescription(files_.description), {dir_.path()});
  }
  DnnFeatureExtractor Make(std::vector<std::string> layers, int batch_size = 8,
                           std::optional<InferenceEngine> engine = std::nullopt) const {
    DnnExtractorOptions options;
    options.layers = std::move(layers);
    options.batch_size = batch_size;
    options.engine = engine;
    return DnnFeatureExtractor(Resolve(), options);
  }
  void WriteDescription(const Json& json) const {
    testing::WriteTextFile(files_.description, json.dump(2));
  }

  testing::TemporaryDirectory dir_;
  testing::TinyNetwork net_ = testing::TinyNetwork::Random(5);
  testing::TinyModelFiles files_;
};

TEST(PreprocessTest, StretchSubtractsMeanScalesAndOrdersChannels) {
  const cv::Mat crop = RandomCrops(1, 5, 4, 3)[0];
  Preprocessing preprocessing;
  preprocessing.mean[0] = 1;
  preprocessing.mean[1] = 2;
  preprocessing.mean[2] = 3;
  preprocessing.scale = 0.5;
  for (const ChannelOrder order : {ChannelOrder::kBgr, ChannelOrder::kRgb}) {
    preprocessing.channel_order = order;
    const cv::Mat blob = PreprocessCrops({crop}, preprocessing, 5, 4);
    ASSERT_EQ(blob.dims, 4);
    EXPECT_EQ(blob.size[0], 1);
    EXPECT_EQ(blob.size[1], 3);
    EXPECT_EQ(blob.size[2], 4);
    EXPECT_EQ(blob.size[3], 5);
    for (int c = 0; c < 3; ++c) {
      const int bgr_channel = order == ChannelOrder::kRgb ? 2 - c : c;
      for (int y = 0; y < 4; ++y) {
        for (int x = 0; x < 5; ++x) {
          const float expected =
              (crop.at<cv::Vec3b>(y, x)[bgr_channel] - static_cast<float>(preprocessing.mean[c])) *
              0.5f;
          EXPECT_FLOAT_EQ(blob.ptr<float>(0, c)[y * 5 + x], expected);
        }
      }
    }
  }
}

TEST(PreprocessTest, ShorterSideCenterCropKeepsTheMiddle) {
  // Columns (or rows) numbered by their value; already at the target height, so only the crop acts.
  cv::Mat wide(6, 12, CV_8UC3);
  for (int x = 0; x < 12; ++x) wide.col(x).setTo(cv::Scalar::all(10 * x));
  Preprocessing preprocessing;
  preprocessing.resize = ResizePolicy::kShorterSideCenterCrop;
  cv::Mat blob = PreprocessCrops({wide}, preprocessing, 6, 6);
  for (int x = 0; x < 6; ++x) EXPECT_FLOAT_EQ(blob.ptr<float>(0, 1)[2 * 6 + x], 10.0f * (x + 3));

  const cv::Mat tall = wide.t();
  blob = PreprocessCrops({tall}, preprocessing, 6, 6);
  for (int y = 0; y < 6; ++y) EXPECT_FLOAT_EQ(blob.ptr<float>(0, 0)[y * 6 + 1], 10.0f * (y + 3));

  // Stretch instead squeezes the whole width in: the first column stays the first.
  preprocessing.resize = ResizePolicy::kStretch;
  blob = PreprocessCrops({wide}, preprocessing, 6, 6);
  EXPECT_LT(blob.ptr<float>(0, 0)[0], 10.0f);
}

TEST(PreprocessTest, AcceptsGrayAndBgraAndRefusesOtherCrops) {
  const cv::Mat gray(6, 6, CV_8UC1, cv::Scalar(77));
  const cv::Mat bgra(6, 6, CV_8UC4, cv::Scalar(1, 2, 3, 200));
  const cv::Mat blob = PreprocessCrops({gray, bgra}, Preprocessing{}, 6, 6);
  EXPECT_FLOAT_EQ(blob.ptr<float>(0, 2)[0], 77.0f);
  EXPECT_FLOAT_EQ(blob.ptr<float>(1, 0)[0], 1.0f);
  EXPECT_FLOAT_EQ(blob.ptr<float>(1, 2)[0], 3.0f);

  for (const cv::Mat& bad : {cv::Mat(), cv::Mat(6, 6, CV_16UC3), cv::Mat(6, 6, CV_8UC2)}) {
    EXPECT_THROW(PreprocessCrops({gray, bad}, Preprocessing{}, 6, 6), InputError);
    const std::string message = testing::ErrorMessage([&] {
      PreprocessCrops({gray, bad}, Preprocessing{}, 6, 6);
    });
    EXPECT_NE(message.find("crop 1"), std::string::npos) << message;
  }
}

TEST(PoolBlobTest, PoolsOverSpaceOrFlattens) {
  const int sizes[] = {2, 3, 2, 2};
  cv::Mat blob(4, sizes, CV_32F);
  for (int i = 0; i < 24; ++i) blob.ptr<float>()[i] = static_cast<float>(i);
  const cv::Mat flat = PoolBlob(blob, FeaturePooling::kNone);
  EXPECT_EQ(flat.rows, 2);
  EXPECT_EQ(flat.cols, 12);
  EXPECT_FLOAT_EQ(flat.at<float>(1, 0), 12.0f);
  const cv::Mat mean = PoolBlob(blob, FeaturePooling::kSpatialMean);
  EXPECT_EQ(mean.cols, 3);
  EXPECT_FLOAT_EQ(mean.at<float>(0, 1), (4 + 5 + 6 + 7) / 4.0f);
  const cv::Mat max = PoolBlob(blob, FeaturePooling::kSpatialMax);
  EXPECT_FLOAT_EQ(max.at<float>(1, 2), 23.0f);
}

TEST_F(DnnFeatureExtractorTest, CaffeFeaturesMatchTheReferenceLoopsOnBothEngines) {
  for (const InferenceEngine engine : {InferenceEngine::kOpenCv, InferenceEngine::kOneDnn}) {
    SCOPED_TRACE(std::string(ToString(engine)));
    DnnFeatureExtractor extractor =
        Make({"fc7", "fc7_pre_relu", "conv1", "conv1_mean", "conv1_max", "prob"}, 8, engine);
    EXPECT_EQ(extractor.engine(), ToString(engine));
    EXPECT_EQ(extractor.engine_note(), "");
    const std::vector<cv::Mat> crops = RandomCrops(3, 6, 6, 21);
    const std::vector<cv::Mat> features = extractor.ExtractLayers(crops);
    ASSERT_EQ(features.size(), 6u);
    bool saw_negative_pre_relu = false;
    for (int i = 0; i < 3; ++i) {
      const testing::TinyNetworkOutputs expected = net_.Forward(ExpectedInput(crops[i]));
      ExpectRowNear(features[0], i, expected.relu7, 1e-4, "fc7");
      ExpectRowNear(features[1], i, expected.fc7, 1e-4, "fc7_pre_relu");
      ExpectRowNear(features[2], i, expected.relu1, 1e-4, "conv1");
      std::vector<float> mean(4, 0.0f), max(4, 0.0f);
      for (int f = 0; f < 4; ++f) {
        for (int p = 0; p < 36; ++p) {
          mean[f] += expected.relu1[f * 36 + p] / 36.0f;
          max[f] = std::max(max[f], expected.relu1[f * 36 + p]);
        }
      }
      ExpectRowNear(features[3], i, mean, 1e-4, "conv1_mean");
      ExpectRowNear(features[4], i, max, 1e-4, "conv1_max");
      ExpectRowNear(features[5], i, expected.prob, 1e-5, "prob");
      for (const float value : expected.fc7) saw_negative_pre_relu |= value < 0;
    }
    // Otherwise the ReLU test below would prove nothing.
    EXPECT_TRUE(saw_negative_pre_relu);
  }
}

TEST_F(DnnFeatureExtractorTest, AutoUsesOneDnnWhereItCanAndSaysWhyNot) {
  EXPECT_EQ(Make({"fc7"}).engine(), "onednn");
  // OpenCV reads the ONNX copy with a Flatten layer, which the oneDNN engine does not run.
  std::filesystem::remove(files_.caffemodel);
  DnnFeatureExtractor onnx = Make({"fc7"});
  EXPECT_EQ(onnx.engine(), "opencv");
  EXPECT_NE(onnx.engine_note().find("(Flatten): this engine has no such layer"), std::string::npos)
      << onnx.engine_note();
  const std::string refused =
      testing::ErrorMessage([&] { Make({"fc7"}, 8, InferenceEngine::kOneDnn); });
  EXPECT_NE(refused.find("tiny.onnx"), std::string::npos) << refused;
  EXPECT_NE(refused.find("engine onednn cannot run the network"), std::string::npos) << refused;
  EXPECT_NE(refused.find("Flatten"), std::string::npos) << refused;
}

TEST_F(DnnFeatureExtractorTest, TheDescriptionChoosesTheEngineUnlessTheCallerDoes) {
  Json json = testing::TinyModelDescription(files_, net_);
  json["engine"] = "opencv";
  WriteDescription(json);
  EXPECT_EQ(Make({"fc7"}).engine(), "opencv");
  EXPECT_EQ(Make({"fc7"}, 8, InferenceEngine::kOneDnn).engine(), "onednn");
  json["engine"] = "gpu";
  WriteDescription(json);
  const std::string message = testing::ErrorMessage([&] { Resolve(); });
  EXPECT_NE(message.find("engine: expected an inference engine (auto | opencv | onednn), found "
                         "\"gpu\""),
            std::string::npos)
      << message;
}

// Caffe's blob fc7 after a forward pass is ReLU(fc7): the description's "fc7" reads OpenCV's
// relu7 output and must never give a negative value, also when read alone (OpenCV may then fuse
// the ReLU into the inner product).
TEST_F(DnnFeatureExtractorTest, Fc7IsAfterTheInPlaceRelu) {
  DnnFeatureExtractor extractor = Make({});
  EXPECT_EQ(extractor.identity().layer, "relu7");
  const std::vector<cv::Mat> crops = RandomCrops(6, 6, 6, 8);
  const cv::Mat features = extractor.Extract(crops);
  ASSERT_EQ(features.cols, 5);
  int zeros = 0;
  for (int i = 0; i < features.rows; ++i) {
    const testing::TinyNetworkOutputs expected = net_.Forward(ExpectedInput(crops[i]));
    for (int j = 0; j < 5; ++j) {
      EXPECT_GE(features.at<float>(i, j), 0.0f);
      EXPECT_NEAR(features.at<float>(i, j), std::max(expected.fc7[j], 0.0f), 1e-4);
      zeros += expected.fc7[j] < 0;
    }
  }
  EXPECT_GT(zeros, 0);

  // And OpenCV's own fc7 output, read alone, is before the ReLU.
  const cv::Mat pre_relu = Make({"fc7_pre_relu"}).Extract(crops);
  double min_value = 0;
  cv::minMaxLoc(pre_relu, &min_value);
  EXPECT_LT(min_value, 0.0);
}

TEST_F(DnnFeatureExtractorTest, OnnxCopyGivesTheCaffeFeatures) {
  const std::vector<std::string> layers = {"fc7", "fc7_pre_relu", "conv1_max", "prob"};
  DnnFeatureExtractor caffe = Make(layers);
  std::filesystem::remove(files_.caffemodel);  // Now only the ONNX alternative is complete.
  DnnFeatureExtractor onnx = Make(layers);
  EXPECT_EQ(onnx.model().variant().name, "onnx");
  EXPECT_EQ(onnx.identity().layer, "fc7_2");
  EXPECT_NE(onnx.identity().model_sha256, caffe.identity().model_sha256);
  const std::vector<cv::Mat> crops = RandomCrops(5, 6, 6, 13);
  const std::vector<cv::Mat> from_caffe = caffe.ExtractLayers(crops);
  const std::vector<cv::Mat> from_onnx = onnx.ExtractLayers(crops);
  for (size_t i = 0; i < layers.size(); ++i) {
    EXPECT_LT(cv::norm(from_caffe[i], from_onnx[i], cv::NORM_INF), 1e-5) << layers[i];
  }
}

TEST_F(DnnFeatureExtractorTest, BatchesGiveTheRowsOfSingleCrops) {
  const std::vector<cv::Mat> crops = RandomCrops(11, 9, 7, 4);  // Resized: not the input size.
  for (const InferenceEngine engine : {InferenceEngine::kOpenCv, InferenceEngine::kOneDnn}) {
    SCOPED_TRACE(std::string(ToString(engine)));
    DnnFeatureExtractor batched = Make({"fc7", "conv1_mean"}, 4, engine);
    DnnFeatureExtractor single = Make({"fc7", "conv1_mean"}, 1, engine);
    const std::vector<cv::Mat> a = batched.ExtractLayers(crops);
    const std::vector<cv::Mat> b = single.ExtractLayers(crops);
    for (size_t i = 0; i < a.size(); ++i) {
      ASSERT_EQ(a[i].rows, 11);
      EXPECT_LT(cv::norm(a[i], b[i], cv::NORM_INF), 1e-5);
    }
    // Each row is its crop's, whatever else is in the batch.
    const cv::Mat alone = single.Extract({crops[6]});
    EXPECT_LT(cv::norm(alone.row(0), a[0].row(6), cv::NORM_INF), 1e-5);
    // Extract() is the first layer of ExtractLayers().
    EXPECT_LT(cv::norm(batched.Extract(crops), a[0], cv::NORM_INF), 1e-6);
  }
}

TEST_F(DnnFeatureExtractorTest, TenThousandCropsAreSplitIntoBatches) {
  const std::vector<cv::Mat> crops = RandomCrops(10000, 6, 6, 8);
  for (const InferenceEngine engine : {InferenceEngine::kOpenCv, InferenceEngine::kOneDnn}) {
    DnnFeatureExtractor extractor = Make({"fc7"}, 4096, engine);  // 4096 + 4096 + 1808.
    const cv::Mat features = extractor.Extract(crops);
    ASSERT_EQ(features.rows, 10000) << ToString(engine);
    const cv::Mat last = extractor.Extract({crops.back()});
    EXPECT_LT(cv::norm(last.row(0), features.row(9999), cv::NORM_INF), 1e-5) << ToString(engine);
  }
}

TEST_F(DnnFeatureExtractorTest, NoCropsGiveNoRows) {
  DnnFeatureExtractor extractor = Make({"fc7"});
  const cv::Mat features = extractor.Extract({});
  EXPECT_EQ(features.rows, 0);
  EXPECT_EQ(features.cols, 5);
}

TEST_F(DnnFeatureExtractorTest, IdentityNamesModelLayerAndPreprocessing) {
  DnnFeatureExtractor extractor = Make({"conv1_mean", "conv1_max"});
  const FeatureIdentity& identity = extractor.identity();
  EXPECT_EQ(identity.model_name, "tiny");
  EXPECT_EQ(identity.layer, "relu1");
  EXPECT_EQ(identity.dimension, 4);
  EXPECT_EQ(identity.model_sha256, Resolve().model_sha256);
  EXPECT_EQ(identity.preprocessing,
            "input=6x6 resize=stretch interpolation=linear channel_order=bgr mean=10,20,30 "
            "scale=0.00999999978 blob=relu1 pooling=spatial_mean");
  ASSERT_EQ(extractor.layer_identities().size(), 2u);
  EXPECT_FALSE(extractor.layer_identities()[1] == identity);  // Same blob, other pooling.
  EXPECT_EQ(extractor.blob_shapes()[0], (std::vector<int>{1, 4, 6, 6}));
}

// The thread count is the extractor's own: no forward pass, on either engine, changes OpenCV's
// process-wide count, which belongs to the process's owner (the command line's --threads).
TEST_F(DnnFeatureExtractorTest, AForwardPassLeavesOpenCvsThreadCountAsItWas) {
  const int before = cv::getNumThreads();
  cv::setNumThreads(3);
  for (const InferenceEngine engine : {InferenceEngine::kOpenCv, InferenceEngine::kOneDnn}) {
    DnnExtractorOptions options;
    options.threads = 1;
    options.engine = engine;
    DnnFeatureExtractor extractor(Resolve(), options);
    extractor.Extract(RandomCrops(2, 6, 6, 1));
    EXPECT_EQ(cv::getNumThreads(), 3) << extractor.engine();
    EXPECT_EQ(extractor.threads(), 1) << extractor.engine();
  }
  cv::setNumThreads(before);
}

TEST_F(DnnFeatureExtractorTest, BadOptionsAreUsageErrors) {
  DnnExtractorOptions options;
  options.batch_size = 0;
  EXPECT_THROW(options.Check(), UsageError);
  options.batch_size = 1;
  options.threads = -1;
  EXPECT_THROW(options.Check(), UsageError);
  EXPECT_THROW(Make({"fc9"}), UsageError);
}

TEST_F(DnnFeatureExtractorTest, TruncatedCaffemodelNamesTheFile) {
  const std::string model = net_.CaffeModel();
  testing::WriteBinaryFile(files_.caffemodel,
                           std::string_view(model).substr(0, model.size() - 100));
  // A description that matches the truncated file, so OpenCV itself has to refuse it.
  Json json = testing::TinyModelDescription(files_, net_);
  WriteDescription(json);
  EXPECT_THROW(Make({}), InputError);
  const std::string message = testing::ErrorMessage([&] { Make({}); });
  EXPECT_NE(message.find(files_.caffemodel.string()), std::string::npos) << message;
  EXPECT_NE(message.find("cannot read"), std::string::npos) << message;
}

TEST_F(DnnFeatureExtractorTest, PrototxtWithoutTheLayerNamesFileAndBlob) {
  testing::WriteBinaryFile(files_.prototxt, net_.CaffePrototxt(/*with_fc7=*/false));
  WriteDescription(testing::TinyModelDescription(files_, net_));
  EXPECT_THROW(Make({"fc7"}), InputError);
  const std::string message = testing::ErrorMessage([&] { Make({"fc7"}); });
  EXPECT_NE(message.find(files_.prototxt.string()), std::string::npos) << message;
  EXPECT_NE(message.find("\"relu7\" (tiny.json layers[0].blob)"), std::string::npos) << message;
  EXPECT_NE(message.find("relu1"), std::string::npos) << message;  // What the network has.
  // A layer that the short network still has works.
  EXPECT_EQ(Make({"conv1_mean"}).dimension(), 4);
}

TEST_F(DnnFeatureExtractorTest, DimensionNotAsDescribedNamesBoth) {
  Json json = testing::TinyModelDescription(files_, net_);
  json["layers"][0]["dimension"] = 6;
  WriteDescription(json);
  EXPECT_THROW(Make({}), InputError);
  const std::string message = testing::ErrorMessage([&] { Make({}); });
  EXPECT_NE(message.find("expected 6 values"), std::string::npos) << message;
  EXPECT_NE(message.find("found 5"), std::string::npos) << message;
  EXPECT_NE(message.find("tiny.json layers[0].dimension"), std::string::npos) << message;
  EXPECT_NE(message.find(files_.prototxt.string()), std::string::npos) << message;
}

TEST_F(DnnFeatureExtractorTest, InputSizeTheNetworkCannotTakeNamesTheFile) {
  Json json = testing::TinyModelDescription(files_, net_);
  json["input"]["width"] = 7;  // fc7 expects 4 x 6 x 6 inputs.
  WriteDescription(json);
  EXPECT_THROW(Make({}), InputError);
  const std::string message = testing::ErrorMessage([&] { Make({}); });
  EXPECT_NE(message.find("7x6"), std::string::npos) << message;
  EXPECT_NE(message.find(files_.prototxt.string()), std::string::npos) << message;
}

std::vector<float> Normalized(std::vector<float> values) {
  double squares = 0;
  for (const float value : values) squares += double{value} * value;
  for (float& value : values) value = static_cast<float>(value / std::sqrt(squares));
  return values;
}

// conv1+fc7 by hand from the reference pass: relu1's 4 channel means, then the means of its 2 x 2
// grid of 3 x 3 cells (cell-major, channels innermost), scaled to unit length; then relu7.
std::vector<float> HandMadeConv1Fc7(const testing::TinyNetworkOutputs& outputs) {
  std::vector<float> pyramid;
  const auto cell_mean = [&](int channel, int y0, int y1, int x0, int x1) {
    double sum = 0;
    for (int y = y0; y < y1; ++y) {
      for (int x = x0; x < x1; ++x) sum += outputs.relu1[(channel * 6 + y) * 6 + x];
    }
    return static_cast<float>(sum / ((y1 - y0) * (x1 - x0)));
  };
  for (int c = 0; c < 4; ++c) pyramid.push_back(cell_mean(c, 0, 6, 0, 6));
  for (int row = 0; row < 2; ++row) {
    for (int column = 0; column < 2; ++column) {
      for (int c = 0; c < 4; ++c) {
        pyramid.push_back(cell_mean(c, 3 * row, 3 * row + 3, 3 * column, 3 * column + 3));
      }
    }
  }
  std::vector<float> feature = Normalized(pyramid);
  feature.insert(feature.end(), outputs.relu7.begin(), outputs.relu7.end());
  return feature;
}

// A crop whose right half mirrors its left half.
cv::Mat SymmetricCrop(uint32_t seed) {
  cv::Mat crop = RandomCrops(1, 6, 6, seed)[0];
  cv::Mat left = crop.colRange(0, 3);
  cv::flip(left, crop.colRange(3, 6), 1);
  return crop;
}

TEST_F(DnnFeatureExtractorTest, RecipeFeaturesArePooledAndConcatenatedBlobs) {
  WriteDescription(testing::WithTinyRecipes(testing::TinyModelDescription(files_, net_)));
  for (const InferenceEngine engine : {InferenceEngine::kOpenCv, InferenceEngine::kOneDnn}) {
    SCOPED_TRACE(std::string(ToString(engine)));
    DnnFeatureExtractor extractor = Make({"conv1+fc7", "conv1-meanmax"}, 8, engine);
    const std::vector<cv::Mat> crops = RandomCrops(3, 6, 6, 17);
    const std::vector<cv::Mat> features = extractor.ExtractLayers(crops);
    ASSERT_EQ(features.size(), 2u);
    for (int i = 0; i < 3; ++i) {
      const testing::TinyNetworkOutputs expected = net_.Forward(ExpectedInput(crops[i]));
      ExpectRowNear(features[0], i, HandMadeConv1Fc7(expected), 1e-4, "conv1+fc7");
      std::vector<float> mean_max(8, 0.0f);
      for (int f = 0; f < 4; ++f) {
        for (int p = 0; p < 36; ++p) {
          mean_max[f] += expected.relu1[f * 36 + p] / 36.0f;
          mean_max[4 + f] = std::max(mean_max[4 + f], expected.relu1[f * 36 + p]);
        }
      }
      ExpectRowNear(features[1], i, mean_max, 1e-4, "conv1-meanmax");
    }
  }
}

// Several layers and recipes cost one forward pass per batch: the blobs they share are read once.
TEST_F(DnnFeatureExtractorTest, SeveralRecipesComeFromOneForwardPass) {
  WriteDescription(testing::WithTinyRecipes(testing::TinyModelDescription(files_, net_)));
  const std::vector<std::string> names = {"conv1+fc7", "fc7", "conv1-meanmax", "conv1_mean"};
  DnnFeatureExtractor together = Make(names, 8);
  EXPECT_EQ(together.blob_names(), (std::vector<std::string>{"relu1", "relu7"}));
  EXPECT_EQ(together.blob_shapes()[0], (std::vector<int>{1, 4, 6, 6}));
  const std::vector<cv::Mat> crops = RandomCrops(8, 7, 9, 5);
  const std::vector<cv::Mat> features = together.ExtractLayers(crops);
  EXPECT_EQ(together.forward_passes(), 1);
  ASSERT_EQ(features.size(), names.size());
  for (size_t i = 0; i < names.size(); ++i) {
    DnnFeatureExtractor alone = Make({names[i]}, 8);
    EXPECT_EQ(alone.identity(), together.layer_identities()[i]) << names[i];
    EXPECT_LT(cv::norm(alone.Extract(crops), features[i], cv::NORM_INF), 1e-5) << names[i];
  }
  together.ExtractLayers(RandomCrops(9, 6, 6, 2));  // 8 + 1.
  EXPECT_EQ(together.forward_passes(), 3);
}

TEST_F(DnnFeatureExtractorTest, FlipAverageOfASymmetricCropIsThePlainFeature) {
  WriteDescription(testing::WithTinyRecipes(testing::TinyModelDescription(files_, net_)));
  for (const InferenceEngine engine : {InferenceEngine::kOpenCv, InferenceEngine::kOneDnn}) {
    SCOPED_TRACE(std::string(ToString(engine)));
    DnnFeatureExtractor flipped = Make({"fc7-flip", "fc7", "fc7-flip-l2"}, 3, engine);
    const std::vector<cv::Mat> symmetric = {SymmetricCrop(1), SymmetricCrop(2)};
    const std::vector<cv::Mat> features = flipped.ExtractLayers(symmetric);
    EXPECT_LT(cv::norm(features[0], features[1], cv::NORM_INF), 1e-5);
    double max_value = 0;
    cv::minMaxLoc(features[1], nullptr, &max_value);
    EXPECT_GT(max_value, 0.0);  // Otherwise the equality above would prove little.

    // Any other crop: the mean of the crop's and its mirror's features, scaled to unit length
    // after the mean for the l2 part.
    const std::vector<cv::Mat> crops = RandomCrops(4, 6, 6, 9);
    std::vector<cv::Mat> mirrors;
    for (const cv::Mat& crop : crops) {
      mirrors.emplace_back();
      cv::flip(crop, mirrors.back(), 1);
    }
    DnnFeatureExtractor plain = Make({"fc7"}, 3, engine);
    const cv::Mat average = (plain.Extract(crops) + plain.Extract(mirrors)) * 0.5;
    const std::vector<cv::Mat> averaged = flipped.ExtractLayers(crops);
    EXPECT_LT(cv::norm(averaged[0], average, cv::NORM_INF), 1e-5);
    EXPECT_LT(cv::norm(averaged[2], L2NormalizedRows(average), cv::NORM_INF), 1e-5);
    // These crops are not symmetric: the average is not the plain feature.
    EXPECT_GT(cv::norm(averaged[0], averaged[1], cv::NORM_INF), 1e-3);
  }
}

TEST_F(DnnFeatureExtractorTest, RecipeIdentityHoldsTheRecipe) {
  WriteDescription(testing::WithTinyRecipes(testing::TinyModelDescription(files_, net_)));
  const std::string input =
      "input=6x6 resize=stretch interpolation=linear channel_order=bgr mean=10,20,30 "
      "scale=0.00999999978";
  DnnFeatureExtractor extractor = Make({"conv1+fc7", "fc7-flip", "fc7", "conv1_max"});
  const std::vector<FeatureIdentity>& identities = extractor.layer_identities();
  EXPECT_EQ(identities[0].layer, "conv1+fc7");
  EXPECT_EQ(identities[0].dimension, 25);
  EXPECT_EQ(identities[0].preprocessing,
            input + " recipe=conv1+fc7 parts=relu1:pyramid:1,2:l2|relu7:none flip_average=0");
  EXPECT_EQ(identities[1].preprocessing,
            input + " recipe=fc7-flip parts=relu7:none flip_average=1");
  // Plain layers keep the text they had before recipes existed (captured from that code).
  EXPECT_EQ(identities[2].layer, "relu7");
  EXPECT_EQ(identities[2].preprocessing, input + " blob=relu7 pooling=none");
  EXPECT_EQ(identities[3].preprocessing, input + " blob=relu1 pooling=spatial_max");

  // The ONNX copy's recipe names its own blobs.
  std::filesystem::remove(files_.caffemodel);
  EXPECT_EQ(Make({"conv1+fc7"}).identity().preprocessing,
            input + " recipe=conv1+fc7 parts=conv1_2:pyramid:1,2:l2|fc7_2:none flip_average=0");
}

// "mean" is a new name of "spatial_mean": a layer written either way has the same identity.
TEST_F(DnnFeatureExtractorTest, OldAndNewPoolingNamesGiveOneIdentity) {
  const FeatureIdentity old_name = Make({"conv1_mean"}).identity();
  Json json = testing::TinyModelDescription(files_, net_);
  json["layers"][3]["pooling"] = "mean";
  WriteDescription(json);
  EXPECT_EQ(Make({"conv1_mean"}).identity(), old_name);
}

TEST_F(DnnFeatureExtractorTest, RecipeDimensionNotAsDescribedNamesTheRecipe) {
  Json json = testing::WithTinyRecipes(testing::TinyModelDescription(files_, net_));
  json["recipes"]["conv1+fc7"]["dimension"] = 26;
  WriteDescription(json);
  EXPECT_THROW(Make({"conv1+fc7"}), InputError);
  const std::string message = testing::ErrorMessage([&] { Make({"conv1+fc7"}); });
  EXPECT_NE(message.find("expected 26 values for recipe \"conv1+fc7\" (tiny.json "
                         "recipes.conv1+fc7.dimension)"),
            std::string::npos)
      << message;
  EXPECT_NE(message.find("found 25 from blob \"relu1\" of shape 1x4x6x6 with pooling "
                         "pyramid:1,2 + blob \"relu7\""),
            std::string::npos)
      << message;
  EXPECT_NE(message.find(files_.prototxt.string()), std::string::npos) << message;
  EXPECT_EQ(Make({"fc7-flip"}).dimension(), 5);  // The other recipes still load.
}

TEST_F(DnnFeatureExtractorTest, PyramidLevelLargerThanTheBlobNamesTheRecipe) {
  Json json = testing::WithTinyRecipes(testing::TinyModelDescription(files_, net_));
  json["recipes"]["conv1+fc7"]["parts"][0]["pooling"] = "pyramid:1,7";
  WriteDescription(json);
  const std::string message = testing::ErrorMessage([&] { Make({"conv1+fc7"}); });
  EXPECT_NE(message.find("recipe \"conv1+fc7\" part 0 (layer \"conv1_max\") reads blob \"relu1\" "
                         "(tiny.json recipes.conv1+fc7.parts[0].pooling)"),
            std::string::npos)
      << message;
  EXPECT_NE(message.find("level 7"), std::string::npos) << message;
  EXPECT_NE(message.find("1x4x6x6"), std::string::npos) << message;
}

// int8 measures its error on the recipes' features, mirrors included.
TEST_F(DnnFeatureExtractorTest, Int8CalibratesOnRecipes) {
  WriteDescription(testing::WithTinyRecipes(testing::TinyModelDescription(files_, net_)));
  DnnExtractorOptions options;
  options.layers = {"conv1+fc7", "fc7-flip-l2"};
  options.engine = InferenceEngine::kOneDnn;
  options.keep_opencv_network = true;
  DnnFeatureExtractor fp32(Resolve(), options);
  const std::vector<cv::Mat> crops = RandomCrops(12, 6, 6, 31);
  options.int8 = fp32.CalibrateInt8(crops);
  EXPECT_LE(options.int8->feature_error, kInt8FeatureErrorBudget);
  options.keep_opencv_network = false;
  DnnFeatureExtractor int8(Resolve(), options);
  EXPECT_EQ(int8.engine(), "onednn-int8");
  const std::string& text = int8.identity().preprocessing;
  EXPECT_NE(text.find(" recipe=conv1+fc7 parts=relu1:pyramid:1,2:l2|relu7:none flip_average=0 "
                      "int8=" + Int8Digest(*options.int8)),
            std::string::npos)
      << text;
  const std::vector<cv::Mat> expected = fp32.ExtractLayers(crops);
  const std::vector<cv::Mat> actual = int8.ExtractLayers(crops);
  for (size_t i = 0; i < expected.size(); ++i) {
    EXPECT_LT(cv::norm(expected[i], actual[i]) / cv::norm(expected[i]), 0.1) << options.layers[i];
  }
}

}  // namespace
}  // namespace woc
