// Model descriptions: parsing and validation with errors that name file and key, the search
// path, file verification by size and digest, and the variant chosen.
#include "woc/runtime/features/model_description.h"

#include <cstdlib>
#include <fstream>
#include <functional>
#include <gtest/gtest.h>
#include <optional>
#include <string>

#include "error_message.h"
#include "test_support.h"
#include "tiny_networks.h"

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/sha256.h"

namespace woc {
namespace {

using Json = nlohmann::json;

class ModelDescriptionTest : public ::testing::Test {
 protected:
  void SetUp() override { files_ = testing::WriteTinyModel(dir_.path(), net_); }

  Json Description() const { return testing::TinyModelDescription(files_, net_); }
  void WriteDescription(const Json& json) const {
    testing::WriteTextFile(files_.description, json.dump(2));
  }
  // Writes `json` as the description, expects loading it to be refused naming the file, and
  // returns the message.
  std::string RefusalOf(const Json& json, const std::string& what) const {
    WriteDescription(json);
    EXPECT_THROW(LoadModelDescription(files_.description), InputError) << what;
    const std::string message =
        testing::ErrorMessage([&] { LoadModelDescription(files_.description); });
    EXPECT_NE(message.find(files_.description.string()), std::string::npos)
        << what << ": " << message;
    return message;
  }

