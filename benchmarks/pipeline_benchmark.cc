// Milliseconds per 640x480 frame for each stage of the truck's pipeline, in the layout of the
// paper's Table 4: segmentation (depth to ROIs), feature extraction (all ROIs of the frame, and
// per ROI), classification (linear SVMs + size prior) and total, beside the paper's figures.
//
//   build/benchmarks/pipeline_benchmark --benchmark_min_time=1
//   (add --benchmark_filter=hog for one case, --benchmark_repetitions=3 for medians)
//
// Every case runs the real runtime path: woc::Pipeline::Process of the pipeline a truck makes,
// MakeBundlePipeline over a BundleObstacleClassifier loaded from a model bundle folder (with the
// case's engine set explicitly), the extractor on all threads, one frame at a time as on the
// truck. The frames
// are 8 frames of the synthetic warehouse (woc synth: racks, walls, 1-6 pallets, people and
// forklifts per frame, Kinect-like noise and dropouts), rendered once into a temporary folder
// before timing; each iteration processes all 8 frames, so Google Benchmark's Time column is per
// 8 frames while its counters are ms (and obstacles, ROIs) per frame, printed with SI prefixes
// (3.6m = 0.0036 ms). Cases:
//   segmentation-only      no classifier: the baseline measured in the same run
//   hog                    HOG features (3780-d)
//   caffenet/<engine>      the paper's network: models/bvlc_reference_caffenet_deploy.prototxt
//                          with random weights (~61 M parameters), read to fc7 (4096-d)
//   tiny-darknet/<engine>  ../shared/realdata/models/tiny-darknet (its default recipe,
//                          leaky18-meanmax, 1024-d), when present
//   <network>/onednn/<recipe>  the cost of "flip_average" (each crop and its mirror image):
//                          caffenet fc7-flip beside caffenet/onednn (fc7), tiny-darknet
//                          leaky18-mean-flip beside leaky18-mean
//   drive/<network>/untracked, drive/<network>/tracked   (caffenet, tiny-darknet when present)
//                          a 30-frame drive (woc synth --motion at 10 Hz, poses included) with
//                          the network on oneDNN, without and with tracking (default
//                          TrackerOptions; the bundles have no sigmoids, so MakeBundlePipeline
//                          fuses their scores as decision values),
//                          fresh tracks each iteration; counters: mean and 95th-percentile ms
//                          per frame, CNN crops per frame, tracker ms per frame
//   tracker/20-tracks      the Tracker alone: 20 boxes walking at 1.2 m/s for 100 frames
//                          (Update, SelectForClassification, AddClassification, tracks())
// where <engine> is opencv (OpenCV dnn), onednn (oneDNN, FP32) or onednn-int8 (oneDNN with int8
// convolutions and inner products); a case whose extractor reports another engine than asked is
// skipped with an error. Each network's bundle has random standardised one-vs-one SVMs for
// forklift / pallet / human (3 binary problems) and the paper's size table; random weights cost
// what trained ones do. The two FP32 engines of a network share one bundle; onednn-int8 has its
// own, whose features are calibrated on bench::Int8CalibrationCrops (which steps stay FP32
// depends on them) and whose manifest carries that calibration, so Load builds the int8 network.
//
// After Google Benchmark's table the program prints one block per network. HOG and the
// segmentation-only baseline: stage | woc ms/frame | paper ms | ratio woc/paper. A CNN: the
// same stages for each engine side by side, stage | opencv ms | onednn ms | onednn-int8 ms |
// onednn/opencv | onednn-int8/opencv | paper ms, the ratios (against the first column, OpenCV,
// measured in the same run; < 1 = faster than OpenCV) for feature extraction, per ROI, the total
// and the wall time. Each block ends with the ROIs classified per frame and the total relative
// to the segmentation-only baseline. A tracking block follows: per network the untracked and
// tracked mean and p95 ms, crops and tracker ms per frame, and tracked / untracked ratios (the
// issue's goal: at most 1/3 of the mean time with CaffeNet-sized features), then the tracker's
// own ms per frame with 20 tracks (goal: under 0.1 ms). Times depend on the machine: the paper
// measured on a dual-core laptop, so compare ratios, not milliseconds. Nothing passes or fails
// on time.
#include <algorithm>
#include <benchmark/benchmark.h>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <stdexcept>
#include <string>
#include <unistd.h>
#include <utility>
#include <vector>

