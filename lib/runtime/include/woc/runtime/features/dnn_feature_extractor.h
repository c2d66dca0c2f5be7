// CNN features: any network a model description names (Caffe, ONNX, TensorFlow, Darknet), read
// by OpenCV's importers and run by OpenCV dnn or by oneDNN (onednn_network.h), batched, with the
// description's preprocessing. One extractor makes one or several features (layers or recipes,
// model_description.h) from the same forward passes: the network runs once per batch up to the
// union of the blobs they read, and each feature pools its parts (feature_pooling.h).
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "woc/runtime/features/feature_extractor.h"
#include "woc/runtime/features/feature_pooling.h"
#include "woc/runtime/features/model_description.h"
#include "woc/runtime/features/onednn_network.h"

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
  // Names of layers or recipes of the description (ModelDescription::Recipe), all made from
  // the same forward passes; empty = its default_layer.
  std::vector<std::string> layers;
  // Crops per forward pass (>= 1). When a requested recipe has flip_average, each pass also
  // runs the mirror images of its crops: twice the images.
  int batch_size = 8;
  // Threads of a forward pass on oneDNN; 0 = all cores. The count is this extractor's own: it
  // is set for the calling thread only (OpenMP's per-thread setting), so extractors on
  // different threads may differ. The OpenCV engine has no per-instance count: its passes run
  // on OpenCV's process-wide pool as the process's owner set it (SetLibraryThreadCount in
  // woc/runtime/base/threading.h, the command line's --threads), which no extractor changes
  // (OpenCV also runs one parallel loop at a time: a pass that starts while another thread's
  // loop runs, runs serially).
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

// Canonical text of what turns a crop into a plain layer's feature vector besides the weights,
// e.g. "input=227x227 resize=stretch interpolation=linear channel_order=bgr mean=104,117,123
// scale=1 blob=relu7 pooling=none" (the pooling as LayerPoolingText spells it, so the text is
// what it was before recipes existed). Equal text means equal preprocessing.
std::string CanonicalPreprocessing(const Preprocessing& preprocessing, int input_width,
                                   int input_height, const std::string& blob,
                                   const FeaturePooling& pooling);

// "recipe=leaky18-meanmax parts=leaky_18:mean+max:l2|avgpool_20:none flip_average=0": a recipe
// exactly, each part as <blob>:<pooling>[:l2] with the blob `variant` reads for its layer.
std::string CanonicalRecipe(const FeatureRecipe& recipe, const ModelVariant& variant);

// The identity's preprocessing text of `recipe` read from `variant` (its input size): for a
// plain layer (recipe.is_layer) the text above; for a recipe the same text up to "scale=...",
// then " " and CanonicalRecipe, e.g. "input=224x224 ... scale=0.00392156863 recipe=leaky18-meanmax
// parts=leaky_18:mean+max:l2|avgpool_20:none flip_average=0".
std::string CanonicalPreprocessing(const Preprocessing& preprocessing, const ModelVariant& variant,
                                   const FeatureRecipe& recipe);

// Threads: as FeatureExtractor, one per thread; extractors made from the same ResolvedModel run
// at once on different threads, each with its own network, thread count (options.threads) and
// oneDNN scratchpad. No pass changes process-wide settings (OpenCV's thread count among them).
class DnnFeatureExtractor : public FeatureExtractor {
 public:
  // Loads the network from the resolved files' content (the bytes that were hashed), plans it on
  // the chosen engine, then runs one forward pass on a gray crop to check each requested layer
  // or recipe: each blob it reads must exist in the network, each pooling must fit its blob
  // (a pyramid level no larger than the blob), and the pooled parts must give the described
  // dimension. Throws UsageError for an unknown name, InputError naming the model file, the
  // layer or recipe and what is wrong (unreadable or truncated file, blob missing from the
  // network, pooling that does not fit, dimension not as described with expected and found,
  // engine "onednn" asked for a network it cannot run).
  DnnFeatureExtractor(ResolvedModel model, DnnExtractorOptions options);
  ~DnnFeatureExtractor() override;
  DnnFeatureExtractor(const DnnFeatureExtractor&) = delete;
  DnnFeatureExtractor& operator=(const DnnFeatureExtractor&) = delete;

