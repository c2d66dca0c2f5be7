// CNN features: any network a model description names (Caffe, ONNX, TensorFlow, Darknet), read
// by OpenCV's importers and run by OpenCV dnn or by oneDNN (onednn_network.h), one or several
// layers read in one forward pass, batched, with the description's preprocessing and pooling.
#pragma once

#include <filesystem>
#include <memory>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "woc/runtime/feature_extractor.h"
#include "woc/runtime/model_description.h"
#include "woc/runtime/onednn_network.h"

namespace woc {

// Largest difference between the engines' features that still counts as the same feature:
// max |opencv - onednn| over max |opencv|, per vector. The oneDNN engine is used only after it
// has matched OpenCV to this on a test crop at load time.
inline constexpr double kEngineAgreement = 1e-4;

// How far int8 may move the features on the calibration crops, as the mean relative L2 error of
// the feature vectors: 5 % of a vector's norm, fixed before any test split was looked at.
// CalibrateInt8 measures each quantizable step's error alone, takes the steps that move the
// features least while their errors summed in quadrature (independent rounding noise adds up
// that way) stay within this, then measures the network with all of them and moves the worst
// back to FP32 until the measured error is within it too. The others stay FP32.
inline constexpr double kInt8FeatureErrorBudget = 0.05;
// Crops (spread over the calibration crops) on which each step's error is measured.
inline constexpr size_t kInt8TrialCrops = 32;

struct DnnExtractorOptions {
  std::vector<std::string> layers;  // Layer names of the description; empty = its default layer.
  int batch_size = 8;               // Crops per forward pass (>= 1).
  // Threads of a forward pass; 0 = all cores. With oneDNN the count is set for the calling
  // thread only (OpenMP's per-thread setting), so extractors on different threads may differ.
  // OpenCV's count is process-wide: with the OpenCV engine each pass sets it
  // (cv::setNumThreads) when it differs, so extractors used at the same time in one process
  // must agree. Two extractors on two threads with 1 thread each is the "one network per
  // worker" set-up (OpenCV runs only one parallel loop at a time: a second concurrent one would
  // run serially anyway).
  int threads = 0;
  // Inference engine; unset = the description's "engine" (model_description.h). kAuto uses
  // oneDNN where it runs every needed layer and OpenCV otherwise, and says why once per process.
  std::optional<InferenceEngine> engine;
  // Runs the network on int8 (onednn_network.h) with these ranges, measured by CalibrateInt8()
  // on training crops. Needs the oneDNN engine; the features differ from FP32's, so the
  // identity's preprocessing text names the calibration ("int8=<digest>").
  std::optional<Int8Calibration> int8;
  // Keeps OpenCV's copy of the network after oneDNN took it over (one more copy of the
  // weights), which CalibrateInt8 needs to build its trial int8 networks.
  bool keep_opencv_network = false;
  void Check() const;  // Throws UsageError.
};

// Preprocesses crops into a crops.size() x 3 x height x width CV_32F blob as the description
// says (resize policy, bilinear interpolation, channel order, mean, scale). Crops are 8-bit
// grayscale, BGR or BGRA (alpha dropped). Throws InputError naming the crop's index for an empty
// crop or another pixel type.
cv::Mat PreprocessCrops(const std::vector<cv::Mat>& crops, const Preprocessing& preprocessing,
                        int input_width, int input_height);

// Canonical text of what turns a crop into a feature vector besides the weights, e.g.
// "input=227x227 resize=stretch interpolation=linear channel_order=bgr mean=104,117,123 scale=1
//  blob=relu7 pooling=none". Equal text means equal preprocessing.
std::string CanonicalPreprocessing(const Preprocessing& preprocessing, int input_width,
                                   int input_height, const std::string& blob,
                                   FeaturePooling pooling);

// Applies `pooling` to a network output (N x C x H x W, or N x D) and returns N rows:
// none flattens each sample in C,H,W order, spatial_mean / spatial_max reduce H and W.
cv::Mat PoolBlob(const cv::Mat& blob, FeaturePooling pooling);

class DnnFeatureExtractor : public FeatureExtractor {
 public:
  // Loads the network from the resolved files' content (the bytes that were hashed), plans it on
  // the chosen engine, then runs one forward pass on a gray crop to check each requested layer:
  // its blob must exist in the network and give the described dimension after pooling. Throws
  // UsageError for an unknown layer name, InputError naming the model file and what is wrong
  // (unreadable or truncated file, blob missing from the network, dimension not as described,
  // engine "onednn" asked for a network it cannot run).
  DnnFeatureExtractor(ResolvedModel model, DnnExtractorOptions options);
  ~DnnFeatureExtractor() override;
  DnnFeatureExtractor(const DnnFeatureExtractor&) = delete;
  DnnFeatureExtractor& operator=(const DnnFeatureExtractor&) = delete;

