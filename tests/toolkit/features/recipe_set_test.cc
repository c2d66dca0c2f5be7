// Recipe sets: several recipes side by side in one identity and one feature matrix, taken apart
// again by name or by identity; an edited set is refused; the extractor gives each recipe's
// features from one forward pass, equal to an extractor of that recipe alone.
#include "woc/toolkit/features/recipe_set.h"

#include <gtest/gtest.h>

#include "error_message.h"
#include "test_support.h"
#include "tiny_networks.h"

#include "woc/runtime/base/error.h"
#include "woc/runtime/features/model_description.h"

namespace woc {
namespace {

FeatureIdentity Part(const std::string& layer, int dimension) {
  return {"net", std::string(64, 'a'), layer, "input=4x4 blob=" + layer, dimension};
}

// Two rows; columns 0-2 belong to "a", 3-4 to "b".
FeatureSet TwoRecipeSet() {
  FeatureSet set;
  set.identity = CombineRecipeIdentities({Part("a", 3), Part("b", 2)});
  set.class_names = {"x", "y"};
  set.features = (cv::Mat_<float>(2, 5) << 1, 2, 3, 4, 5, 6, 7, 8, 9, 10);
  set.rows.resize(2);
  set.rows[0].id = "r0";
  set.rows[0].label = 0;
  set.rows[1].id = "r1";
  set.rows[1].label = 1;
  set.rows[1].group = "photo";
  return set;
}

TEST(RecipeSetTest, CombinedIdentityListsThePartsInColumnOrder) {
  const FeatureIdentity combined = CombineRecipeIdentities({Part("a", 3), Part("b", 2)});
  EXPECT_TRUE(IsRecipeSet(combined));
  EXPECT_FALSE(IsRecipeSet(Part("a", 3)));
  EXPECT_EQ(combined.layer, "recipes:a,b");
  EXPECT_EQ(combined.dimension, 5);
  EXPECT_EQ(combined.model_name, "net");
  const std::vector<FeatureIdentity> parts = RecipeSetParts(combined, "c.h5");
  ASSERT_EQ(parts.size(), 2u);
  EXPECT_EQ(parts[0], Part("a", 3));
  EXPECT_EQ(parts[1], Part("b", 2));
  EXPECT_EQ(RecipeSetParts(Part("a", 3), "c.h5"), std::vector<FeatureIdentity>{Part("a", 3)});
}

TEST(RecipeSetTest, SelectsARecipesColumnsAndKeepsTheRows) {
  const FeatureSet set = TwoRecipeSet();
  EXPECT_EQ(RecipeNames(set, "c.h5"), (std::vector<std::string>{"a", "b"}));
  const FeatureSet b = SelectRecipe(set, "b", "c.h5");
  EXPECT_EQ(b.identity, Part("b", 2));
  ASSERT_EQ(b.features.cols, 2);
  EXPECT_EQ(b.features.at<float>(0, 0), 4);
  EXPECT_EQ(b.features.at<float>(1, 1), 10);
  ASSERT_EQ(b.rows.size(), 2u);
  EXPECT_EQ(b.rows[1].group, "photo");
  EXPECT_EQ(b.class_names, set.class_names);
  const std::optional<FeatureSet> a = SelectRecipeByIdentity(set, Part("a", 3), "c.h5");
  ASSERT_TRUE(a.has_value());
  EXPECT_EQ(a->features.at<float>(1, 2), 8);
  EXPECT_FALSE(SelectRecipeByIdentity(set, Part("c", 3), "c.h5").has_value());
  // A set of one recipe is itself, by its name or by "".
  EXPECT_EQ(SelectRecipe(b, "", "b.h5").identity, b.identity);
  EXPECT_EQ(SelectRecipe(b, "b", "b.h5").identity, b.identity);
  EXPECT_TRUE(SelectRecipeByIdentity(b, Part("b", 2), "b.h5").has_value());
}

TEST(RecipeSetTest, RefusesUnnamedOrUnknownRecipesAndEditedSets) {
  const FeatureSet set = TwoRecipeSet();
  const std::string unnamed = testing::ErrorMessage([&] { SelectRecipe(set, "", "c.h5"); });
  EXPECT_NE(unnamed.find("c.h5"), std::string::npos) << unnamed;
  EXPECT_NE(unnamed.find("a cache of 2 recipes: a, b"), std::string::npos) << unnamed;
  EXPECT_THROW(SelectRecipe(set, "", "c.h5"), UsageError);
  const std::string unknown = testing::ErrorMessage([&] { SelectRecipe(set, "z", "c.h5"); });
  EXPECT_NE(unknown.find("one of the cache's recipes (a, b)"), std::string::npos) << unknown;
  EXPECT_NE(unknown.find("'z'"), std::string::npos) << unknown;

  FeatureIdentity edited = set.identity;
  edited.dimension = 6;  // The parts add up to 5.
  const std::string sum = testing::ErrorMessage([&] { RecipeSetParts(edited, "c.h5"); });
  EXPECT_NE(sum.find("c.h5"), std::string::npos) << sum;
  EXPECT_NE(sum.find("add up to 6"), std::string::npos) << sum;
  edited = set.identity;
  edited.preprocessing = "{\"layer\": \"a\"}";
  EXPECT_THROW(RecipeSetParts(edited, "c.h5"), InputError);
  edited.preprocessing = "not json";
  EXPECT_THROW(RecipeSetParts(edited, "c.h5"), InputError);
}

TEST(RecipeSetTest, ExtractorGivesEachRecipeAsItsOwnExtractorDoes) {
  testing::TemporaryDirectory dir;
  testing::WriteTinyModel(dir.path(), testing::TinyNetwork::Random(5));
  FeatureExtractorOptions options;
  options.model = "tiny";
  options.model_search_path = {dir.path()};
  options.threads = 1;
  const std::unique_ptr<FeatureExtractor> set =
      CreateRecipeSetExtractor(options, {"conv1_max", "fc7"});
  EXPECT_EQ(set->identity().layer, "recipes:relu1,relu7");
  std::vector<cv::Mat> crops;
  cv::RNG rng(3);
  for (int i = 0; i < 3; ++i) {
    cv::Mat crop(9 + i, 7 + 2 * i, CV_8UC3);
    rng.fill(crop, cv::RNG::UNIFORM, 0, 256);
    crops.push_back(crop);
  }
  const cv::Mat joined = set->Extract(crops);
  ASSERT_EQ(joined.cols, 9);
  int column = 0;
  for (const std::string layer : {"conv1_max", "fc7"}) {
    options.layer = layer;
    const std::unique_ptr<FeatureExtractor> alone = CreateFeatureExtractor(options);
    const cv::Mat expected = alone->Extract(crops);
    EXPECT_LT(cv::norm(expected, joined.colRange(column, column + expected.cols), cv::NORM_INF),
              1e-6)
        << layer;
    EXPECT_EQ(RecipeSetParts(set->identity(), "x")[column == 0 ? 0 : 1], alone->identity());
    column += expected.cols;
  }
  EXPECT_EQ(set->Extract({}).rows, 0);
  // One name is an ordinary extractor; a name twice or HOG is refused.
  EXPECT_FALSE(IsRecipeSet(CreateRecipeSetExtractor(options, {"fc7"})->identity()));
  const std::string twice =
      testing::ErrorMessage([&] { CreateRecipeSetExtractor(options, {"fc7", "fc7"}); });
  EXPECT_NE(twice.find("asked for twice"), std::string::npos) << twice;
  options.model = "hog";
  EXPECT_THROW(CreateRecipeSetExtractor(options, {"", "hog"}), UsageError);
}

// What a recipe may cost a cache is checked when the description is read, before a network or
// a crop is touched: the parts and the dimension, each with its cost in the message.
TEST(RecipeSetTest, RecipesBeyondWhatACacheMayHoldAreRefusedWhenParsed) {
  testing::TemporaryDirectory dir;
  const testing::TinyNetwork net = testing::TinyNetwork::Random(6);
  const testing::TinyModelFiles files = testing::WriteTinyModel(dir.path(), net);
  const nlohmann::json base = testing::WithTinyRecipes(testing::TinyModelDescription(files, net));
  EXPECT_NO_THROW(ParseModelDescription(base.dump(), "tiny.json"));

  nlohmann::json many = base;
  nlohmann::json parts = nlohmann::json::array();
  for (int i = 0; i < 2600; ++i) parts.push_back({{"layer", "fc7"}, {"pooling", "none"}});
  many["recipes"]["fc7-flip"]["parts"] = parts;
  many["recipes"]["fc7-flip"]["dimension"] = 5 * 2600;
  std::string message =
      testing::ErrorMessage([&] { ParseModelDescription(many.dump(), "tiny.json"); });
  EXPECT_NE(message.find("tiny.json"), std::string::npos) << message;
  EXPECT_NE(message.find("recipes.fc7-flip.parts"), std::string::npos) << message;
  EXPECT_NE(message.find("expected at most 64 parts"), std::string::npos) << message;
  EXPECT_NE(message.find("found 2600 parts"), std::string::npos) << message;

  nlohmann::json wide = base;
  wide["recipes"]["fc7-flip"]["dimension"] = 3500000;
  message = testing::ErrorMessage([&] { ParseModelDescription(wide.dump(), "tiny.json"); });
  EXPECT_NE(message.find("dimension"), std::string::npos) << message;
  EXPECT_NE(message.find("at most 1,048,576 floats"), std::string::npos) << message;
  EXPECT_NE(message.find("found dimension 3,500,000 floats = 14.0 MB per crop"), std::string::npos)
      << message;
  wide = base;
  wide["recipes"]["fc7-flip"]["dimension"] = 1 << 20;  // At the bound: accepted when parsed.
  EXPECT_NO_THROW(ParseModelDescription(wide.dump(), "tiny.json"));
  nlohmann::json wide_layer = base;
  wide_layer["layers"][0]["dimension"] = (1 << 20) + 1;  // A layer is a recipe of one part.
  message = testing::ErrorMessage([&] { ParseModelDescription(wide_layer.dump(), "tiny.json"); });
  EXPECT_NE(message.find("at most 1,048,576 floats"), std::string::npos) << message;
}

}  // namespace
}  // namespace woc