  testing::TemporaryDirectory dir_;
  testing::TinyNetwork net_ = testing::TinyNetwork::Random(11);
  testing::TinyModelFiles files_;
};

TEST_F(ModelDescriptionTest, ParsesEveryField) {
  const ModelDescription description = LoadModelDescription(files_.description);
  EXPECT_EQ(description.name, "tiny");
  EXPECT_EQ(description.summary, "a tiny test network");
  EXPECT_EQ(description.source, files_.description);
  EXPECT_EQ(description.preprocessing.input_width, 6);
  EXPECT_EQ(description.preprocessing.input_height, 6);
  EXPECT_EQ(description.preprocessing.resize, ResizePolicy::kStretch);
  EXPECT_EQ(description.preprocessing.channel_order, ChannelOrder::kBgr);
  EXPECT_DOUBLE_EQ(description.preprocessing.mean[2], 30.0);
  EXPECT_NEAR(description.preprocessing.scale, 0.01, 1e-9);
  ASSERT_EQ(description.layers.size(), 6u);
  EXPECT_EQ(description.default_layer, "fc7");
  EXPECT_EQ(description.Layer("").blob, "relu7");
  EXPECT_EQ(description.Layer("conv1_mean").pooling, FeaturePooling::kSpatialMean);
  EXPECT_EQ(description.Layer("conv1").dimension, 144);

  ASSERT_EQ(description.variants.size(), 2u);
  const ModelVariant& primary = description.variants[0];
  EXPECT_EQ(primary.name, "primary");
  EXPECT_EQ(primary.framework, ModelFramework::kCaffe);
  ASSERT_NE(primary.File(ModelFileRole::kConfig), nullptr);
  EXPECT_EQ(primary.File(ModelFileRole::kConfig)->file_name, "tiny.prototxt");
  EXPECT_EQ(primary.File(ModelFileRole::kWeights)->sha256, Sha256OfFile(files_.caffemodel));
  EXPECT_EQ(primary.File(ModelFileRole::kWeights)->size_bytes,
            static_cast<int64_t>(std::filesystem::file_size(files_.caffemodel)));
  EXPECT_EQ(primary.File(ModelFileRole::kLabels), nullptr);
  EXPECT_EQ(primary.blobs.at("fc7"), "relu7");

  const ModelVariant& onnx = description.variants[1];
  EXPECT_EQ(onnx.name, "onnx");
  EXPECT_EQ(onnx.framework, ModelFramework::kOnnx);
  EXPECT_EQ(onnx.input_width, 6);  // Inherited from the primary input.
  EXPECT_EQ(onnx.blobs.at("fc7"), "fc7_2");
  EXPECT_EQ(onnx.blobs.at("conv1_max"), "conv1_2");
  EXPECT_EQ(onnx.json_key, "alternatives[0]");
}

TEST_F(ModelDescriptionTest, UnknownLayerIsAUsageErrorListingLayers) {
  const ModelDescription description = LoadModelDescription(files_.description);
  EXPECT_THROW(description.Layer("fc9"), UsageError);
  const std::string message = testing::ErrorMessage([&] { description.Layer("fc9"); });
  EXPECT_NE(message.find("fc9"), std::string::npos) << message;
  EXPECT_NE(message.find("fc7_pre_relu"), std::string::npos) << message;
}

TEST_F(ModelDescriptionTest, ParsesRecipes) {
  WriteDescription(testing::WithTinyRecipes(Description()));
  const ModelDescription description = LoadModelDescription(files_.description);
  ASSERT_EQ(description.recipes.size(), 4u);
  const FeatureRecipe& joined = description.recipes[0];
  EXPECT_EQ(joined.name, "conv1+fc7");
  ASSERT_EQ(joined.parts.size(), 2u);
  // A part names the layer, and takes its own pooling rather than the layer's (spatial_max).
  EXPECT_EQ(joined.parts[0].layer, "conv1_max");
  EXPECT_EQ(joined.parts[0].pooling, FeaturePooling(FeaturePooling::kPyramid, {1, 2}));
  EXPECT_TRUE(joined.parts[0].l2);
  EXPECT_EQ(joined.parts[1].pooling, FeaturePooling::kNone);
  EXPECT_FALSE(joined.parts[1].l2);  // The default.
  EXPECT_FALSE(joined.flip_average);  // The default.
  EXPECT_EQ(joined.dimension, 25);
  EXPECT_EQ(joined.note, "a test");
  EXPECT_FALSE(joined.is_layer);
  EXPECT_FALSE(description.recipes[1].flip_average);
  const FeatureRecipe& flip = description.recipes[2];
  EXPECT_EQ(flip.name, "fc7-flip");
  EXPECT_TRUE(flip.flip_average);
  EXPECT_FALSE(flip.parts[0].l2);  // Written out as false.

  // Recipe() gives a recipe by name, and a layer as a one-part recipe of its own pooling.
  EXPECT_EQ(description.Recipe("fc7-flip").dimension, 5);
  const FeatureRecipe layer = description.Recipe("conv1_mean");
  EXPECT_TRUE(layer.is_layer);
  ASSERT_EQ(layer.parts.size(), 1u);
  EXPECT_EQ(layer.parts[0].layer, "conv1_mean");
  EXPECT_EQ(layer.parts[0].pooling, FeaturePooling::kMean);
  EXPECT_FALSE(layer.parts[0].l2);
  EXPECT_FALSE(layer.flip_average);
  EXPECT_EQ(layer.dimension, 4);
  EXPECT_EQ(description.Recipe("").name, "fc7");
  EXPECT_EQ(description.FeatureNames(),
            (std::vector<std::string>{"fc7", "fc7_pre_relu", "conv1", "conv1_mean", "conv1_max",
                                      "prob", "conv1+fc7", "conv1-meanmax", "fc7-flip",
                                      "fc7-flip-l2"}));

  const std::string message = testing::ErrorMessage([&] { description.Recipe("fc9"); });
  EXPECT_THROW(description.Recipe("fc9"), UsageError);
  EXPECT_NE(message.find("no layer or recipe \"fc9\""), std::string::npos) << message;
  EXPECT_NE(message.find("fc7_pre_relu"), std::string::npos) << message;
  EXPECT_NE(message.find("recipes: conv1+fc7, conv1-meanmax, fc7-flip, fc7-flip-l2"), std::string::npos) << message;
}

TEST_F(ModelDescriptionTest, DefaultLayerMayNameARecipe) {
  Json json = testing::WithTinyRecipes(Description());
  json["default_layer"] = "fc7-flip";
  WriteDescription(json);
  const ModelDescription description = LoadModelDescription(files_.description);
  EXPECT_EQ(description.Recipe("").name, "fc7-flip");
  EXPECT_TRUE(description.Recipe("").flip_average);
  // Layer("") gives layers only, and says the default is not one.
  const std::string message = testing::ErrorMessage([&] { description.Layer(""); });
  EXPECT_NE(message.find("no layer \"fc7-flip\""), std::string::npos) << message;
}

// Each broken recipe is refused with the file, the key and what is wrong.
TEST_F(ModelDescriptionTest, BadRecipesNameTheRecipe) {
  struct Case {
    std::string what;
    std::function<void(Json&)> edit;
    std::vector<std::string> expected;  // In the message.
  };
  const std::vector<Case> cases = {
      {"unknown layer",
       [](Json& j) { j["recipes"]["conv1+fc7"]["parts"][1]["layer"] = "fc9"; },
       {"recipes.conv1+fc7.parts[1].layer", "recipe \"conv1+fc7\" part 1", "\"fc9\"",
        "layers: fc7, fc7_pre_relu, conv1"}},
      {"a blob is not a layer",
       [](Json& j) { j["recipes"]["fc7-flip"]["parts"][0]["layer"] = "relu7"; },
       {"recipes.fc7-flip.parts[0].layer", "\"relu7\""}},
      {"bad pooling",
       [](Json& j) { j["recipes"]["fc7-flip"]["parts"][0]["pooling"] = "avg"; },
       {"recipes.fc7-flip.parts[0].pooling", "mean+max", "\"avg\""}},
      {"pyramid level 0",
       [](Json& j) { j["recipes"]["conv1+fc7"]["parts"][0]["pooling"] = "pyramid:0,2"; },
       {"recipes.conv1+fc7.parts[0].pooling", "\"pyramid:0,2\""}},
      {"huge pyramid level",
       [](Json& j) {
         j["recipes"]["conv1+fc7"]["parts"][0]["pooling"] = "pyramid:1,99999999999999999999";
       },
       {"recipes.conv1+fc7.parts[0].pooling", "from 1 to 64"}},
      {"huge dimension",
       [](Json& j) { j["recipes"]["fc7-flip"]["dimension"] = int64_t{1} << 40; },
       {"recipes.fc7-flip.dimension"}},
      {"deep nesting",
       [](Json& j) {
         Json nested = Json::array();
         for (int i = 0; i < 1000; ++i) nested = Json::array({nested});
         j["recipes"]["fc7-flip"]["note"] = nested;
       },
       {"nested deeper than"}},
      {"missing dimension",
       [](Json& j) { j["recipes"]["fc7-flip"].erase("dimension"); },
       {"recipes.fc7-flip", "dimension"}},
      {"zero dimension",
       [](Json& j) { j["recipes"]["fc7-flip"]["dimension"] = 0; },
       {"recipes.fc7-flip.dimension"}},
      {"name of a layer",
       [](Json& j) { j["recipes"]["conv1"] = j["recipes"]["fc7-flip"]; },
       {"recipes.conv1", "has the name of a layer"}},
      {"name with a space",
       [](Json& j) { j["recipes"]["fc7 flip"] = j["recipes"]["fc7-flip"]; },
       {"recipes.fc7 flip", "A-Z a-z 0-9 . _ - +"}},
      {"no parts", [](Json& j) { j["recipes"]["fc7-flip"]["parts"] = Json::array(); },
       {"recipes.fc7-flip.parts", "at least one part"}},
      {"unknown recipe key", [](Json& j) { j["recipes"]["fc7-flip"]["flip"] = true; },
       {"recipes.fc7-flip.flip"}},
      {"unknown part key", [](Json& j) { j["recipes"]["fc7-flip"]["parts"][0]["blob"] = "x"; },
       {"recipes.fc7-flip.parts[0].blob"}},
      {"l2 not a boolean", [](Json& j) { j["recipes"]["fc7-flip"]["parts"][0]["l2"] = 1; },
       {"recipes.fc7-flip.parts[0].l2"}},
      {"recipes not an object", [](Json& j) { j["recipes"] = Json::array(); }, {"recipes"}},
      {"default names neither", [](Json& j) { j["default_layer"] = "fc7-flop"; },
       {"default_layer", "or of a recipe", "\"fc7-flop\""}},
  };
  for (const Case& test_case : cases) {
    Json json = testing::WithTinyRecipes(Description());
    test_case.edit(json);
    const std::string message = RefusalOf(json, test_case.what);
    for (const std::string& expected : test_case.expected) {
      EXPECT_NE(message.find(expected), std::string::npos) << test_case.what << ": " << message;
    }
  }
}

TEST_F(ModelDescriptionTest, ShippedDescriptionsAreValid) {
  const auto models = testing::SourceDir() / "models";
  const ModelDescription caffenet = LoadModelDescription(models / "caffenet.json");
  EXPECT_EQ(caffenet.variants[0].framework, ModelFramework::kCaffe);
  EXPECT_EQ(caffenet.preprocessing.input_width, 227);
  EXPECT_EQ(caffenet.preprocessing.channel_order, ChannelOrder::kBgr);
  EXPECT_DOUBLE_EQ(caffenet.preprocessing.mean[0], 104);
  EXPECT_DOUBLE_EQ(caffenet.preprocessing.mean[1], 117);
  EXPECT_DOUBLE_EQ(caffenet.preprocessing.mean[2], 123);
  EXPECT_EQ(caffenet.default_layer, "fc7");
  // The paper's fc7 features are Caffe's, after the in-place ReLU: OpenCV's relu7 output.
  EXPECT_EQ(caffenet.Layer("fc7").blob, "relu7");
  EXPECT_EQ(caffenet.Layer("fc7").dimension, 4096);
  EXPECT_EQ(caffenet.Layer("fc6").blob, "relu6");
  EXPECT_EQ(caffenet.Layer("pool5").dimension, 9216);
  const ModelFile* weights = caffenet.variants[0].File(ModelFileRole::kWeights);
  ASSERT_NE(weights, nullptr);
  EXPECT_TRUE(weights->sha256.empty());  // "unknown": BVLC published only the SHA-1.
  EXPECT_EQ(weights->sha1.size(), 40u);
  ASSERT_EQ(caffenet.variants.size(), 2u);
  EXPECT_EQ(caffenet.variants[1].framework, ModelFramework::kOnnx);
  EXPECT_EQ(caffenet.variants[1].blobs.at("fc7"), "fc7_2");
  // The shipped deploy prototxt is what the description says it is.
  const ModelFile* config = caffenet.variants[0].File(ModelFileRole::kConfig);
  EXPECT_EQ(Sha256OfFile(models / config->file_name), config->sha256);

  const ModelDescription darknet = LoadModelDescription(models / "tiny-darknet.json");
  EXPECT_EQ(darknet.variants[0].framework, ModelFramework::kDarknet);
  EXPECT_EQ(darknet.preprocessing.channel_order, ChannelOrder::kRgb);
  EXPECT_NEAR(darknet.preprocessing.scale, 1.0 / 255, 1e-12);
  // The default is a recipe, chosen by cross-validation on the real crops' training split
  // (README, "Feature recipes").
  EXPECT_EQ(darknet.default_layer, "leaky18-meanmax");
  EXPECT_EQ(darknet.Recipe("").name, "leaky18-meanmax");
  EXPECT_EQ(darknet.Recipe("").dimension, 1024);
  EXPECT_EQ(darknet.Layer("leaky_18").pooling, FeaturePooling::kSpatialMean);
  EXPECT_EQ(darknet.Layer("leaky_18").dimension, 512);
  EXPECT_EQ(darknet.Layer("avgpool_20").dimension, 1000);
  EXPECT_EQ(darknet.Layer("softmax_21").dimension, 1000);
  // The recipes the comparison of issue 13 runs.
  const std::vector<std::pair<std::string, int>> darknet_recipes = {
      {"leaky18+avgpool20", 1512}, {"leaky18-mean", 512}, {"leaky18-mean-flip", 512},
      {"leaky18-meanmax", 1024}, {"leaky18-pyramid", 2560}};
  ASSERT_EQ(darknet.recipes.size(), darknet_recipes.size());
  for (size_t i = 0; i < darknet_recipes.size(); ++i) {
    EXPECT_EQ(darknet.recipes[i].name, darknet_recipes[i].first);
    EXPECT_EQ(darknet.recipes[i].dimension, darknet_recipes[i].second) << darknet_recipes[i].first;
  }
  EXPECT_TRUE(darknet.Recipe("leaky18-mean-flip").flip_average);
  EXPECT_EQ(darknet.Recipe("leaky18-pyramid").parts[0].pooling,
            FeaturePooling(FeaturePooling::kPyramid, {1, 2}));
  EXPECT_EQ(caffenet.Recipe("fc6+fc7").dimension, 8192);
  EXPECT_EQ(caffenet.Recipe("pool5-pyramid").dimension, 3584);
  EXPECT_TRUE(caffenet.Recipe("fc7-flip").flip_average);
  EXPECT_FALSE(caffenet.Recipe("").flip_average);  // The truck's default stays one pass per crop.
  EXPECT_FALSE(darknet.Recipe("").flip_average);
}

// Each broken description is refused with a message naming the file and the JSON key.
TEST_F(ModelDescriptionTest, BadDescriptionsNameFileAndKey) {
  struct Case {
    std::string what;
    std::function<void(Json&)> edit;
    std::string key;  // Expected in the message.
  };
  const std::vector<Case> cases = {
      {"unknown top-level key", [](Json& j) { j["layerz"] = Json::array(); }, "layerz"},
      {"missing framework", [](Json& j) { j.erase("framework"); }, "framework"},
      {"bad framework", [](Json& j) { j["framework"] = "torch"; }, "framework"},
      {"bad sha256", [](Json& j) { j["files"][1]["sha256"] = "abc"; }, "files[1].sha256"},
      {"bad role", [](Json& j) { j["files"][0]["role"] = "model"; }, "files[0].role"},
      {"folder in file name",
       [](Json& j) { j["files"][0]["file"] = "a/b.prototxt"; },
       "files[0].file"},
      {"unknown file key", [](Json& j) { j["files"][0]["md5"] = "x"; }, "files[0].md5"},
      {"negative size", [](Json& j) { j["files"][1]["size"] = -3; }, "files[1].size"},
      {"two weights", [](Json& j) { j["files"][0]["role"] = "weights"; }, "files[1].role"},
      {"caffe without config", [](Json& j) { j["files"].erase(0); }, "files"},
      {"bad pooling", [](Json& j) { j["layers"][3]["pooling"] = "avg"; }, "layers[3].pooling"},
      {"bad pyramid",
       [](Json& j) { j["layers"][3]["pooling"] = "pyramid:x"; },
       "layers[3].pooling"},
      {"zero dimension", [](Json& j) { j["layers"][1]["dimension"] = 0; }, "layers[1].dimension"},
      {"dimension not an integer",
       [](Json& j) { j["layers"][1]["dimension"] = "5"; },
       "layers[1].dimension"},
      {"duplicate layer", [](Json& j) { j["layers"][1]["name"] = "fc7"; }, "layers[1].name"},
      {"no layers", [](Json& j) { j["layers"] = Json::array(); }, "layers"},
      {"default layer not listed", [](Json& j) { j["default_layer"] = "fc8"; }, "default_layer"},
      {"mean of two values",
       [](Json& j) {
         j["preprocessing"]["mean"] = {1, 2};
       },
       "preprocessing.mean"},
      {"negative scale", [](Json& j) { j["preprocessing"]["scale"] = -1; }, "preprocessing.scale"},
      {"bad resize",
       [](Json& j) { j["preprocessing"]["resize"] = "crop"; },
       "preprocessing.resize"},
      {"bad channel order",
       [](Json& j) { j["preprocessing"]["channel_order"] = "gbr"; },
       "preprocessing.channel_order"},
      {"zero input width", [](Json& j) { j["input"]["width"] = 0; }, "input.width"},
      {"alternative blob for unknown layer",
       [](Json& j) { j["alternatives"][0]["blobs"]["fc9"] = "x"; },
       "alternatives[0].blobs.fc9"},
      {"onnx with a config",
       [](Json& j) {
         j["alternatives"][0]["files"].push_back(
             {{"role", "config"}, {"file", "x.pbtxt"}, {"sha256", "unknown"}});
       },
       "alternatives[0].files"},
      {"name not the file name", [](Json& j) { j["name"] = "other"; }, "name"},
  };
  for (const Case& test_case : cases) {
    Json json = Description();
    test_case.edit(json);
    const std::string message = RefusalOf(json, test_case.what);
    EXPECT_NE(message.find(test_case.key), std::string::npos) << test_case.what << ": " << message;
  }
}

TEST_F(ModelDescriptionTest, InvalidJsonNamesTheFile) {
  testing::WriteTextFile(files_.description, "{\"name\": \"tiny\",");
  const std::string message =
      testing::ErrorMessage([&] { LoadModelDescription(files_.description); });
  EXPECT_NE(message.find(files_.description.string()), std::string::npos) << message;
  EXPECT_NE(message.find("JSON"), std::string::npos) << message;
}

// Regression: nlohmann throws out_of_range (not parse_error) for a number beyond double.
TEST_F(ModelDescriptionTest, NumberBeyondDoubleIsAnInputErrorNamingTheFile) {
  Json description = Description();
  description["preprocessing"]["scale"] = 12345.5;
  std::string text = description.dump();
  ASSERT_NE(text.find("12345.5"), std::string::npos);
  text.replace(text.find("12345.5"), 7, "1e999");
  testing::WriteTextFile(files_.description, text);
  try {
    LoadModelDescription(files_.description);
    ADD_FAILURE() << "no error for 1e999";
  } catch (const InputError& error) {
    EXPECT_EQ(error.context().file, files_.description.string());
    EXPECT_NE(error.reason().find("JSON"), std::string::npos) << error.what();
  }
}

TEST(ModelEnumsTest, RoundTripAndListValidValues) {
  for (const auto value : {ModelFramework::kCaffe,
                           ModelFramework::kOnnx,
                           ModelFramework::kTensorflow,
                           ModelFramework::kDarknet}) {
    EXPECT_EQ(ParseModelFramework(ToString(value)), value);
  }
  EXPECT_EQ(ParseResizePolicy("shorter_side_center_crop"), ResizePolicy::kShorterSideCenterCrop);
  EXPECT_EQ(ParseChannelOrder("rgb"), ChannelOrder::kRgb);
  EXPECT_EQ(ParseModelFileRole("labels"), ModelFileRole::kLabels);
}

TEST(FeaturePoolingTextTest, RoundTripsWithTheOldNamesAsSynonyms) {
  const std::vector<std::pair<std::string, FeaturePooling>> forms = {
      {"none", FeaturePooling::kNone},
      {"mean", FeaturePooling::kMean},
      {"max", FeaturePooling::kMax},
      {"mean+max", FeaturePooling::kMeanMax},
      {"pyramid:1,2", FeaturePooling(FeaturePooling::kPyramid, {1, 2})},
      {"pyramid:3,1", FeaturePooling(FeaturePooling::kPyramid, {3, 1})}};
  for (const auto& [text, pooling] : forms) {
    EXPECT_EQ(ParseFeaturePooling(text), pooling) << text;
    EXPECT_EQ(ToString(pooling), text);
  }
  EXPECT_EQ(ParseFeaturePooling("spatial_mean"), FeaturePooling::kMean);
  EXPECT_EQ(ParseFeaturePooling("spatial_max"), FeaturePooling::kMax);
  EXPECT_NE(FeaturePooling(FeaturePooling::kPyramid, {1, 2}),
            FeaturePooling(FeaturePooling::kPyramid, {2, 1}));
  // A plain layer's identity keeps the old names, so its text is what it was.
  EXPECT_EQ(LayerPoolingText(FeaturePooling::kMean), "spatial_mean");
  EXPECT_EQ(LayerPoolingText(FeaturePooling::kMax), "spatial_max");
  EXPECT_EQ(LayerPoolingText(FeaturePooling::kMeanMax), "mean+max");

  for (const char* bad : {"avg", "Mean", "pyramid:", "pyramid:0", "pyramid:65", "pyramid:1,1",
                          "pyramid:1,x", "pyramid:1,", "pyramid:-1", "pyramid:1 2"}) {
    EXPECT_THROW(ParseFeaturePooling(bad), InputError) << bad;
    const std::string message = testing::ErrorMessage([&] { ParseFeaturePooling(bad); });
    EXPECT_NE(message.find("none | mean | max | mean+max | pyramid:L1,L2,..."), std::string::npos)
        << message;
    EXPECT_NE(message.find("\"" + std::string(bad) + "\""), std::string::npos) << message;
  }
  const std::string twice = testing::ErrorMessage([] { ParseFeaturePooling("pyramid:2,1,2"); });
  EXPECT_NE(twice.find("level 2 is given twice"), std::string::npos) << twice;
}

TEST_F(ModelDescriptionTest, SearchPathFindsTheFirstDescription) {
  testing::TemporaryDirectory other;
  Json json = Description();
  json["summary"] = "the other one";
  testing::WriteTextFile(other / "tiny.json", json.dump());
  EXPECT_EQ(FindModelDescription("tiny", {other.path(), dir_.path()}), other / "tiny.json");
  EXPECT_EQ(FindModelDescription("tiny", {dir_.path(), other.path()}), files_.description);

  testing::TemporaryDirectory empty;
  EXPECT_THROW(FindModelDescription("caffenet", {empty.path(), dir_.path()}), IoError);
  const std::string message = testing::ErrorMessage([&] {
    FindModelDescription("caffenet", {empty.path(), dir_.path()});
  });
  EXPECT_NE(message.find("caffenet.json"), std::string::npos) << message;
  EXPECT_NE(message.find(empty.path().string()), std::string::npos) << message;
  EXPECT_NE(message.find("tiny"), std::string::npos) << message;  // What is there instead.
  EXPECT_THROW(FindModelDescription("../etc/passwd", {dir_.path()}), InputError);
}

TEST_F(ModelDescriptionTest, ResolveVerifiesFilesAndKeepsTheirContent) {
  const ResolvedModel model = ResolveModel(LoadModelDescription(files_.description), {dir_.path()});
  EXPECT_EQ(model.variant().name, "primary");
  ASSERT_EQ(model.files.size(), 2u);
  const ResolvedFile* weights = model.File(ModelFileRole::kWeights);
  ASSERT_NE(weights, nullptr);
  EXPECT_EQ(weights->path, files_.caffemodel);
  EXPECT_EQ(weights->verified_by, "sha256");
  EXPECT_EQ(weights->content, net_.CaffeModel());
  EXPECT_TRUE(model.warnings.empty());
  // The model digest covers the files that make the features, in a fixed form.
  const std::string expected = Sha256Hex("config " + Sha256OfFile(files_.prototxt) + "\nweights " +
                                         Sha256OfFile(files_.caffemodel) + "\n");
  EXPECT_EQ(model.model_sha256, expected);
}

TEST_F(ModelDescriptionTest, FilesAreFoundInTheFirstFolderThatHasThem) {
  testing::TemporaryDirectory first;
  std::filesystem::copy_file(files_.prototxt, first / "tiny.prototxt");
  const ResolvedModel model =
      ResolveModel(LoadModelDescription(files_.description), {first.path(), dir_.path()});
  EXPECT_EQ(model.File(ModelFileRole::kConfig)->path, first / "tiny.prototxt");
  EXPECT_EQ(model.File(ModelFileRole::kWeights)->path, files_.caffemodel);
}

TEST_F(ModelDescriptionTest, Sha256MismatchNamesTheFileAndKey) {
  Json json = Description();
  json["files"][1]["sha256"] = std::string(64, 'a');
  WriteDescription(json);
  const ModelDescription description = LoadModelDescription(files_.description);
  EXPECT_THROW(ResolveModel(description, {dir_.path()}), InputError);
  const std::string message =
      testing::ErrorMessage([&] { ResolveModel(description, {dir_.path()}); });
  EXPECT_NE(message.find(files_.caffemodel.string()), std::string::npos) << message;
  EXPECT_NE(message.find("files[1].sha256"), std::string::npos) << message;
  EXPECT_NE(message.find(Sha256OfFile(files_.caffemodel)), std::string::npos) << message;
}

TEST_F(ModelDescriptionTest, TruncatedFileFailsTheSizeCheck) {
  const std::string model = net_.CaffeModel();
  testing::WriteBinaryFile(files_.caffemodel, std::string_view(model).substr(0, model.size() / 2));
  const ModelDescription description = LoadModelDescription(files_.description);
  EXPECT_THROW(ResolveModel(description, {dir_.path()}), InputError);
  const std::string message =
      testing::ErrorMessage([&] { ResolveModel(description, {dir_.path()}); });
  EXPECT_NE(message.find(files_.caffemodel.string()), std::string::npos) << message;
  EXPECT_NE(message.find("files[1].size"), std::string::npos) << message;
  EXPECT_NE(message.find(std::to_string(model.size() / 2) + " bytes"), std::string::npos)
      << message;
}

TEST_F(ModelDescriptionTest, MissingFileNamesItAndTheFoldersSearched) {
  std::filesystem::remove(files_.caffemodel);
  std::filesystem::remove(files_.onnx);
  const ModelDescription description = LoadModelDescription(files_.description);
  EXPECT_THROW(ResolveModel(description, {dir_.path()}), IoError);
  const std::string message =
      testing::ErrorMessage([&] { ResolveModel(description, {dir_.path()}); });
  EXPECT_NE(message.find("tiny.caffemodel not found"), std::string::npos) << message;
  EXPECT_NE(message.find("tiny.onnx not found"), std::string::npos) << message;
  EXPECT_NE(message.find(dir_.path().string()), std::string::npos) << message;
  EXPECT_NE(message.find(files_.description.string()), std::string::npos) << message;
}

TEST_F(ModelDescriptionTest, MissingPrimaryFilesFallBackToTheAlternative) {
  std::filesystem::remove(files_.caffemodel);
  const ResolvedModel model = ResolveModel(LoadModelDescription(files_.description), {dir_.path()});
  EXPECT_EQ(model.variant().name, "onnx");
  ASSERT_EQ(model.files.size(), 1u);
  EXPECT_EQ(model.files[0].path, files_.onnx);
  EXPECT_EQ(model.model_sha256, Sha256Hex("weights " + Sha256OfFile(files_.onnx) + "\n"));
}

TEST_F(ModelDescriptionTest, LabelsAreVerifiedWhenFoundAndOptionalOtherwise) {
  Json json = Description();
  json["files"].push_back(
      {{"role", "labels"}, {"file", "tiny.names"}, {"sha256", Sha256Hex("a\nb\nc\n")}});
  WriteDescription(json);
  EXPECT_EQ(ResolveModel(LoadModelDescription(files_.description), {dir_.path()}).files.size(), 2u);
  testing::WriteTextFile(dir_ / "tiny.names", "a\nb\nc\n");
  const ResolvedModel model = ResolveModel(LoadModelDescription(files_.description), {dir_.path()});
  ASSERT_NE(model.File(ModelFileRole::kLabels), nullptr);
  // Labels do not change the features, so not the model digest either.
  EXPECT_EQ(model.model_sha256,
            ResolveModel(LoadModelDescription(files_.description), {dir_.path()}).model_sha256);
  testing::WriteTextFile(dir_ / "tiny.names", "a\nb\nx\n");
  EXPECT_THROW(ResolveModel(LoadModelDescription(files_.description), {dir_.path()}), InputError);
}

TEST_F(ModelDescriptionTest, UnknownSha256IsCheckedBySha1AndReported) {
  Json json = Description();
  json["files"][1]["sha256"] = "unknown";
  json["files"][1]["sha1"] = Sha1Hex(net_.CaffeModel());
  WriteDescription(json);
  const ResolvedModel model = ResolveModel(LoadModelDescription(files_.description), {dir_.path()});
  const ResolvedFile* weights = model.File(ModelFileRole::kWeights);
  EXPECT_EQ(weights->verified_by, "sha1");
  EXPECT_EQ(weights->sha256, Sha256OfFile(files_.caffemodel));
  ASSERT_EQ(model.warnings.size(), 1u);
  EXPECT_NE(model.warnings[0].find("files[1].sha256 is \"unknown\""), std::string::npos)
      << model.warnings[0];
  EXPECT_NE(model.warnings[0].find(weights->sha256), std::string::npos) << model.warnings[0];

  json["files"][1]["sha1"] = std::string(40, '0');
  WriteDescription(json);
  const ModelDescription wrong = LoadModelDescription(files_.description);
  const std::string message = testing::ErrorMessage([&] { ResolveModel(wrong, {dir_.path()}); });
  EXPECT_NE(message.find("files[1].sha1"), std::string::npos) << message;
  EXPECT_NE(message.find(files_.caffemodel.string()), std::string::npos) << message;
}

// Sets an environment variable for one test and puts the old value back.
class ScopedEnvironment {
 public:
  ScopedEnvironment(const char* name, const char* value) : name_(name) {
    if (const char* old = std::getenv(name)) old_ = old;
    if (value != nullptr) {
      ::setenv(name, value, 1);
    } else {
      ::unsetenv(name);
    }
  }
  ~ScopedEnvironment() {
    if (old_) {
      ::setenv(name_, old_->c_str(), 1);
    } else {
      ::unsetenv(name_);
    }
  }