  // Identity of the first requested layer.
  const FeatureIdentity& identity() const override { return identities_.front(); }
  // Identities of all requested layers, in the order asked for.
  const std::vector<FeatureIdentity>& layer_identities() const { return identities_; }
  // The layers read, as in the description.
  const std::vector<LayerDescription>& layers() const { return layers_; }
  // "opencv", "onednn" or "onednn-int8": the engine that runs the network.
  std::string engine() const override;
  // Why the OpenCV engine runs a network that "auto" would have given to oneDNN (the first
  // layer oneDNN cannot run, or a blob where it did not match OpenCV); "" otherwise.
  std::string engine_note() const override { return engine_note_; }

  // Features of the first requested layer.
  cv::Mat Extract(const std::vector<cv::Mat>& crops) override;
  // Features of every requested layer from the same forward passes: one crops.size() x
  // dimension CV_32F matrix per layer.
  std::vector<cv::Mat> ExtractLayers(const std::vector<cv::Mat>& crops);

  // Measures the int8 input ranges of the network on `crops` (in batches, FP32), then each
  // quantizable step's error alone on kInt8TrialCrops of them, and keeps in FP32 the steps
  // beyond kInt8FeatureErrorBudget. Throws InputError when oneDNN does not run this
  // extractor's network in FP32. Calling it on an extractor made without keep_opencv_network,
  // or with no crops, is a programming error (InternalError).
  Int8Calibration CalibrateInt8(const std::vector<cv::Mat>& crops);
  const Int8Calibration* int8_calibration() const override {
    return options_.int8 ? &*options_.int8 : nullptr;
  }

  // Shape of each requested blob at batch 1 before pooling, e.g. {1, 512, 14, 14}.
  const std::vector<std::vector<int>>& blob_shapes() const { return blob_shapes_; }
  // The model as resolved (file contents released after loading).
  const ResolvedModel& model() const { return model_; }
  double load_seconds() const { return load_seconds_; }         // Reading the net from memory.
  double check_seconds() const { return check_seconds_; }       // The checking forward pass.
  int threads() const { return threads_; }                      // Effective thread count.

 private:
  struct Network;  // Holds the cv::dnn::Net, so this header does not pull in opencv2/dnn.hpp.

  void ChooseEngine(const std::string& files_text, const std::filesystem::path& structure);
  // Replaces the checked FP32 oneDNN network by the int8 one.
  void UseInt8(const std::string& files_text, const std::filesystem::path& structure);
  // The pooled features of every requested layer for one preprocessed blob.
  std::vector<cv::Mat> PooledFeatures(const std::vector<cv::Mat>& outputs) const;
  // Measures each step's error alone and fills calibration->fp32_steps, step_errors and
  // feature_error (see kInt8FeatureErrorBudget).
  void ChooseFp32Steps(const std::vector<cv::Mat>& crops, Int8Calibration* calibration);
  // The mean relative error of the pooled features of `blob` with `calibration`'s int8 network
  // against `reference` (the FP32 ones).
  double Int8FeatureError(const cv::Mat& blob, const std::vector<cv::Mat>& reference,
                          const Int8Calibration& calibration);
  // "" when oneDNN matches OpenCV on a test crop to kEngineAgreement, else what differs.
  std::string EngineDisagreement();
  std::vector<cv::Mat> Forward(const cv::Mat& blob);

  ResolvedModel model_;
  DnnExtractorOptions options_;
  int threads_ = 1;
  std::unique_ptr<Network> net_;
  std::unique_ptr<OneDnnNetwork> onednn_;  // Set when oneDNN runs the network.
  std::string engine_note_;
  std::vector<LayerDescription> layers_;
  std::vector<std::string> opencv_layers_;  // The OpenCV layer name of each requested blob.
  std::vector<FeatureIdentity> identities_;
  std::vector<std::vector<int>> blob_shapes_;
  double load_seconds_ = 0;
  double check_seconds_ = 0;
};

}  // namespace woc