#include "benchmark_support.h"
#include "tiny_networks.h"

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/file_reading.h"
#include "woc/runtime/base/sha256.h"
#include "woc/runtime/base/threading.h"
#include "woc/runtime/classification/bundle_obstacle_classifier.h"
#include "woc/runtime/classification/bundle_pipeline.h"
#include "woc/runtime/features/dnn_feature_extractor.h"
#include "woc/runtime/features/feature_extractor_factory.h"
#include "woc/runtime/features/hog_feature_extractor.h"
#include "woc/runtime/features/model_description.h"
#include "woc/runtime/perception/pipeline.h"
#include "woc/runtime/perception/tracker.h"
#include "woc/toolkit/detection/recording.h"
#include "woc/toolkit/detection/synthetic_warehouse.h"
#include "woc/toolkit/experiments/reproduction.h"
#include "woc/toolkit/support/atomic_file.h"
#include "woc/toolkit/training/bundle_export.h"

namespace woc {
namespace {

namespace fs = std::filesystem;
using bench::SourceDir;
using bench::TinyDarknetFiles;

constexpr int kFrames = 8;
constexpr uint64_t kWarehouseSeed = 4;

// The paper's Table 4, ms per frame (the toolkit's copy, so there is one).
double PaperMs(const std::string& stage) {
  for (const auto& [name, ms] : PaperFigures::StageMilliseconds()) {
    if (name == stage) return ms;
  }
  throw std::logic_error("no paper figure for stage " + stage);
}

// The run's scratch folder (warehouse, model files, bundles), removed at exit.
class ScratchDir {
 public:
  ScratchDir()
      : path_(fs::temp_directory_path() /
              ("woc_pipeline_benchmark_" + std::to_string(static_cast<long>(getpid())))) {
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~ScratchDir() {
    std::error_code ignored;
    fs::remove_all(path_, ignored);
  }
  const fs::path& path() const { return path_; }

 private:
  fs::path path_;
};

const fs::path& Scratch() {
  static const ScratchDir dir;
  return dir.path();
}

struct Frames {
  Calibration calibration;
  std::vector<cv::Mat> rgb;
  std::vector<cv::Mat> depth;
};

// The warehouse frames, rendered once (woc synth) and read back through Recording.
const Frames& GetFrames() {
  static const Frames frames = [] {
    SynthOptions options;
    options.frames = kFrames;
    options.seed = kWarehouseSeed;
    options.empty_frames = 0;
    options.crops = false;
    WriteSyntheticWarehouse(Scratch() / "warehouse", options);
    const Recording recording = Recording::Open(Scratch() / "warehouse" / "recording");
    Frames result;
    result.calibration = recording.calibration();
    for (size_t i = 0; i < recording.size(); ++i) {
      result.rgb.push_back(recording.ReadRgb(i));
      result.depth.push_back(recording.ReadDepth(i));
    }
    return result;
  }();
  return frames;
}

// A model folder for CaffeNet with random weights: the shipped prototxt, the random caffemodel
// and models/caffenet.json with the caffemodel's real SHA-256 and size (the published SHA-1
// belongs to BVLC's weights), so the factory finds and verifies it like any model.
fs::path WriteCaffeNetModelDir() {
  const fs::path dir = Scratch() / "models";
  fs::create_directories(dir);
  const fs::path shipped = SourceDir() / "models";
  nlohmann::json description = nlohmann::json::parse(ReadFile(shipped / "caffenet.json"));
  const std::string weights = testing::RandomCaffeNetWeights();
  for (nlohmann::json& file : description["files"]) {
    const std::string name = file["file"].get<std::string>();
    if (file["role"] == "weights") {
      file["sha256"] = Sha256Hex(weights);
      file["size"] = weights.size();
      file.erase("sha1");
      file.erase("url");
      WriteFileAtomically(dir / name, weights);
    } else {
      WriteFileAtomically(dir / name, ReadFile(shipped / name));
    }
  }
  WriteFileAtomically(dir / "caffenet.json", description.dump(2));
  return dir;
}

// Random one-vs-one SVMs for forklift / pallet / human on `feature`, standardised as `woc
// train` does by default, with the paper's size table.
ModelBundle RandomBundle(const FeatureIdentity& feature) {
  const int dimension = feature.dimension;
  cv::RNG rng(11);
  std::vector<float> mean(static_cast<size_t>(dimension));
  std::vector<float> stddev(static_cast<size_t>(dimension));
  for (int j = 0; j < dimension; ++j) {
    mean[static_cast<size_t>(j)] = static_cast<float>(rng.uniform(0.0, 0.1));
    stddev[static_cast<size_t>(j)] = static_cast<float>(rng.uniform(0.05, 0.2));
  }
  const int problems = 3;  // K(K-1)/2 for three classes.
  LinearClassifier::WeightMatrix weights(problems, dimension);
  for (int i = 0; i < problems; ++i) {
    for (int j = 0; j < dimension; ++j) {
      weights(i, j) = static_cast<float>(rng.uniform(-1.0, 1.0));
    }
  }
  ModelBundle bundle;
  bundle.classifier = LinearClassifier({"forklift", "pallet", "human"},
                                       ClassifierScheme::kOneVsOne,
                                       FeatureNormalizer::Standardize(mean, stddev),
                                       weights,
                                       Eigen::VectorXd::Zero(problems));
  bundle.feature = feature;
  return bundle;
}

struct Case {
  std::string model;   // "segmentation-only", "hog", "caffenet" or "tiny-darknet".
  std::string engine;  // "opencv", "onednn" or "onednn-int8" for a CNN; "" otherwise.
  std::string description;
  std::string recipe;  // Layer or recipe of the network; "" = the description's default.
  // Google Benchmark's name: "caffenet/onednn", "hog", "tiny-darknet/onednn/leaky18-mean".
  std::string Name() const {
    const std::string base = engine.empty() ? model : model + "/" + engine;
    return recipe.empty() ? base : base + "/" + recipe;
  }
  bool Int8() const { return engine == "onednn-int8"; }
};

// In the order of the summary's columns: the ratios are against the first.
constexpr const char* kEngines[] = {"opencv", "onednn", "onednn-int8"};

std::vector<Case> Cases() {
  std::vector<Case> cases = {
      {"segmentation-only", "", "no classifier: the baseline", ""},
      {"hog", "", "HOG, 3780-d", ""},
  };
  std::vector<std::pair<std::string, std::string>> networks = {
      {"caffenet", "CaffeNet to fc7, random weights, 4096-d"}};
  if (fs::is_directory(TinyDarknetFiles())) {
    networks.push_back({"tiny-darknet", "Tiny Darknet, leaky18-meanmax, 1024-d"});
  }
  for (const auto& [model, description] : networks) {
    for (const char* engine : kEngines) cases.push_back({model, engine, description, ""});
  }
  return cases;
}

// Pairs of recipes of one network on oneDNN, plain then flip-averaged: what "flip_average" costs.
std::vector<std::pair<Case, Case>> FlipCases() {
  std::vector<std::pair<Case, Case>> pairs = {
      {{"caffenet", "onednn", "CaffeNet fc7", ""},
       {"caffenet", "onednn", "CaffeNet fc7 over crop and mirror", "fc7-flip"}}};
  if (fs::is_directory(TinyDarknetFiles())) {
    pairs.push_back({{"tiny-darknet", "onednn", "leaky_18 mean", "leaky18-mean"},
                     {"tiny-darknet", "onednn", "leaky_18 mean over crop and mirror",
                      "leaky18-mean-flip"}});
  }
  return pairs;
}

// The model search path of a network's features.
std::vector<fs::path> ModelSearchPath(const std::string& model) {
  if (model == "caffenet") {
    static const fs::path dir = WriteCaffeNetModelDir();
    return {dir};
  }
  if (model == "tiny-darknet") return {SourceDir() / "models", TinyDarknetFiles()};
  return {};
}

struct BundleFeatures {
  FeatureIdentity identity;
  std::optional<Int8Calibration> int8;  // Set for the int8 case.
};

// The features a case's bundle is trained on, as the factory's extractor reports them. The FP32
// identity does not depend on the engine; the int8 one names its calibration, measured here on
// the FP32 oneDNN network. Throws as CreateFeatureExtractor and CalibrateInt8 do.
BundleFeatures FeaturesOf(const Case& c) {
  if (c.model == "hog") return {HogFeatureExtractor().identity(), std::nullopt};
  FeatureExtractorOptions options;
  options.model = c.model;
  options.layer = c.recipe;
  options.model_search_path = ModelSearchPath(c.model);
  if (!c.Int8()) return {CreateFeatureExtractor(options)->identity(), std::nullopt};
  options.engine = InferenceEngine::kOneDnn;
  options.keep_opencv_network = true;
  const std::unique_ptr<FeatureExtractor> fp32 = CreateFeatureExtractor(options);
  options.keep_opencv_network = false;
  options.int8 =
      dynamic_cast<DnnFeatureExtractor&>(*fp32).CalibrateInt8(bench::Int8CalibrationCrops(c.model));
  return {CreateFeatureExtractor(options)->identity(), options.int8};
}

// The case's bundle folder, written once with WriteModelBundle: the FP32 engines of a network
// share theirs, the int8 case has its own (other features, and the calibration to rebuild them).
fs::path BundleFor(const Case& c) {
  static std::map<std::string, fs::path> bundles;
  const std::string name =
      (c.Int8() ? c.model + "-int8" : c.model) + (c.recipe.empty() ? "" : "-" + c.recipe);
  const auto it = bundles.find(name);
  if (it != bundles.end()) return it->second;
  const BundleFeatures features = FeaturesOf(c);
  ModelBundle bundle = RandomBundle(features.identity);
  bundle.feature_int8 = features.int8;
  const fs::path folder = Scratch() / "bundles" / name;
  WriteModelBundle(bundle, folder);
  bundles[name] = folder;
  return folder;
}

// The case's classifier from its bundle, on the case's engine (oneDNN for int8: the bundle's
// calibration makes it int8). Throws InputError when the extractor runs another engine than
// asked.
std::shared_ptr<BundleObstacleClassifier> LoadClassifier(const Case& c) {
  std::optional<InferenceEngine> engine;
  if (!c.engine.empty()) {
    engine = c.Int8() ? InferenceEngine::kOneDnn : ParseInferenceEngine(c.engine);
  }
  BundleClassifierOptions options;
  options.model_search_path = ModelSearchPath(c.model);
  options.engine = engine;
  std::shared_ptr<BundleObstacleClassifier> classifier =
      BundleObstacleClassifier::Load(BundleFor(c), options);
  if (classifier->engine() != c.engine) {
    throw InputError("asked for engine " + (c.engine.empty() ? "(none)" : c.engine) +
                     ", the extractor runs " + classifier->engine());
  }
  return classifier;
}

// The case's pipeline, built once, warmed up on every frame.
Pipeline& PipelineFor(const Case& c) {
  static std::map<std::string, std::unique_ptr<Pipeline>> pipelines;
  std::unique_ptr<Pipeline>& pipeline = pipelines[c.Name()];
  if (pipeline != nullptr) return *pipeline;
  const Frames& frames = GetFrames();
  auto built = c.model == "segmentation-only" ? std::make_unique<Pipeline>(frames.calibration)
                                              : std::make_unique<Pipeline>(MakeBundlePipeline(
                                                    LoadClassifier(c), frames.calibration, {}));
  for (int i = 0; i < kFrames; ++i) built->Process(frames.rgb[i], frames.depth[i]);
  pipeline = std::move(built);
  return *pipeline;
}

// One iteration: the 8 frames, one at a time. Counters are averages per frame.
void RunCase(benchmark::State& state, const Case& c) {
  Pipeline* pipeline = nullptr;
  try {
    pipeline = &PipelineFor(c);
  } catch (const std::exception& error) {
    state.SkipWithError(error.what());
    return;
  }
  const Frames& frames = GetFrames();
  FrameTimings sum;
  double obstacles = 0, classified = 0;
  for (auto _ : state) {
    for (int i = 0; i < kFrames; ++i) {
      const FrameResult result = pipeline->Process(frames.rgb[i], frames.depth[i]);
      sum.segmentation_ms += result.timings.segmentation_ms;
      sum.roi_ms += result.timings.roi_ms;
      sum.feature_ms += result.timings.feature_ms;
      sum.decision_ms += result.timings.decision_ms;
      sum.total_ms += result.timings.total_ms;
      obstacles += static_cast<double>(result.obstacles.size());
      for (const Obstacle& obstacle : result.obstacles) {
        if (!obstacle.class_name.empty()) ++classified;
      }
    }
  }
  const auto per_frame = [](double value) {
    return benchmark::Counter(value / kFrames, benchmark::Counter::kAvgIterations);
  };
  state.counters["seg_ms"] = per_frame(sum.segmentation_ms);
  state.counters["roi_ms"] = per_frame(sum.roi_ms);
  state.counters["feat_ms"] = per_frame(sum.feature_ms);
  state.counters["dec_ms"] = per_frame(sum.decision_ms);
  state.counters["total_ms"] = per_frame(sum.total_ms);
  state.counters["obstacles"] = per_frame(obstacles);
  state.counters["rois"] = per_frame(classified);
  state.SetItemsProcessed(static_cast<int64_t>(state.iterations()) * kFrames);
}

// A case's figures per frame, from the counters of one of its runs.
struct Figures {
  double segmentation_ms;  // Segmentation and ROIs (projection, size filter).
  double feature_ms;
  double decision_ms;
  double total_ms;
  double rois;  // Classified per frame.
  double obstacles;
  double wall_ms;  // Google Benchmark's real time per frame.
};

Figures FiguresOf(const bench::RunRecorder::Run& run) {
  const auto value = [&run](const char* counter) {
    return bench::CounterValue(run, counter).value_or(0.0);
  };
  return {value("seg_ms") + value("roi_ms"),
          value("feat_ms"),
          value("dec_ms"),
          value("total_ms"),
          value("rois"),
          value("obstacles"),
          bench::RealSeconds(run) * 1000.0 / kFrames};
}

// With --benchmark_repetitions the run with the median total; nullopt when the case did not run.
std::optional<Figures> MedianFigures(const bench::RunRecorder& runs, const std::string& name) {
  const bench::RunRecorder::Run* run = runs.MedianRun(name, [](const bench::RunRecorder::Run& r) {
    return bench::CounterValue(r, "total_ms").value_or(0.0);
  });
  return run != nullptr ? std::optional<Figures>(FiguresOf(*run)) : std::nullopt;
}

struct Column {
  Case c;
  Figures figures;
  size_t runs;
};

void PrintRow(const char* stage, double woc_ms, double paper_ms) {
  std::printf("  %-36s %14.2f %10.2f %10.3f\n", stage, woc_ms, paper_ms, woc_ms / paper_ms);
}

// One case: stage | woc ms/frame | paper ms | woc/paper.
void PrintBlock(const Column& column, const std::optional<Figures>& baseline) {
  const Figures& f = column.figures;
  std::printf("\n%s (%s): %zu run(s), %.2f obstacles/frame, %.2f ROIs classified/frame\n",
              column.c.Name().c_str(),
              column.c.description.c_str(),
              column.runs,
              f.obstacles,
              f.rois);
  std::printf("  %-36s %14s %10s %10s\n", "stage", "woc ms/frame", "paper ms", "woc/paper");
  PrintRow("segmentation (depth to ROIs)", f.segmentation_ms, PaperMs("segmentation"));
  PrintRow("feature extraction (all ROIs)", f.feature_ms, PaperMs("features"));
  if (f.rois > 0) {
    std::printf("  %-36s %14.2f %10s %10s\n", "  per ROI", f.feature_ms / f.rois, "-", "-");
  }
  PrintRow("classification (SVMs + size prior)", f.decision_ms, PaperMs("classification"));
  PrintRow("total", f.total_ms, PaperMs("total"));
  std::printf("  %-36s %14.2f\n", "(wall time per frame)", f.wall_ms);
  if (baseline && baseline->total_ms > 0) {
    std::printf("  total / segmentation-only baseline (%.2f ms): %.2fx\n",
                baseline->total_ms,
                f.total_ms / baseline->total_ms);
  }
}

// A number's column is at least 10 wide, or as wide as its title.
int Width(const std::string& title) { return std::max(10, static_cast<int>(title.size())); }
std::string MsTitle(const Column& column) { return column.c.engine + " ms"; }
std::string RatioTitle(const Column& column, const Column& first) {
  return column.c.engine + "/" + first.c.engine;
}

// "<model> (<description>): 3 + 3 + 3 run(s), ..." and the column titles.
void PrintEnginesHeading(const std::vector<Column>& columns) {
  const Column& first = columns.front();
  std::string runs;
  for (const Column& c : columns) runs += (runs.empty() ? "" : " + ") + std::to_string(c.runs);
  std::printf("\n%s (%s): %s run(s), %.2f obstacles/frame\n",
              first.c.model.c_str(),
              first.c.description.c_str(),
              runs.c_str(),
              first.figures.obstacles);
  std::printf("  %-36s", "stage");
  for (const Column& c : columns) std::printf(" %*s", Width(MsTitle(c)), MsTitle(c).c_str());
  for (size_t i = 1; i < columns.size(); ++i) {
    const std::string title = RatioTitle(columns[i], first);
    std::printf(" %*s", Width(title), title.c_str());
  }
  std::printf(" %10s\n", "paper ms");
}

// One row of PrintEngines: `value` of each column, then its ratio to the first column's when
// `with_ratio` (else "-"), then `paper` ms when > 0 (else "-").
template <typename Value>
void PrintEngineRow(const std::vector<Column>& columns,
                    const char* stage,
                    Value value,
                    bool with_ratio,
                    double paper) {
  const Column& first = columns.front();
  std::printf("  %-36s", stage);
  for (const Column& c : columns) std::printf(" %*.2f", Width(MsTitle(c)), value(c.figures));
  const double first_value = value(first.figures);
  for (size_t i = 1; i < columns.size(); ++i) {
    const int width = Width(RatioTitle(columns[i], first));
    if (with_ratio && first_value > 0) {
      std::printf(" %*.3f", width, value(columns[i].figures) / first_value);
    } else {
      std::printf(" %*s", width, "-");
    }
  }
  if (paper > 0) {
    std::printf(" %10.2f\n", paper);
  } else {
    std::printf(" %10s\n", "-");
  }
}

// One network on several engines: stage | <engine> ms per column | <engine>/<first> per
// further column | paper ms. The ratios are against the first column (OpenCV) and shown for
// the CNN stage and the whole frame only: the other stages do not depend on the engine.
void PrintEngines(const std::vector<Column>& columns, const std::optional<Figures>& baseline) {
  PrintEnginesHeading(columns);
  const auto row = [&columns](const char* stage, auto value, bool with_ratio, double paper) {
    PrintEngineRow(columns, stage, value, with_ratio, paper);
  };
  row("segmentation (depth to ROIs)",
      [](const Figures& f) { return f.segmentation_ms; },
      false,
      PaperMs("segmentation"));
  row("feature extraction (all ROIs)",
      [](const Figures& f) { return f.feature_ms; },
      true,
      PaperMs("features"));
  const bool all_have_rois = std::all_of(
      columns.begin(), columns.end(), [](const Column& c) { return c.figures.rois > 0; });
  if (all_have_rois) {
    row("  per ROI", [](const Figures& f) { return f.feature_ms / f.rois; }, true, 0);
  }
  row("classification (SVMs + size prior)",
      [](const Figures& f) { return f.decision_ms; },
      false,
      PaperMs("classification"));
  row("total", [](const Figures& f) { return f.total_ms; }, true, PaperMs("total"));
  row("(wall time per frame)", [](const Figures& f) { return f.wall_ms; }, true, 0);
  row("ROIs classified per frame", [](const Figures& f) { return f.rois; }, false, 0);
  if (baseline && baseline->total_ms > 0) {
    std::printf("  total / segmentation-only baseline (%.2f ms):", baseline->total_ms);
    for (const Column& c : columns) {
      std::printf("%s %.2fx %s",
                  &c == &columns.front() ? "" : ",",
                  c.figures.total_ms / baseline->total_ms,
                  c.c.engine.c_str());
    }
    std::printf("\n");
  }
}

// One block per model, in the order of Cases(): the cases of a model that ran, side by side.
void PrintSummary(const bench::RunRecorder& runs) {
  std::printf(
      "\nTable 4 layout: ms per 640x480 frame (mean over %d synthetic warehouse frames), "
      "one frame at a time, extractor on all %d hardware threads; %s.\n"
      "Times depend on the machine; the paper's are from a dual-core laptop.\n",
      kFrames,
      HardwareThreadCount(),
      bench::EngineVersions().c_str());
  const std::optional<Figures> baseline = MedianFigures(runs, "segmentation-only");
  const std::vector<Case> cases = Cases();
  for (size_t i = 0; i < cases.size(); ++i) {
    if (i > 0 && cases[i - 1].model == cases[i].model) continue;  // Printed with the first.
    std::vector<Column> columns;
    for (const Case& c : cases) {
      if (c.model != cases[i].model) continue;
      const std::optional<Figures> f = MedianFigures(runs, c.Name());
      if (f) columns.push_back({c, *f, runs.Runs(c.Name()).size()});
    }
    if (columns.size() == 1) PrintBlock(columns.front(), baseline);
    if (columns.size() > 1) PrintEngines(columns, baseline);
  }
  if (!fs::is_directory(TinyDarknetFiles())) {
    std::printf("\ntiny-darknet: skipped, no %s\n", TinyDarknetFiles().string().c_str());
  }
}

// --- Tracking: a drive through the warehouse, with and without the tracker. ---

constexpr int kDriveFrames = 30;  // 3 s of woc synth --motion at 10 Hz.
constexpr double kDriveRateHz = 10;
constexpr uint64_t kDriveSeed = 4;
constexpr int kTrackerTracks = 20;
constexpr int kTrackerFrames = 100;

struct Drive {
  Frames frames;
  std::vector<double> time_s;
  std::vector<RigidTransform> world_from_vehicle;
};

// The drive, rendered once (woc synth --motion) and read back through Recording with its poses.
const Drive& GetDrive() {
  static const Drive drive = [] {
    SynthOptions options;
    options.motion = true;
    options.frames = kDriveFrames;
    options.frame_rate_hz = kDriveRateHz;
    options.seed = kDriveSeed;
    options.empty_frames = 0;
    options.crops = false;
    WriteSyntheticWarehouse(Scratch() / "drive", options);
    const Recording recording = Recording::Open(Scratch() / "drive" / "recording");
    if (!recording.has_poses())
      throw std::runtime_error("drive without poses: " + recording.pose_note());
    Drive result;
    result.frames.calibration = recording.calibration();
    for (size_t i = 0; i < recording.size(); ++i) {
      result.frames.rgb.push_back(recording.ReadRgb(i));
      result.frames.depth.push_back(recording.ReadDepth(i));
      result.time_s.push_back(recording.frames()[i].rgb_timestamp_s);
      result.world_from_vehicle.push_back(*recording.world_from_vehicle(i));
    }
    return result;
  }();
  return drive;
}

// The networks of the drive cases, on oneDNN (FP32).
std::vector<Case> DriveNetworks() {
  std::vector<Case> networks;
  for (const Case& c : Cases()) {
    if (c.engine == "onednn") networks.push_back(c);
  }
  return networks;
}

std::string DriveName(const Case& network, bool tracked) {
  return "drive/" + network.model + (tracked ? "/tracked" : "/untracked");
}

// One iteration: the whole drive, frame by frame; with tracking from fresh tracks each time.
// Counters per frame: mean total ms, CNN crops, tracker ms; p95_ms over all frames run.
void RunDrive(benchmark::State& state, const Case& network, bool tracked) {
  std::unique_ptr<Pipeline> pipeline;
  const Drive* drive = nullptr;
  try {
    drive = &GetDrive();
    PipelineOptions options;
    if (tracked) options.tracking.emplace();
    pipeline = std::make_unique<Pipeline>(
        MakeBundlePipeline(LoadClassifier(network), drive->frames.calibration, options));
    // Warm up on the whole drive: the first batches of a network pay for its set-up.
    for (int i = 0; i < kDriveFrames; ++i) {
      pipeline->Process(drive->frames.rgb[i],
                        drive->frames.depth[i],
                        drive->time_s[i],
                        &drive->world_from_vehicle[i]);
    }
  } catch (const std::exception& error) {
    state.SkipWithError(error.what());
    return;
  }
  std::vector<double> frame_ms;
  double crops = 0, tracking_ms = 0;
  for (auto _ : state) {
    pipeline->ResetTracking();
    for (int i = 0; i < kDriveFrames; ++i) {
      const FrameResult result = pipeline->Process(drive->frames.rgb[i],
                                                   drive->frames.depth[i],
                                                   drive->time_s[i],
                                                   &drive->world_from_vehicle[i]);
      frame_ms.push_back(result.timings.total_ms);
      crops += static_cast<double>(result.classified_obstacles);
      tracking_ms += result.timings.tracking_ms;
    }
  }
  const double frames = static_cast<double>(frame_ms.size());
  double total = 0;
  for (const double ms : frame_ms) total += ms;
  std::sort(frame_ms.begin(), frame_ms.end());
  const size_t rank = static_cast<size_t>(std::ceil(0.95 * frames));
  state.counters["total_ms"] = total / frames;
  state.counters["p95_ms"] = frame_ms[std::max<size_t>(rank, 1) - 1];
  state.counters["crops"] = crops / frames;
  state.counters["track_ms"] = tracking_ms / frames;
  state.SetItemsProcessed(static_cast<int64_t>(frame_ms.size()));
}

// kTrackerTracks boxes walking at 1.2 m/s in all directions, with a score for each
// classification the tracker asks for: the tracker's own cost per frame, without images.
void RunTrackerAlone(benchmark::State& state) {
  std::vector<Obstacle> obstacles(kTrackerTracks);
  const auto place = [&obstacles](int frame) {
    for (int k = 0; k < kTrackerTracks; ++k) {
      const double heading = 2 * 3.14159265358979 * k / kTrackerTracks;
      const double t = frame / kDriveRateHz;
      const Eigen::Vector3d centre(2.0 + (k % 5) * 1.5 + 1.2 * t * std::cos(heading),
                                   -3.0 + (k / 5) * 1.5 + 1.2 * t * std::sin(heading),
                                   0.85);
      Obstacle& o = obstacles[static_cast<size_t>(k)];
      o.cluster.box.min = centre - Eigen::Vector3d(0.2, 0.25, 0.85);
      o.cluster.box.max = centre + Eigen::Vector3d(0.2, 0.25, 0.85);
      o.cluster.width_m = 0.5;
      o.cluster.height_m = 1.7;
      o.cluster.distance_m = centre.head<2>().norm();
      o.roi.visible = true;
      o.roi.rect = cv::Rect(10 * k, 100, 40, 120);
      o.candidate_classes = {"human", "pallet"};
    }
  };
  Obstacle classified;
  classified.class_name = "human";
  classified.scores = {{"human", 0.9}, {"pallet", 0.1}};
  double frames = 0;
  for (auto _ : state) {
    Tracker tracker;
    for (int frame = 0; frame < kTrackerFrames; ++frame) {
      place(frame);
      tracker.Update(obstacles, frame / kDriveRateHz);
      for (const size_t i : tracker.SelectForClassification()) {
        tracker.AddClassification(i, classified);
      }
      benchmark::DoNotOptimize(tracker.tracks());
    }
    frames += kTrackerFrames;
  }
  state.counters["frames"] = frames;
  state.SetItemsProcessed(static_cast<int64_t>(frames));
}

// Tracked against untracked, per network, as measured in this run; then the tracker alone.
void PrintTrackingSummary(const bench::RunRecorder& runs) {
  std::printf(
      "\nTracking: ms per frame over a %d-frame drive (woc synth --motion, %.0f Hz, seed %llu), "
      "CNN on oneDNN; each iteration starts with fresh tracks.\n",
      kDriveFrames,
      kDriveRateHz,
      static_cast<unsigned long long>(kDriveSeed));
  std::printf("  %-14s %-10s %10s %10s %12s %10s\n",
              "network",
              "",
              "mean ms",
              "p95 ms",
              "crops/frame",
              "tracker ms");
  const auto counter = [&runs](const std::string& name, const char* key) {
    return runs.Counter(name, key).value_or(0.0);
  };
  for (const Case& network : DriveNetworks()) {
    const std::string plain = DriveName(network, false), tracked = DriveName(network, true);
    if (runs.Runs(plain).empty() && runs.Runs(tracked).empty()) continue;
    for (const auto& [name, label] :
         {std::pair{plain, "untracked"}, std::pair{tracked, "tracked"}}) {
      if (runs.Runs(name).empty()) continue;
      std::printf("  %-14s %-10s %10.2f %10.2f %12.2f %10.3f\n",
                  network.model.c_str(),
                  label,
                  counter(name, "total_ms"),
                  counter(name, "p95_ms"),
                  counter(name, "crops"),
                  counter(name, "track_ms"));
    }
    if (!runs.Runs(plain).empty() && !runs.Runs(tracked).empty() &&
        counter(plain, "total_ms") > 0 && counter(tracked, "crops") > 0) {
      std::printf(
          "  %-14s tracked / untracked: mean time %.3fx (goal <= 0.333 for CaffeNet), "
          "p95 %.3fx, crops %.3fx\n",
          network.model.c_str(),
          counter(tracked, "total_ms") / counter(plain, "total_ms"),
          counter(tracked, "p95_ms") / counter(plain, "p95_ms"),
          counter(tracked, "crops") / counter(plain, "crops"));
    }
  }
  const std::string alone = "tracker/" + std::to_string(kTrackerTracks) + "-tracks";
  if (const std::optional<double> seconds = runs.Seconds(alone)) {
    std::printf("  tracker alone, %d tracks: %.4f ms per frame (goal < 0.1 ms)\n",
                kTrackerTracks,
                *seconds * 1000 / kTrackerFrames);
  }
}

// Per network: feature and total ms per frame of the plain and the flip-averaged recipe, and
// flip / plain, both measured in this run.
void PrintFlipSummary(const bench::RunRecorder& runs) {
  bool header = false;
  for (const auto& [plain, flip] : FlipCases()) {
    const std::optional<Figures> a = MedianFigures(runs, plain.Name());
    const std::optional<Figures> b = MedianFigures(runs, flip.Name());
    if (!a || !b || a->feature_ms <= 0 || a->total_ms <= 0) continue;
    if (!header) {
      std::printf("\nflip_average (each crop and its mirror), oneDNN, ms per frame\n");
      header = true;
    }
    std::printf("  %-34s features %8.2f, total %8.2f\n", plain.Name().c_str(), a->feature_ms,
                a->total_ms);
    std::printf("  %-34s features %8.2f, total %8.2f  (flip / plain: features %.2fx, total "
                "%.2fx)\n",
                flip.Name().c_str(), b->feature_ms, b->total_ms, b->feature_ms / a->feature_ms,
                b->total_ms / a->total_ms);
  }
}

void PrintAll(const bench::RunRecorder& runs) {
  PrintSummary(runs);
  PrintTrackingSummary(runs);
  PrintFlipSummary(runs);
}

void RegisterCases() {
  for (const Case& c : Cases()) {
    bench::RegisterWallTimeCase(c.Name(), [c](benchmark::State& state) { RunCase(state, c); });
  }
  for (const auto& [plain, flip] : FlipCases()) {
    for (const Case& c : {plain, flip}) {
      // caffenet/onednn is a case already; the pair only reads its figures.
      if (c.recipe.empty()) continue;
      bench::RegisterWallTimeCase(c.Name(), [c](benchmark::State& state) { RunCase(state, c); });
    }
  }
  for (const Case& network : DriveNetworks()) {
    for (const bool tracked : {false, true}) {
      bench::RegisterWallTimeCase(
          DriveName(network, tracked),
          [network, tracked](benchmark::State& state) { RunDrive(state, network, tracked); });
    }
  }
  bench::RegisterWallTimeCase("tracker/" + std::to_string(kTrackerTracks) + "-tracks",
                              RunTrackerAlone);
}

// Before the runs, so the note stands above Google Benchmark's table.
void NoteMissingTinyDarknet() {
  if (!fs::is_directory(TinyDarknetFiles())) {
    std::printf("note: no %s, the tiny-darknet case is skipped\n",
                TinyDarknetFiles().string().c_str());
  }
}

}  // namespace
}  // namespace woc

int main(int argc, char** argv) {
  woc::RegisterCases();
  return woc::bench::RunBenchmarks(argc, argv, woc::PrintAll, woc::NoteMissingTinyDarknet);
}
