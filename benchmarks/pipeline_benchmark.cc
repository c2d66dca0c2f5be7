// Milliseconds per 640x480 frame for each stage of the truck's pipeline, in the layout of the
// paper's Table 4: segmentation (depth to ROIs), feature extraction (all ROIs of the frame, and
// per ROI), classification (linear SVMs + size prior) and total, beside the paper's figures.
//
//   build/benchmarks/pipeline_benchmark --benchmark_min_time=1
//   (add --benchmark_filter=hog for one case, --benchmark_repetitions=3 for medians)
//
// Every case runs the real runtime path: woc::Pipeline::Process with a BundleObstacleClassifier
// loaded from a model bundle folder (BundleObstacleClassifier::Load), the extractor on all
// threads, one frame at a time as on the truck. The frames are 8 frames of the synthetic
// warehouse (woc synth: racks, walls, 1-6 pallets, people and forklifts per frame, Kinect-like
// noise and dropouts), rendered once into a temporary folder before timing; each iteration
// processes all 8 frames, so Google Benchmark's Time column is per 8 frames while its counters
// are ms (and obstacles, ROIs) per frame, printed with SI prefixes (3.6m = 0.0036 ms). Cases:
//   segmentation-only  no classifier: the baseline measured in the same run
//   hog                HOG features (3780-d)
//   caffenet           the paper's network: models/bvlc_reference_caffenet_deploy.prototxt with
//                      random weights (~61 M parameters), read to fc7 (4096-d)
//   tiny-darknet       ../shared/realdata/models/tiny-darknet (leaky_18, 512-d), when present
// Each bundle has random standardised one-vs-one SVMs for forklift / pallet / human (3 binary
// problems) and the paper's size table; random weights cost what trained ones do.
//
// After Google Benchmark's table the program prints one block per case: stage | woc ms/frame |
// paper ms | ratio woc/paper, feature ms per ROI, and the case's total relative to the
// segmentation-only baseline. Times depend on the machine: the paper measured on a dual-core
// laptop, so compare ratios, not milliseconds. Nothing passes or fails on time.
#include <algorithm>
#include <benchmark/benchmark.h>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <stdexcept>
#include <string>
#include <unistd.h>
#include <vector>

#include "tiny_networks.h"

#include "woc/runtime/bundle_obstacle_classifier.h"
#include "woc/runtime/feature_extractor_factory.h"
#include "woc/runtime/file_reading.h"
#include "woc/runtime/hog_feature_extractor.h"
#include "woc/runtime/pipeline.h"
#include "woc/runtime/sha256.h"
#include "woc/runtime/threading.h"
#include "woc/toolkit/atomic_file.h"
#include "woc/toolkit/bundle_export.h"
#include "woc/toolkit/recording.h"
#include "woc/toolkit/reproduction.h"
#include "woc/toolkit/synthetic_warehouse.h"