 private:
  const char* name_;
  std::optional<std::string> old_;
};

TEST(ModelSearchPathTest, CallersFoldersThenTheVariableThenModelsThenTheShippedOnes) {
  using Path = std::filesystem::path;
  // This test runs the build tree's library, whose shipped descriptions are the source tree's.
  EXPECT_TRUE(std::filesystem::equivalent(ShippedModelFolder(), testing::SourceDir() / "models"))
      << ShippedModelFolder();
  {
    const ScopedEnvironment unset("WOC_MODEL_PATH", nullptr);
    EXPECT_EQ(DefaultModelSearchPath({"/a", "b"}),
              (std::vector<Path>{"/a", "b", "models", ShippedModelFolder()}));
    EXPECT_EQ(DefaultModelSearchPath(), (std::vector<Path>{"models", ShippedModelFolder()}));
  }
  const ScopedEnvironment set("WOC_MODEL_PATH", "/x::rel/y:");
  EXPECT_EQ(DefaultModelSearchPath({"/a"}),
            (std::vector<Path>{"/a", "/x", "rel/y", "models", ShippedModelFolder()}));
}

// The shipped descriptions are found whatever the working directory, and a miss names every
// folder searched, a relative one with the directory it was searched in.
TEST(ModelSearchPathTest, FindsShippedDescriptionsAndNamesEveryFolderItSearched) {
  const ScopedEnvironment unset("WOC_MODEL_PATH", nullptr);
  const std::filesystem::path found =
      FindModelDescription("tiny-darknet", DefaultModelSearchPath());
  EXPECT_TRUE(
      std::filesystem::equivalent(found, testing::SourceDir() / "models" / "tiny-darknet.json"))
      << found;
  testing::TemporaryDirectory dir;
  const std::string message = testing::ErrorMessage(
      [&] { FindModelDescription("nonesuch", DefaultModelSearchPath({dir.path()})); });
  EXPECT_NE(message.find(dir.path().string()), std::string::npos) << message;
  EXPECT_NE(message.find("models (" + (std::filesystem::current_path() / "models").string() + ")"),
            std::string::npos)
      << message;
  EXPECT_NE(message.find(ShippedModelFolder().string()), std::string::npos) << message;
  EXPECT_NE(message.find("tiny-darknet"), std::string::npos)
      << "the descriptions there: " << message;
}

TEST(Sha1Test, KnownVectors) {
  EXPECT_EQ(Sha1Hex(""), "da39a3ee5e6b4b0d3255bfef95601890afd80709");
  EXPECT_EQ(Sha1Hex("abc"), "a9993e364706816aba3e25717850c26c9cd0d89d");
  EXPECT_EQ(Sha1Hex("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"),
            "84983e441c3bd26ebaae4aa1f95129e5e54670f1");
  EXPECT_EQ(Sha1Hex(std::string(1000000, 'a')), "34aa973cd4c4daa4f61eeb2bdbad27316534016f");
}

}  // namespace
}  // namespace woc
