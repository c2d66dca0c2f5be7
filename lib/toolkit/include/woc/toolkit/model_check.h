// Trying out a described feature network (`woc model check`): find and verify its files, load it,
// read every described layer once and report shapes and times. Offline-only: a vehicle loads its
// network through DnnFeatureExtractor (woc/runtime/dnn_feature_extractor.h) and needs no report.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "woc/runtime/model_description.h"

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
  std::vector<std::string> warnings;
  double verify_seconds = 0;   // Finding, reading and hashing the files.
  double load_seconds = 0;     // Building the network.
  double forward_seconds = 0;  // One forward pass of one crop, all layers.
  int threads = 0;

  std::string BriefReport() const;  // A few lines for the console.
  std::string ToJson() const;       // Everything, as a JSON object.
};

// Finds `name`.json and its files in `search_dirs`, verifies them, loads the network, reads every
// described layer in one forward pass of a gray crop and reports shapes and times. Throws as
// FindModelDescription, ResolveModel and DnnFeatureExtractor do.
ModelCheckSummary CheckModel(const std::string& name,
                             const std::vector<std::filesystem::path>& search_dirs,
                             int threads = 0,
                             std::optional<InferenceEngine> engine = std::nullopt);

}  // namespace woc