namespace woc {
namespace {

namespace fs = std::filesystem;

constexpr int kFrames = 8;
constexpr uint64_t kWarehouseSeed = 4;

// The paper's Table 4, ms per frame (the toolkit's copy, so there is one).
double PaperMs(const std::string& stage) {
  for (const auto& [name, ms] : PaperFigures::StageMilliseconds()) {
    if (name == stage) return ms;
  }
  throw std::logic_error("no paper figure for stage " + stage);
}

fs::path SourceDir() {
  const char* dir = std::getenv("WOC_SOURCE_DIR");
  return dir != nullptr ? fs::path(dir) : fs::path(WOC_DEFAULT_SOURCE_DIR);
}

fs::path SharedDir() {
  const char* dir = std::getenv("WOC_SHARED_DIR");
  return dir != nullptr ? fs::path(dir) : SourceDir() / ".." / "shared";
}

fs::path TinyDarknetFiles() { return SharedDir() / "realdata" / "models" / "tiny-darknet"; }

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
  std::string name;
  std::string description;
};

std::vector<Case> Cases() {
  std::vector<Case> cases = {
      {"segmentation-only", "no classifier: the baseline"},
      {"hog", "HOG, 3780-d"},
      {"caffenet", "CaffeNet to fc7, random weights, 4096-d"},
  };
  if (fs::is_directory(TinyDarknetFiles())) {
    cases.push_back({"tiny-darknet", "Tiny Darknet to leaky_18, 512-d"});
  }
  return cases;
}

// The model search path of a case's features.
std::vector<fs::path> ModelSearchPath(const std::string& name) {
  if (name == "caffenet") {
    static const fs::path dir = WriteCaffeNetModelDir();
    return {dir};
  }
  if (name == "tiny-darknet") return {SourceDir() / "models", TinyDarknetFiles()};
  return {};
}

// The features a case's bundle is trained on, as the factory's extractor reports them.
FeatureIdentity FeatureOf(const std::string& name) {
  if (name == "hog") return HogFeatureExtractor().identity();
  FeatureExtractorOptions options;
  options.model = name;
  options.model_search_path = ModelSearchPath(name);
  return CreateFeatureExtractor(options)->identity();
}

// The case's pipeline, built once: a bundle folder written with WriteModelBundle and loaded
// back, the extractor on all threads. Warmed up on every frame.
Pipeline& PipelineFor(const std::string& name) {
  static std::map<std::string, std::unique_ptr<Pipeline>> pipelines;
  std::unique_ptr<Pipeline>& pipeline = pipelines[name];
  if (pipeline != nullptr) return *pipeline;
  const Frames& frames = GetFrames();
  auto built = std::make_unique<Pipeline>(frames.calibration);
  if (name != "segmentation-only") {
    const fs::path bundle = Scratch() / "bundles" / name;
    WriteModelBundle(RandomBundle(FeatureOf(name)), bundle);
    built->SetClassifier(
        BundleObstacleClassifier::Load(bundle, ModelSearchPath(name), {}, /*threads=*/0));
  }
  for (int i = 0; i < kFrames; ++i) built->Process(frames.rgb[i], frames.depth[i]);
  pipeline = std::move(built);
  return *pipeline;
}

// One iteration: the 8 frames, one at a time. Counters are averages per frame.
void RunCase(benchmark::State& state, const std::string& name) {
  Pipeline* pipeline = nullptr;
  try {
    pipeline = &PipelineFor(name);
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

// Keeps each case's per-frame counters to print the Table 4 blocks; with
// --benchmark_repetitions the run with the median total.
class SummaryReporter : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    ConsoleReporter::ReportRuns(runs);
    for (const Run& run : runs) {
      if (run.run_type != Run::RT_Iteration || run.error_occurred || run.iterations == 0) continue;
      std::string name = run.benchmark_name();
      name = name.substr(0, name.find('/'));
      const auto value = [&run](const char* counter) {
        const auto it = run.counters.find(counter);
        return it == run.counters.end() ? 0.0 : static_cast<double>(it->second);
      };
      results_[name].push_back(
          {value("seg_ms") + value("roi_ms"),
           value("feat_ms"),
           value("dec_ms"),
           value("total_ms"),
           value("rois"),
           value("obstacles"),
           run.real_accumulated_time * 1000.0 / (static_cast<double>(run.iterations) * kFrames)});
    }
  }

  void PrintSummary() const {
    std::printf(
        "\nTable 4 layout: ms per 640x480 frame (mean over %d synthetic warehouse frames), "
        "one frame at a time, extractor on all %d hardware threads.\n"
        "Times depend on the machine; the paper's are from a dual-core laptop.\n",
        kFrames,
        HardwareThreadCount());
    const Figures* baseline = Median("segmentation-only");
    for (const Case& c : Cases()) {
      const Figures* f = Median(c.name);
      if (f == nullptr) continue;
      std::printf("\n%s (%s): %zu run(s), %.2f obstacles/frame, %.2f ROIs classified/frame\n",
                  c.name.c_str(),
                  c.description.c_str(),
                  results_.at(c.name).size(),
                  f->obstacles,
                  f->rois);
      std::printf("  %-36s %14s %10s %10s\n", "stage", "woc ms/frame", "paper ms", "woc/paper");
      PrintRow("segmentation (depth to ROIs)", f->segmentation_ms, PaperMs("segmentation"));
      PrintRow("feature extraction (all ROIs)", f->feature_ms, PaperMs("features"));
      if (f->rois > 0) {
        std::printf("  %-36s %14.2f %10s %10s\n", "  per ROI", f->feature_ms / f->rois, "-", "-");
      }
      PrintRow("classification (SVMs + size prior)", f->decision_ms, PaperMs("classification"));
      PrintRow("total", f->total_ms, PaperMs("total"));
      std::printf("  %-36s %14.2f\n", "(wall time per frame)", f->wall_ms);
      if (baseline != nullptr && baseline->total_ms > 0) {
        std::printf("  total / segmentation-only baseline (%.2f ms): %.2fx\n",
                    baseline->total_ms,
                    f->total_ms / baseline->total_ms);
      }
    }
    if (!fs::is_directory(TinyDarknetFiles())) {
      std::printf("\ntiny-darknet: skipped, no %s\n", TinyDarknetFiles().string().c_str());
    }
  }

 private:
  struct Figures {
    double segmentation_ms;  // Segmentation and ROIs (projection, size filter).
    double feature_ms;
    double decision_ms;
    double total_ms;
    double rois;  // Classified per frame.
    double obstacles;
    double wall_ms;  // Google Benchmark's real time per frame.
  };

  static void PrintRow(const char* stage, double woc_ms, double paper_ms) {
    std::printf("  %-36s %14.2f %10.2f %10.3f\n", stage, woc_ms, paper_ms, woc_ms / paper_ms);
  }

  const Figures* Median(const std::string& name) const {
    const auto it = results_.find(name);
    if (it == results_.end() || it->second.empty()) return nullptr;
    std::vector<const Figures*> sorted;
    for (const Figures& f : it->second) sorted.push_back(&f);
    std::sort(sorted.begin(), sorted.end(), [](const Figures* a, const Figures* b) {
      return a->total_ms < b->total_ms;
    });
    return sorted[sorted.size() / 2];
  }

  std::map<std::string, std::vector<Figures>> results_;
};

}  // namespace
}  // namespace woc

int main(int argc, char** argv) {
  for (const woc::Case& c : woc::Cases()) {
    benchmark::RegisterBenchmark(c.name.c_str(),
                                 [c](benchmark::State& state) { woc::RunCase(state, c.name); })
        ->Unit(benchmark::kMillisecond)
        ->UseRealTime();
  }
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  if (!std::filesystem::is_directory(woc::TinyDarknetFiles())) {
    std::printf("note: no %s, the tiny-darknet case is skipped\n",
                woc::TinyDarknetFiles().string().c_str());
  }
  woc::SummaryReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  reporter.PrintSummary();
  benchmark::Shutdown();
  return 0;
}
