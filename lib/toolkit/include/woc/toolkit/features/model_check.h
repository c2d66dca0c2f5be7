// Trying out a described feature network (`woc model check`): find and verify its files, load it,
// make every described layer and recipe once and report shapes, dimensions and times. Offline-only: a vehicle loads its
// network through DnnFeatureExtractor (woc/runtime/features/dnn_feature_extractor.h) and needs no report.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "woc/runtime/features/model_description.h"

namespace woc {

// What `woc model check` reports.
struct ModelCheckSummary {
  struct File {
    std::string role;
    std::string file_name;
    std::filesystem::path path;
    int64_t size_bytes = 0;
    std::string sha256;
    std::string verified_by;  // "sha256", "sha1", "size" or "none".
  };
  struct Layer {
    std::string name;
    std::string blob;
    std::string pooling;
    std::vector<int> blob_shape;  // At batch 1, before pooling.
    int dimension = 0;
  };
  struct RecipePart {
    std::string layer;
    std::string blob;
    std::string pooling;
    bool l2 = false;
    std::vector<int> blob_shape;  // At batch 1, before pooling.
    int dimension = 0;            // Values this part adds.
  };
  struct Recipe {
    std::string name;
    std::vector<RecipePart> parts;
    bool flip_average = false;
    int dimension = 0;
  };
  std::string model;
  std::filesystem::path description;
  std::string variant;  // "primary" or the alternative's name.
  std::string framework;
  std::string model_sha256;
  std::string engine;       // "opencv" or "onednn".
  std::string engine_note;  // Why "auto" chose OpenCV, or "".
  int input_width = 0;
  int input_height = 0;
  std::vector<File> files;
  std::vector<Layer> layers;
  std::vector<Recipe> recipes;  // The description's recipes, in its order.
  std::vector<std::string> warnings;
  double verify_seconds = 0;   // Finding, reading and hashing the files.
  double load_seconds = 0;     // Building the network.
  // One forward pass of one crop for all layers and recipes (and the crop's mirror image when
  // a recipe averages over it: forward_mirrored).
  double forward_seconds = 0;
  bool forward_mirrored = false;
  int threads = 0;

  std::string BriefReport() const;  // A few lines for the console.
  std::string ToJson() const;       // Everything, as a JSON object.
};

// Finds `name`.json and its files in `search_dirs`, verifies them, loads the network, makes every
// described layer and recipe in one forward pass of a gray crop and reports shapes, dimensions
// and times. A recipe whose pooling or dimension does not fit the network is an InputError, as
// the extractor's check at load makes it. Throws as
// FindModelDescription, ResolveModel and DnnFeatureExtractor do.
ModelCheckSummary CheckModel(const std::string& name,
                             const std::vector<std::filesystem::path>& search_dirs,
                             int threads = 0,
                             std::optional<InferenceEngine> engine = std::nullopt);

}  // namespace woc
