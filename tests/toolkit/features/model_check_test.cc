// `woc model check`'s library call: the files it verified, the shapes of the layers it read and
// the engine it ran, on the tiny networks and (when ../shared/realdata is there) the real Tiny
// Darknet.
#include "woc/toolkit/features/model_check.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "test_support.h"
#include "tiny_networks.h"

#include "woc/runtime/base/sha256.h"

namespace woc {
namespace {

using Json = nlohmann::json;

TEST(ModelCheckTest, ReportsShapesAndFiles) {
  testing::TemporaryDirectory dir;
  const testing::TinyModelFiles files =
      testing::WriteTinyModel(dir.path(), testing::TinyNetwork::Random(5));
  const ModelCheckSummary summary = CheckModel("tiny", {dir.path()}, 1);
  EXPECT_EQ(summary.model, "tiny");
  EXPECT_EQ(summary.variant, "primary");
  EXPECT_EQ(summary.framework, "caffe");
  ASSERT_EQ(summary.files.size(), 2u);
  EXPECT_EQ(summary.files[1].sha256, Sha256OfFile(files.caffemodel));
  EXPECT_EQ(summary.files[1].verified_by, "sha256");
  ASSERT_EQ(summary.layers.size(), 6u);
  EXPECT_EQ(summary.layers[2].blob_shape, (std::vector<int>{1, 4, 6, 6}));
  EXPECT_EQ(summary.layers[0].blob_shape, (std::vector<int>{1, 5}));
  EXPECT_GT(summary.forward_seconds, 0.0);
  EXPECT_EQ(summary.engine, "onednn");
  EXPECT_EQ(CheckModel("tiny", {dir.path()}, 1, InferenceEngine::kOpenCv).engine, "opencv");
  const Json json = Json::parse(summary.ToJson());
  EXPECT_EQ(json["engine"], "onednn");
  EXPECT_EQ(json["layers"][3]["pooling"], "spatial_mean");
  EXPECT_NE(summary.BriefReport().find("1x4x6x6"), std::string::npos) << summary.BriefReport();
  EXPECT_NE(summary.BriefReport().find("engine onednn\n"), std::string::npos)
      << summary.BriefReport();
}

TEST(ModelCheckTest, ListsRecipesWithTheirPartsAndDimensions) {
  testing::TemporaryDirectory dir;
  const testing::TinyNetwork net = testing::TinyNetwork::Random(5);
  const testing::TinyModelFiles files = testing::WriteTinyModel(dir.path(), net);
  Json json = testing::TinyModelDescription(files, net);
  json["recipes"] = {
      {"conv1+fc7",
       {{"parts",
         {{{"layer", "conv1_max"}, {"pooling", "pyramid:1,2"}, {"l2", true}},
          {{"layer", "fc7"}, {"pooling", "none"}}}},
        {"flip_average", true},
        {"dimension", 25}}}};
  testing::WriteTextFile(files.description, json.dump(2));
  const ModelCheckSummary summary = CheckModel("tiny", {dir.path()}, 1);
  ASSERT_EQ(summary.layers.size(), 6u);
  ASSERT_EQ(summary.recipes.size(), 1u);
  const ModelCheckSummary::Recipe& recipe = summary.recipes[0];
  EXPECT_EQ(recipe.name, "conv1+fc7");
  EXPECT_EQ(recipe.dimension, 25);
  EXPECT_TRUE(recipe.flip_average);
  ASSERT_EQ(recipe.parts.size(), 2u);
  EXPECT_EQ(recipe.parts[0].blob, "relu1");
  EXPECT_EQ(recipe.parts[0].blob_shape, (std::vector<int>{1, 4, 6, 6}));
  EXPECT_EQ(recipe.parts[0].dimension, 20);
  EXPECT_EQ(recipe.parts[1].dimension, 5);
  EXPECT_TRUE(summary.forward_mirrored);
  const std::string brief = summary.BriefReport();
  EXPECT_NE(brief.find("recipe conv1+fc7: 25 values = conv1_max pyramid:1,2 l2 (20) + fc7 none "
                       "(5), averaged with the mirror image\n"),
            std::string::npos)
      << brief;
  EXPECT_NE(brief.find("1 crop and its mirror image"), std::string::npos) << brief;
  const Json parsed = Json::parse(summary.ToJson());
  EXPECT_EQ(parsed["recipes"][0]["parts"][0]["pooling"], "pyramid:1,2");
  EXPECT_EQ(parsed["recipes"][0]["parts"][0]["l2"], true);
  EXPECT_EQ(parsed["layers"][3]["pooling"], "spatial_mean");  // Layers keep their names.
}

TEST(ModelCheckTest, ReportsTheRealTinyDarknetShapes) {
  const auto real = testing::RealDataDir();
  if (!real) GTEST_SKIP() << testing::RealDataMissingMessage();
  const ModelCheckSummary summary = CheckModel(
      "tiny-darknet", {*real / "models" / "tiny-darknet", testing::SourceDir() / "models"}, 0);
  EXPECT_EQ(summary.framework, "darknet");
  ASSERT_EQ(summary.files.size(), 3u);  // cfg, weights and the labels, all verified.
  for (const auto& file : summary.files) EXPECT_EQ(file.verified_by, "sha256") << file.file_name;
  ASSERT_EQ(summary.layers.size(), 3u);
  EXPECT_EQ(summary.layers[0].blob_shape, (std::vector<int>{1, 512, 14, 14}));
  EXPECT_EQ(summary.layers[0].dimension, 512);
  EXPECT_EQ(summary.layers[2].blob_shape, (std::vector<int>{1, 1000, 1, 1}));
  ASSERT_EQ(summary.recipes.size(), 5u);  // models/tiny-darknet.json's, each checked at load.
}

}  // namespace
}  // namespace woc