  // Identity of the first requested layer or recipe.
  const FeatureIdentity& identity() const override { return identities_.front(); }
  // Identities of all requested layers and recipes, in the order asked for. A plain layer's
  // layer is its blob; a recipe's is the recipe's name (see CanonicalPreprocessing).
  const std::vector<FeatureIdentity>& layer_identities() const { return identities_; }
  // What is made, in the order asked for (a plain layer as a one-part recipe, is_layer).
  const std::vector<FeatureRecipe>& recipes() const { return recipes_; }
  // "opencv", "onednn" or "onednn-int8": the engine that runs the network.
  std::string engine() const override;
  // Why the OpenCV engine runs a network that "auto" would have given to oneDNN (the first
  // layer oneDNN cannot run, or a blob where it did not match OpenCV); "" otherwise.
  std::string engine_note() const override { return engine_note_; }

  // Features of the first requested layer or recipe.
  cv::Mat Extract(const std::vector<cv::Mat>& crops) override;
  // Features of every requested layer and recipe from the same forward passes: one
  // crops.size() x dimension CV_32F matrix per name, in the order asked for.
  std::vector<cv::Mat> ExtractLayers(const std::vector<cv::Mat>& crops);

  // Measures the int8 input ranges of the network on `crops` (in batches, FP32, with their
  // mirror images when a recipe flips), then each quantizable step's error on the features of
  // the requested layers and recipes for kInt8TrialCrops of them, and keeps in FP32 the steps
  // beyond kInt8FeatureErrorBudget. Throws InputError when oneDNN does not run this
  // extractor's network in FP32. Calling it on an extractor made without keep_opencv_network,
  // or with no crops, is a programming error (InternalError).
  Int8Calibration CalibrateInt8(const std::vector<cv::Mat>& crops);
  const Int8Calibration* int8_calibration() const override {
    return options_.int8 ? &*options_.int8 : nullptr;
  }

  // The blobs each forward pass reads (the union over the requested layers and recipes, each
  // once, in the order first needed), as the loaded variant names them.
  const std::vector<std::string>& blob_names() const { return blobs_; }
  // Shape of each of blob_names() at batch 1 before pooling, e.g. {1, 512, 14, 14}.
  const std::vector<std::vector<int>>& blob_shapes() const { return blob_shapes_; }
  // Forward passes run so far on crops (the checks at load not counted): one per batch.
  int64_t forward_passes() const { return forward_passes_; }
  // The model as resolved (file contents released after loading).
  const ResolvedModel& model() const { return model_; }
  double load_seconds() const { return load_seconds_; }         // Reading the net from memory.
  double check_seconds() const { return check_seconds_; }       // The checking forward pass.
  int threads() const { return threads_; }  // Effective count of `threads` (oneDNN passes).

 private:
  struct Network;  // Holds the cv::dnn::Net, so this header does not pull in opencv2/dnn.hpp.

  void ChooseEngine(const std::string& files_text, const std::filesystem::path& structure);
  // Replaces the checked FP32 oneDNN network by the int8 one.
  void UseInt8(const std::string& files_text, const std::filesystem::path& structure);
  // Finds each requested blob in the network (sets opencv_layers_).
  void FindBlobs(const std::string& description_file, const std::filesystem::path& structure);
  // Checks each recipe's poolings and dimension against the blob shapes of the load-time pass
  // and makes its identity.
  void CheckRecipes(const std::string& description_file, const std::filesystem::path& structure);
  // The features of every requested recipe from the outputs of one pass over `crops` crops
  // (followed by their mirror images when mirrors_).
  std::vector<cv::Mat> PooledFeatures(const std::vector<cv::Mat>& outputs, int crops) const;
  // Crops [begin, end) as the network's input, with their mirror images after them when
  // mirrors_.
  cv::Mat PassInput(const std::vector<cv::Mat>& crops, size_t begin, size_t end) const;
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
  std::vector<FeatureRecipe> recipes_;
  std::vector<std::vector<size_t>> part_blobs_;  // Per recipe and part: its index in blobs_.
  bool mirrors_ = false;                         // A recipe averages over mirror images.
  std::vector<std::string> blobs_;               // Described blob names, each once.
  std::vector<std::string> opencv_layers_;       // The OpenCV layer of each of blobs_.
  std::vector<FeatureIdentity> identities_;
  std::vector<std::vector<int>> blob_shapes_;
  int64_t forward_passes_ = 0;
  double load_seconds_ = 0;
  double check_seconds_ = 0;
};

}  // namespace woc
