// Making a feature extractor from a model name: "hog", or the name of a model description found
// in the model search path (see model_description.h).
#pragma once

#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "woc/runtime/features/feature_extractor.h"
#include "woc/runtime/features/model_description.h"
#include "woc/runtime/features/onednn_network.h"

namespace woc {

class DnnFeatureExtractor;

struct FeatureExtractorOptions {
  std::string model = "hog";   // Model description name (e.g. "caffenet", "tiny-darknet"), or "hog".
  std::string layer;           // Layer or recipe to make; "" = the description's default_layer.
  std::vector<std::filesystem::path> model_search_path;  // Folders with <model>.json and its files.
  int batch_size = 8;          // Crops per forward pass.
  int threads = 0;             // Threads of one extractor (0 = all cores).
  // Inference engine of a CNN; unset = the description's "engine" (HOG runs none).
  std::optional<InferenceEngine> engine;
  // int8 input ranges of a CNN (dnn_feature_extractor.h); unset = FP32.
  std::optional<Int8Calibration> int8;
  // A CNN keeps OpenCV's copy of its network, for DnnFeatureExtractor::CalibrateInt8.
  bool keep_opencv_network = false;
  void Check() const;          // Throws UsageError.
};

// "hog" gives a HogFeatureExtractor with the default HogOptions (layer must be "" or "hog"; it
// runs on the calling thread, batch_size and threads do not apply);
// any other name a DnnFeatureExtractor: the description <model>.json is found in
// model_search_path, its files are found there too and verified, the network is loaded and the
// layer or recipe checked (ModelDescription::Recipe resolves the name). Throws UsageError for bad
// options or an unknown name, IoError when the description or its files are missing, InputError
// for files that fail verification or loading.
std::unique_ptr<FeatureExtractor> CreateFeatureExtractor(const FeatureExtractorOptions& options);

// The CNN extractor of several layers or recipes of one description at once (options.layer is
// ignored; `names` in the order wanted, "" = the default): one forward pass serves them all
// (DnnFeatureExtractor::ExtractLayers). Fails as CreateFeatureExtractor does, and with
// UsageError for model "hog", no names or a name given twice.
std::unique_ptr<DnnFeatureExtractor> CreateDnnFeatureExtractor(
    const FeatureExtractorOptions& options, const std::vector<std::string>& names);

// The extractor that computes exactly the features `identity` describes (a model bundle's or a
// feature cache's): HOG, or the recipe of the named description called identity.layer, or the
// layer whose name or blob is identity.layer, whose identity then matches in every field (int8
// features need the same `int8` calibration: its digest is part of the identity). Throws
// IoError when the description or its files are missing, InputError naming the differing
// fields when nothing in the description gives these features (e.g. the model files have
// changed); for a recipe that has changed, the message gives the recipe the features were made
// with and the description's, both as CanonicalRecipe writes them.
std::unique_ptr<FeatureExtractor> CreateFeatureExtractorFor(
    const FeatureIdentity& identity,
    const std::vector<std::filesystem::path>& model_search_path,
    int batch_size = 8,
    int threads = 0,
    std::optional<InferenceEngine> engine = std::nullopt,
    std::optional<Int8Calibration> int8 = std::nullopt);

}  // namespace woc
