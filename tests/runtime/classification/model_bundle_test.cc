// Model bundles: what is written reads back identically, and every altered part is refused
// with the file and field named.
#include "woc/runtime/classification/model_bundle.h"

#include <gtest/gtest.h>

#include <fstream>

#include "test_support.h"
#include "woc/runtime/base/build_info.h"
#include "woc/runtime/base/error.h"
#include "woc/runtime/base/sha256.h"

namespace woc {
namespace {

ModelBundle MakeBundle(FeatureNormalization normalization, bool platt,
                       ClassifierScheme scheme = ClassifierScheme::kOneVsOne) {
  const int dimension = 6;
  const int binaries = 3;
  LinearClassifier::WeightMatrix weights(binaries, dimension);
  cv::Mat random(binaries, dimension, CV_32F);
  cv::randn(random, 0, 1);
  for (int r = 0; r < binaries; ++r) {
    for (int c = 0; c < dimension; ++c) weights(r, c) = random.at<float>(r, c);
  }
  Eigen::VectorXd bias(binaries);
  bias << 0.25, -1.0 / 3.0, 1e-9;
  FeatureNormalizer normalizer;
  if (normalization == FeatureNormalization::kL2) normalizer = FeatureNormalizer::L2();
  if (normalization == FeatureNormalization::kStandardize) {
    normalizer = FeatureNormalizer::Standardize({0.1f, 0.2f, 0.3f, -4, 5, 6},
                                                {1, 2, 0.5f, 0.25f, 3, 1e-3f});
  }
  std::vector<PlattSigmoid> sigmoids;
  if (platt) sigmoids = {{-1.5, 0.1}, {-2.0, -0.2}, {-0.7, 0.0}};
  ModelBundle bundle;
  bundle.classifier = LinearClassifier({"forklift", "pallet", "human"}, scheme, normalizer,
                                       weights, bias, sigmoids);
  bundle.feature = {"tiny-darknet", std::string(64, 'a'), "leaky_18", "224x224 rgb /255 mean",
                    dimension};
  bundle.feature_engine = "onednn";
  bundle.training = {{"data", {{"path", "cache.h5"}, {"sha256", std::string(64, 'b')}}}};
  return bundle;
}

void WriteBundle(const std::filesystem::path& folder, const SerializedModelBundle& serialized) {
  testing::WriteTextFile(folder / ModelBundle::kManifestFileName, serialized.manifest);
  testing::WriteTextFile(folder / ModelBundle::kWeightsFileName, serialized.weights);
}

std::string LoadError(const std::filesystem::path& folder) {
  try {
    LoadModelBundle(folder);
  } catch (const InputError& error) {
    return error.what();
  }
  return "(no error)";
}

TEST(ModelBundleTest, RoundTripsEveryPart) {
  testing::TemporaryDirectory dir;
  for (const auto normalization : {FeatureNormalization::kNone, FeatureNormalization::kL2,
                                   FeatureNormalization::kStandardize}) {
    for (const bool platt : {false, true}) {
      for (const auto scheme : {ClassifierScheme::kOneVsOne, ClassifierScheme::kOneVsRest}) {
        const ModelBundle bundle = MakeBundle(normalization, platt, scheme);
        const std::filesystem::path folder =
            dir / (std::string(ToString(normalization)) + (platt ? "-platt-" : "-") +
                   std::string(ToString(scheme)));
        WriteBundle(folder, SerializeModelBundle(bundle));
        const ModelBundle loaded = LoadModelBundle(folder);
        const LinearClassifier& a = bundle.classifier;
        const LinearClassifier& b = loaded.classifier;
        EXPECT_EQ(b.class_names(), a.class_names());
        EXPECT_EQ(b.scheme(), a.scheme());
        EXPECT_TRUE(b.normalizer() == a.normalizer()) << folder;
        EXPECT_EQ(b.weights(), a.weights());
        EXPECT_EQ(b.bias(), a.bias());  // Bit-exact: doubles are stored as doubles.
        ASSERT_EQ(b.platt().size(), a.platt().size());
        for (size_t i = 0; i < a.platt().size(); ++i) {
          EXPECT_EQ(b.platt()[i].a, a.platt()[i].a);
          EXPECT_EQ(b.platt()[i].b, a.platt()[i].b);
        }
        EXPECT_EQ(loaded.feature, bundle.feature);
        EXPECT_EQ(loaded.feature_engine, "onednn");
        EXPECT_EQ(loaded.size_table.ToJson(), SizeTable::PaperTable().ToJson());
        EXPECT_EQ(loaded.training, bundle.training);
        EXPECT_EQ(loaded.created_by_commit, GetBuildInfo().git_commit);
        EXPECT_EQ(loaded.weights_sha256,
                  Sha256OfFile(folder / ModelBundle::kWeightsFileName));
      }
    }
  }
}

TEST(ModelBundleTest, WeightsFileIsCompactAndLittleEndian) {
  const ModelBundle bundle = MakeBundle(FeatureNormalization::kStandardize, true);
  const std::string weights = EncodeLinearWeights(bundle.classifier);
  // 40-byte header, 3 x 6 float weights, 3 double biases, 2 x 6 float mean/stddev, 2 x 3 doubles.
  EXPECT_EQ(weights.size(), 40u + 3 * 6 * 4 + 3 * 8 + 2 * 6 * 4 + 2 * 3 * 8);
  EXPECT_EQ(weights.substr(0, 7), "WOCLINW");
  EXPECT_EQ(static_cast<uint8_t>(weights[12]), 3);  // Classes, low byte first.
  EXPECT_EQ(static_cast<uint8_t>(weights[13]), 0);
  EXPECT_EQ(static_cast<uint8_t>(weights[20]), 6);  // Dimension.
}

TEST(ModelBundleTest, RefusesAlteredWeightsNamingTheFile) {
  testing::TemporaryDirectory dir;
  SerializedModelBundle serialized = SerializeModelBundle(MakeBundle(FeatureNormalization::kNone, false));
  serialized.weights[100] ^= 0x01;
  WriteBundle(dir.path(), serialized);
  const std::string message = LoadError(dir.path());
  EXPECT_NE(message.find((dir / "weights.bin").string()), std::string::npos) << message;
  EXPECT_NE(message.find("SHA-256"), std::string::npos) << message;
  EXPECT_NE(message.find("weights.sha256"), std::string::npos) << message;
}

TEST(ModelBundleTest, RefusesManifestFieldsThatDisagreeWithTheWeights) {
  const ModelBundle bundle = MakeBundle(FeatureNormalization::kStandardize, false);
  const SerializedModelBundle good = SerializeModelBundle(bundle);
  const auto with = [&](const std::function<void(nlohmann::json&)>& change) {
    nlohmann::json manifest = nlohmann::json::parse(good.manifest);
    change(manifest);
    return SerializedModelBundle{manifest.dump(2), good.weights};
  };
  struct Case {
    std::string field;
    std::function<void(nlohmann::json&)> change;
  };
  const std::vector<Case> cases = {
      {"feature.dimension", [](nlohmann::json& m) { m["feature"]["dimension"] = 7; }},
      {"format_version", [](nlohmann::json& m) { m["format_version"] = 2; }},
      {"scheme", [](nlohmann::json& m) { m["scheme"] = "one_vs_rest"; }},
      {"normalization", [](nlohmann::json& m) { m["normalization"] = "l2"; }},
      {"probability", [](nlohmann::json& m) { m["probability"] = true; }},
      {"weights.bytes", [](nlohmann::json& m) { m["weights"]["bytes"] = 12; }},
      {"header.classes", [](nlohmann::json& m) { m["classes"].push_back("clutter"); }},
      {"binary_classifiers[1]",
       [](nlohmann::json& m) { m["binary_classifiers"][1] = {"human", "forklift"}; }},
      {"feature.layer", [](nlohmann::json& m) { m["feature"].erase("layer"); }},
      {"feature.model_sha256", [](nlohmann::json& m) { m["feature"]["model_sha256"] = "abc"; }},
      {"weights.file", [](nlohmann::json& m) { m["weights"]["file"] = "../weights.bin"; }},
      {"feature.engine", [](nlohmann::json& m) { m["feature"]["engine"] = 2; }},
  };
  testing::TemporaryDirectory dir;
  for (size_t i = 0; i < cases.size(); ++i) {
    const Case& c = cases[i];
    const std::filesystem::path folder = dir / ("case" + std::to_string(i));
    WriteBundle(folder, with(c.change));
    const std::string message = LoadError(folder);
    EXPECT_NE(message.find(c.field), std::string::npos) << c.field << ": " << message;
    EXPECT_NE(message.find("manifest.json"), std::string::npos) << c.field << ": " << message;
  }
}

TEST(ModelBundleTest, TheFeatureEngineIsOptionalProvenance) {
  testing::TemporaryDirectory dir;
  ModelBundle bundle = MakeBundle(FeatureNormalization::kL2, false);
  const SerializedModelBundle with_engine = SerializeModelBundle(bundle);
  EXPECT_EQ(nlohmann::json::parse(with_engine.manifest)["feature"]["engine"], "onednn");

  // A manifest written before woc recorded the engine loads, with the engine unknown.
  nlohmann::json old = nlohmann::json::parse(with_engine.manifest);
  old["feature"].erase("engine");
  WriteBundle(dir / "old", {old.dump(2), with_engine.weights});
  const ModelBundle loaded = LoadModelBundle(dir / "old");
  EXPECT_EQ(loaded.feature_engine, std::nullopt);
  EXPECT_EQ(loaded.feature, bundle.feature);
  EXPECT_EQ(loaded.weights_sha256, Sha256Hex(with_engine.weights));

  // Unknown is written as no field; "" (no network, e.g. HOG) and a combined record as given.
  bundle.feature_engine = std::nullopt;
  EXPECT_FALSE(
      nlohmann::json::parse(SerializeModelBundle(bundle).manifest)["feature"].contains("engine"));
  for (const std::string engine : {"", "onednn+opencv"}) {
    bundle.feature_engine = engine;
    WriteBundle(dir / ("engine-" + engine), SerializeModelBundle(bundle));
    EXPECT_EQ(LoadModelBundle(dir / ("engine-" + engine)).feature_engine, engine);
  }
}

TEST(ModelBundleTest, RefusesTruncatedWeightsEvenWithAMatchingDigest) {
  testing::TemporaryDirectory dir;
  const SerializedModelBundle good = SerializeModelBundle(MakeBundle(FeatureNormalization::kNone, false));
  const std::string truncated = good.weights.substr(0, good.weights.size() - 8);
  nlohmann::json manifest = nlohmann::json::parse(good.manifest);
  manifest["weights"]["sha256"] = Sha256Hex(truncated);
  manifest["weights"]["bytes"] = truncated.size();
  WriteBundle(dir.path(), {manifest.dump(), truncated});
  const std::string message = LoadError(dir.path());
  EXPECT_NE(message.find("weights.bin"), std::string::npos) << message;
  EXPECT_NE(message.find("bytes"), std::string::npos) << message;
}

// Regression: nlohmann throws out_of_range (not parse_error) for a number beyond double.
TEST(ModelBundleTest, NumberBeyondDoubleIsAnInputErrorNamingTheManifest) {
  const SerializedModelBundle good =
      SerializeModelBundle(MakeBundle(FeatureNormalization::kNone, false));
  nlohmann::json manifest = nlohmann::json::parse(good.manifest);
  manifest["training"]["loss"] = 12345.5;
  std::string text = manifest.dump();
  ASSERT_NE(text.find("12345.5"), std::string::npos);
  text.replace(text.find("12345.5"), 7, "1e999");
  try {
    ParseModelBundle(text, good.weights, "bundle");
    ADD_FAILURE() << "no error for 1e999";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("manifest.json"), std::string::npos) << error.what();
    EXPECT_NE(error.reason().find("JSON"), std::string::npos) << error.what();
  }
}

TEST(ModelBundleTest, MissingFilesAreIoErrors) {
  testing::TemporaryDirectory dir;
  EXPECT_THROW(LoadModelBundle(dir / "absent"), IoError);
  const SerializedModelBundle good = SerializeModelBundle(MakeBundle(FeatureNormalization::kNone, false));
  testing::WriteTextFile(dir / "only-manifest" / ModelBundle::kManifestFileName, good.manifest);
  try {
    LoadModelBundle(dir / "only-manifest");
    FAIL();
  } catch (const IoError& error) {
    EXPECT_NE(std::string(error.what()).find("weights.bin"), std::string::npos) << error.what();
  }
  testing::WriteTextFile(dir / "bad-json" / ModelBundle::kManifestFileName, "{not json");
  testing::WriteTextFile(dir / "bad-json" / ModelBundle::kWeightsFileName, good.weights);
  EXPECT_NE(LoadError(dir / "bad-json").find("manifest.json"), std::string::npos);
}

TEST(ModelBundleTest, SerializeRefusesAnIdentityOfAnotherDimension) {
  ModelBundle bundle = MakeBundle(FeatureNormalization::kNone, false);
  bundle.feature.dimension = 4096;
  EXPECT_THROW(SerializeModelBundle(bundle), InputError);
}

}  // namespace
}  // namespace woc
