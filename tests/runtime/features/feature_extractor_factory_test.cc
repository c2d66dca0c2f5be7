// The factory: "hog" by default, any described network by name through the search path.
#include "woc/runtime/features/feature_extractor_factory.h"

#include <functional>
#include <gtest/gtest.h>

#include "error_message.h"
#include "test_support.h"
#include "tiny_networks.h"

#include "woc/runtime/base/error.h"
#include "woc/runtime/features/dnn_feature_extractor.h"
#include "woc/runtime/features/hog_feature_extractor.h"

namespace woc {
namespace {

// The tiny model written into `dir`, on one thread.
FeatureExtractorOptions TinyModelOptions(const testing::TemporaryDirectory& dir) {
  FeatureExtractorOptions options;
  options.model = "tiny";
  options.model_search_path = {dir.path()};
  options.threads = 1;
  return options;
}

TEST(FeatureExtractorFactoryTest, DefaultIsHog) {
  const FeatureExtractorOptions options;
  EXPECT_EQ(options.model, "hog");
  const auto extractor = CreateFeatureExtractor(options);
  EXPECT_NE(dynamic_cast<HogFeatureExtractor*>(extractor.get()), nullptr);
  EXPECT_EQ(extractor->dimension(), 3780);
  FeatureExtractorOptions hog_layer;
  hog_layer.layer = "hog";
  EXPECT_EQ(CreateFeatureExtractor(hog_layer)->identity().layer, "hog");
}

TEST(FeatureExtractorFactoryTest, BadOptionsAreUsageErrors) {
  const std::vector<std::function<void(FeatureExtractorOptions&)>> edits = {
      [](FeatureExtractorOptions& o) { o.model = ""; },
      [](FeatureExtractorOptions& o) { o.layer = "fc7"; },  // HOG has no fc7.
      [](FeatureExtractorOptions& o) { o.batch_size = 0; },
      [](FeatureExtractorOptions& o) { o.threads = -2; },
  };
  for (const auto& edit : edits) {
    FeatureExtractorOptions options;
    edit(options);
    EXPECT_THROW(options.Check(), UsageError);
    EXPECT_THROW(CreateFeatureExtractor(options), UsageError);
  }
}

TEST(FeatureExtractorFactoryTest, MakesDescribedNetworksFromTheSearchPath) {
  testing::TemporaryDirectory empty;
  testing::TemporaryDirectory dir;
  const testing::TinyNetwork net = testing::TinyNetwork::Random(3);
  testing::WriteTinyModel(dir.path(), net);
  FeatureExtractorOptions options;
  options.model = "tiny";
  options.model_search_path = {empty.path(), dir.path()};
  options.batch_size = 2;
  options.threads = 1;
  auto extractor = CreateFeatureExtractor(options);
  ASSERT_NE(dynamic_cast<DnnFeatureExtractor*>(extractor.get()), nullptr);
  EXPECT_EQ(extractor->identity().model_name, "tiny");
  EXPECT_EQ(extractor->identity().layer, "relu7");  // The default layer, fc7.
  EXPECT_EQ(extractor->dimension(), 5);

  options.layer = "conv1_max";
  extractor = CreateFeatureExtractor(options);
  EXPECT_EQ(extractor->dimension(), 4);
  const cv::Mat crop(6, 6, CV_8UC3, cv::Scalar(50, 100, 150));
  EXPECT_EQ(extractor->Extract({crop, crop, crop}).rows, 3);

  options.layer = "fc9";
  EXPECT_THROW(CreateFeatureExtractor(options), UsageError);
  options.layer = "";
  options.model = "caffenet";
  EXPECT_THROW(CreateFeatureExtractor(options), IoError);
  const std::string message = testing::ErrorMessage([&] { CreateFeatureExtractor(options); });
  EXPECT_NE(message.find("caffenet.json"), std::string::npos) << message;
  EXPECT_NE(message.find(dir.path().string()), std::string::npos) << message;
}

// A bundle stores the identity (blob "relu7"), not the name users ask for ("fc7"): the factory
// finds the layer back, and refuses features the description cannot give.
TEST(FeatureExtractorFactoryTest, RecreatesTheExtractorOfAnIdentity) {
  testing::TemporaryDirectory dir;
  testing::WriteTinyModel(dir.path(), testing::TinyNetwork::Random(3));
  FeatureExtractorOptions options = TinyModelOptions(dir);
  for (const char* layer : {"fc7", "conv1_mean", "conv1_max"}) {
    options.layer = layer;
    const FeatureIdentity wanted = CreateFeatureExtractor(options)->identity();
    const auto extractor = CreateFeatureExtractorFor(wanted, {dir.path()}, 2, 1);
    EXPECT_EQ(extractor->identity(), wanted) << layer;
  }
  // conv1_mean and conv1_max read the same blob; only the pooling (in the preprocessing text)
  // tells them apart.
  options.layer = "conv1_max";
  const FeatureIdentity max_pooled = CreateFeatureExtractor(options)->identity();
  options.layer = "conv1_mean";
  EXPECT_NE(CreateFeatureExtractor(options)->identity().preprocessing, max_pooled.preprocessing);

  const FeatureIdentity hog = HogFeatureExtractor().identity();
  EXPECT_NE(dynamic_cast<HogFeatureExtractor*>(CreateFeatureExtractorFor(hog, {}).get()), nullptr);

  options.layer = "fc7";
  FeatureIdentity changed = CreateFeatureExtractor(options)->identity();
  changed.model_sha256 = std::string(64, '0');
  const std::string message =
      testing::ErrorMessage([&] { CreateFeatureExtractorFor(changed, {dir.path()}); });
  EXPECT_NE(message.find("model_sha256"), std::string::npos) << message;
  changed.layer = "nope";
  const std::string unknown =
      testing::ErrorMessage([&] { CreateFeatureExtractorFor(changed, {dir.path()}); });
  EXPECT_NE(unknown.find("'nope'"), std::string::npos) << unknown;
  EXPECT_NE(unknown.find("fc7 (relu7)"), std::string::npos) << unknown;
}

TEST(FeatureExtractorFactoryTest, RecreatesTheFeaturesOfAnAlternative) {
  testing::TemporaryDirectory dir;
  const testing::TinyModelFiles files =
      testing::WriteTinyModel(dir.path(), testing::TinyNetwork::Random(4));
  std::filesystem::remove(files.caffemodel);  // Only the ONNX copy is complete: its blob names.
  FeatureExtractorOptions options = TinyModelOptions(dir);
  for (const char* layer : {"fc7", "conv1_max"}) {
    options.layer = layer;
    const FeatureIdentity wanted = CreateFeatureExtractor(options)->identity();
    EXPECT_NE(wanted.layer, layer);  // fc7_2, conv1_2: the ONNX names.
    EXPECT_EQ(CreateFeatureExtractorFor(wanted, {dir.path()}, 2, 1)->identity(), wanted) << layer;
  }
}

// The tiny model with a recipe whose parts are `l2_first` (L2 on the pyramid part or not).
void WriteModelWithRecipe(const testing::TemporaryDirectory& dir, bool l2_first) {
  const testing::TinyNetwork net = testing::TinyNetwork::Random(3);
  const testing::TinyModelFiles files = testing::WriteTinyModel(dir.path(), net);
  nlohmann::json json = testing::TinyModelDescription(files, net);
  json["recipes"] = {
      {"conv1+fc7",
       {{"parts",
         {{{"layer", "conv1_max"}, {"pooling", "pyramid:1,2"}, {"l2", l2_first}},
          {{"layer", "fc7"}, {"pooling", "none"}}}},
        {"dimension", 25}}},
      {"fc7-flip",
       {{"parts", {{{"layer", "fc7"}, {"pooling", "none"}}}},
        {"flip_average", true},
        {"dimension", 5}}}};
  testing::WriteTextFile(files.description, json.dump(2));
}

TEST(FeatureExtractorFactoryTest, RecipesAreMadeByNameAndRebuiltFromTheirIdentity) {
  testing::TemporaryDirectory dir;
  WriteModelWithRecipe(dir, true);
  FeatureExtractorOptions options = TinyModelOptions(dir);
  for (const char* recipe : {"conv1+fc7", "fc7-flip"}) {
    options.layer = recipe;
    const auto made = CreateFeatureExtractor(options);
    const FeatureIdentity wanted = made->identity();
    EXPECT_EQ(wanted.layer, recipe);
    const auto rebuilt = CreateFeatureExtractorFor(wanted, {dir.path()}, 2, 1);
    EXPECT_EQ(rebuilt->identity(), wanted) << recipe;
    const std::vector<cv::Mat> crops = {cv::Mat(6, 6, CV_8UC3, cv::Scalar(50, 100, 150)),
                                        cv::Mat(8, 5, CV_8UC3, cv::Scalar(200, 10, 90))};
    EXPECT_LT(cv::norm(made->Extract(crops), rebuilt->Extract(crops), cv::NORM_INF), 1e-6);
  }
  options.layer = "fc7-flop";
  const std::string unknown = testing::ErrorMessage([&] { CreateFeatureExtractor(options); });
  EXPECT_THROW(CreateFeatureExtractor(options), UsageError);
  EXPECT_NE(unknown.find("recipes: conv1+fc7, fc7-flip"), std::string::npos) << unknown;
}

// A cache or bundle made with a recipe that the description has since changed is refused, and
// the message shows the recipe both ways.
TEST(FeatureExtractorFactoryTest, AChangedRecipeIsRefusedNamingBoth) {
  testing::TemporaryDirectory dir;
  WriteModelWithRecipe(dir, true);
  FeatureExtractorOptions options = TinyModelOptions(dir);
  options.layer = "conv1+fc7";
  const FeatureIdentity made = CreateFeatureExtractor(options)->identity();
  WriteModelWithRecipe(dir, false);
  EXPECT_THROW(CreateFeatureExtractorFor(made, {dir.path()}), InputError);
  const std::string message =
      testing::ErrorMessage([&] { CreateFeatureExtractorFor(made, {dir.path()}); });
  EXPECT_NE(message.find("made with recipe 'recipe=conv1+fc7 "
                         "parts=relu1:pyramid:1,2:l2|relu7:none flip_average=0'"),
            std::string::npos)
      << message;
  EXPECT_NE(message.find("the description's recipe is now 'recipe=conv1+fc7 "
                         "parts=relu1:pyramid:1,2|relu7:none flip_average=0'"),
            std::string::npos)
      << message;

  // A recipe the description no longer has is named, with what it has instead.
  FeatureIdentity gone = made;
  gone.layer = "conv1+fc8";
  const std::string missing =
      testing::ErrorMessage([&] { CreateFeatureExtractorFor(gone, {dir.path()}); });
  EXPECT_NE(missing.find("'conv1+fc8'"), std::string::npos) << missing;
  EXPECT_NE(missing.find("recipes conv1+fc7, fc7-flip"), std::string::npos) << missing;
}

}  // namespace
}  // namespace woc
