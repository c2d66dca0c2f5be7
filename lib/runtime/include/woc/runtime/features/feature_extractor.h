// Turning image crops into feature vectors: the interface every back end implements (a CNN read
// by OpenCV's dnn module and run by OpenCV or oneDNN, or HOG), and the identity that says which
// features a vector holds.
//
// Two feature vectors can be compared, cached together or fed to the same classifier only when
// their FeatureIdentity is equal: same model files, layer, preprocessing and dimension.
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "woc/runtime/features/int8_calibration.h"

namespace woc {

struct FeatureIdentity {
  std::string model_name;     // Name of the model description, e.g. "caffenet", or "hog".
  std::string model_sha256;   // SHA-256 over the model files' digests; "" for HOG.
  // Blob read, e.g. "relu7", "leaky_18"; a recipe's name ("leaky18+avgpool20"); "hog" for HOG.
  std::string layer;
  // Canonical text of the preprocessing and pooling applied (a recipe's exactly, see
  // CanonicalPreprocessing in dnn_feature_extractor.h).
  std::string preprocessing;
  int dimension = 0;          // Length of each feature vector.

  // Equal when every member is (written out, not defaulted: the header is C++17). A new member
  // belongs in this comparison too.
  bool operator==(const FeatureIdentity& other) const {
    return model_name == other.model_name && model_sha256 == other.model_sha256 &&
           layer == other.layer && preprocessing == other.preprocessing &&
           dimension == other.dimension;
  }
  bool operator!=(const FeatureIdentity& other) const { return !(*this == other); }
};

// One-line description, e.g. "caffenet/relu7 (4096-d, sha256 1a2b3c4d...)".
std::string ToString(const FeatureIdentity& identity);

// "" when the identities are equal, else "field: expected 'X', found 'Y'; ..." for each
// field that differs.
std::string DescribeIdentityMismatch(const FeatureIdentity& expected, const FeatureIdentity& found);

// Threads: an extractor is not thread-safe (buffers, plans and counters change on each pass);
// use one per thread, e.g. one per pipeline. Extractors share no state, so several run at once
// on different threads; their const accessors may be read from any thread.
class FeatureExtractor {
 public:
  virtual ~FeatureExtractor() = default;

  virtual const FeatureIdentity& identity() const = 0;
  int dimension() const { return identity().dimension; }
  // The inference engine that runs the network ("opencv", "onednn" or "onednn-int8"); "" for
  // extractors that run none (HOG). Not part of the identity: the FP32 engines give the same
  // features to rounding (int8's differ, and its calibration digest is in the identity).
  virtual std::string engine() const { return ""; }
  // Why the engine is not the one "auto" prefers (oneDNN cannot run the network), or "".
  virtual std::string engine_note() const { return ""; }
  // The int8 ranges the network runs with (int8_calibration.h), or nullptr for FP32 / no
  // network. Its digest is part of the identity; the calibration itself travels with caches
  // and bundles so that the same int8 network can be rebuilt.
  virtual const Int8Calibration* int8_calibration() const { return nullptr; }

  // Features of each crop as a crops.size() x dimension() CV_32F matrix, row i for crops[i].
  // Crops are 8-bit BGR (or grayscale) images of any size. Throws InputError naming the crop's
  // index for an empty or unsupported image. Not thread-safe: use one extractor per thread.
  virtual cv::Mat Extract(const std::vector<cv::Mat>& crops) = 0;
};

}  // namespace woc
