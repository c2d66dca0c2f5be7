// Feature extraction speed: milliseconds per crop and GFLOP/s for the real CaffeNet architecture
// (models/bvlc_reference_caffenet_deploy.prototxt with random weights, ~61 M parameters, read to
// fc7), Tiny Darknet from ../shared/realdata (when present, read to leaky_18) and HOG; at batch
// 1 and 8 on all threads, and for throughput one 2-thread network against 2 workers with one
// single-thread network each.
//
//   build/benchmarks/feature_extraction_benchmark --benchmark_min_time=2
//       --benchmark_repetitions=3 --benchmark_enable_random_interleaving=true
//   (add --benchmark_filter=caffenet for one network; interleaving spreads a busy machine's noise
//   over all cases instead of biasing the ratios)
//
// Each case extracts the same 8 crops (320x240, resized by the extractor) per network and
// iteration. After Google Benchmark's table the program prints ms per crop, crops/s, GFLOP/s
// (2 x multiply-adds) and each case's throughput relative to the baseline measured in the same
// run: CaffeNet, one network, batch 1, all threads.
#include <algorithm>
#include <benchmark/benchmark.h>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "tiny_networks.h"

#include "woc/runtime/dnn_feature_extractor.h"
#include "woc/runtime/file_reading.h"
#include "woc/runtime/hog_feature_extractor.h"
#include "woc/runtime/model_description.h"
#include "woc/runtime/sha256.h"
#include "woc/runtime/threading.h"

namespace woc {
namespace {

namespace fs = std::filesystem;

constexpr int kCropsPerNetwork = 8;

// Multiply-adds per image, counted from the architectures. CaffeNet to fc7 (227x227 input):
// conv1 55*55*96*363 + conv2 27*27*256*1200 + conv3 13*13*384*2304 + conv4 and conv5
// 13*13*(384+256)*1728 + fc6 9216*4096 + fc7 4096*4096 = 720.3 M.
constexpr double kCaffeNetMacs = 55.0 * 55 * 96 * 363 + 27.0 * 27 * 256 * 1200 +
                                 13.0 * 13 * 384 * 2304 + 13.0 * 13 * (384 + 256) * 1728 +
                                 9216.0 * 4096 + 4096.0 * 4096;
// Tiny Darknet to leaky_18 (224x224): the 3x3 convolutions 224^2*16*27 + 112^2*32*144 +
// 2*56^2*128*144 + 2*28^2*256*288 + 2*14^2*512*576 and the 1x1 ones 56^2*16*(32+128) +
// 28^2*32*(128+256) + 14^2*64*(256+512) = 453.5 M.
constexpr double kTinyDarknetMacs = 224.0 * 224 * 16 * 27 + 112.0 * 112 * 32 * 144 +
                                    2 * 56.0 * 56 * 128 * 144 + 2 * 28.0 * 28 * 256 * 288 +
                                    2 * 14.0 * 14 * 512 * 576 + 56.0 * 56 * 16 * (32 + 128) +
                                    28.0 * 28 * 32 * (128 + 256) + 14.0 * 14 * 64 * (256 + 512);

fs::path SourceDir() {
  const char* dir = std::getenv("WOC_SOURCE_DIR");
  return dir != nullptr ? fs::path(dir) : fs::path(WOC_DEFAULT_SOURCE_DIR);
}

fs::path SharedDir() {
  const char* dir = std::getenv("WOC_SHARED_DIR");
  return dir != nullptr ? fs::path(dir) : SourceDir() / ".." / "shared";
}

ResolvedModel CaffeNetWithRandomWeights() {
  const fs::path models = SourceDir() / "models";
  ResolvedModel model;
  model.description = LoadModelDescription(models / "caffenet.json");
  const ModelVariant& variant = model.description.variants.front();
  ResolvedFile config;
  config.spec = *variant.File(ModelFileRole::kConfig);
  config.path = models / config.spec.file_name;
  config.content = ReadFile(config.path);
  config.sha256 = Sha256Hex(config.content);
  ResolvedFile weights;
  weights.spec = *variant.File(ModelFileRole::kWeights);
  weights.path = "(random weights)";
  weights.content = testing::RandomCaffeNetWeights();
  weights.sha256 = Sha256Hex(weights.content);
  model.files = {config, weights};
  model.model_sha256 = ModelSha256(model.files);
  return model;
}

const ResolvedModel& CaffeNet() {
  static const ResolvedModel model = CaffeNetWithRandomWeights();
  return model;
}

const std::optional<ResolvedModel>& TinyDarknet() {
  static const std::optional<ResolvedModel> model = []() -> std::optional<ResolvedModel> {
    const fs::path files = SharedDir() / "realdata" / "models" / "tiny-darknet";
    if (!fs::is_directory(files)) return std::nullopt;
    return ResolveModel(LoadModelDescription(SourceDir() / "models" / "tiny-darknet.json"),
                        {files});
  }();
  return model;
}

std::vector<cv::Mat> Crops(uint32_t seed) {
  cv::RNG rng(seed);
  std::vector<cv::Mat> crops;
  for (int i = 0; i < kCropsPerNetwork; ++i) {
    cv::Mat crop(240, 320, CV_8UC3);
    rng.fill(crop, cv::RNG::UNIFORM, 0, 256);
    cv::GaussianBlur(crop, crop, cv::Size(7, 7), 2.0);
    crops.push_back(crop);
  }
  return crops;
}

std::unique_ptr<FeatureExtractor> MakeExtractor(const std::string& model, int batch, int threads) {
  if (model == "hog") return std::make_unique<HogFeatureExtractor>();
  DnnExtractorOptions options;
  options.batch_size = batch;
  options.threads = threads;
  return std::make_unique<DnnFeatureExtractor>(model == "caffenet" ? CaffeNet() : *TinyDarknet(),
                                               options);
}

double MacsPerCrop(const std::string& model) {
  return model == "caffenet" ? kCaffeNetMacs : model == "tiny-darknet" ? kTinyDarknetMacs : 0.0;
}

// `workers` threads, each with its own network of `threads` threads, each extracting 8 crops per
// iteration in batches of `batch`.
void RunCase(
    benchmark::State& state, const std::string& model, int workers, int batch, int threads) {
  if (model == "tiny-darknet" && !TinyDarknet()) {
    state.SkipWithError("no ../shared/realdata/models/tiny-darknet");
    return;
  }
  std::vector<std::unique_ptr<FeatureExtractor>> extractors;
  std::vector<std::vector<cv::Mat>> crops;
  for (int w = 0; w < workers; ++w) {
    extractors.push_back(MakeExtractor(model, batch, threads));
    crops.push_back(Crops(static_cast<uint32_t>(w + 1)));
    extractors.back()->Extract(crops.back());  // Warm up: buffers for this batch size.
  }
  for (auto _ : state) {
    if (workers == 1) {
      benchmark::DoNotOptimize(extractors[0]->Extract(crops[0]));
      continue;
    }
    std::vector<std::thread> pool;
    for (int w = 0; w < workers; ++w) {
      pool.emplace_back([&, w] { benchmark::DoNotOptimize(extractors[w]->Extract(crops[w])); });
    }
    for (std::thread& thread : pool) thread.join();
  }
  const double crops_done = static_cast<double>(state.iterations()) * workers * kCropsPerNetwork;
  state.SetItemsProcessed(static_cast<int64_t>(crops_done));
  state.counters["GFLOP/s"] =
      benchmark::Counter(crops_done * 2 * MacsPerCrop(model) / 1e9, benchmark::Counter::kIsRate);
  cv::setNumThreads(HardwareThreadCount());
}

struct Case {
  std::string model;
  int workers;
  int batch;
  int threads;  // Per network; 0 = all cores.
  std::string Name() const {
    return model + "/workers:" + std::to_string(workers) + "/batch:" + std::to_string(batch) +
           "/threads:" + (threads == 0 ? std::string("all") : std::to_string(threads));
  }
};

std::vector<Case> Cases() {
  std::vector<Case> cases;
  for (const char* model : {"caffenet", "tiny-darknet", "hog"}) {
    for (const int batch : {1, 8}) cases.push_back({model, 1, batch, 0});
    if (std::string(model) == "hog") continue;
    cases.push_back({model, 1, 1, 1});  // One core: the per-thread baseline.
    for (const int batch : {1, 8}) cases.push_back({model, 2, batch, 1});
  }
  return cases;
}

// Keeps each case's rate to print ms per crop and ratios against the baseline; with
// --benchmark_repetitions the median of the repetitions.
class SummaryReporter : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    for (const Run& run : runs) {
      if (run.run_type != Run::RT_Iteration || run.error_occurred) continue;
      const auto items = run.counters.find("items_per_second");
      const auto gflops = run.counters.find("GFLOP/s");
      if (items == run.counters.end()) continue;
      std::string name = run.benchmark_name();
      name = name.substr(0, name.find("/real_time"));
      name = name.substr(0, name.find("/repeats:"));
      results_[name].push_back(
          {static_cast<double>(items->second),
           gflops == run.counters.end() ? 0.0 : static_cast<double>(gflops->second)});
    }
    ConsoleReporter::ReportRuns(runs);
  }

  void PrintSummary() const {
    const std::string baseline_name = "caffenet/workers:1/batch:1/threads:all";
    const auto median = [this](const std::string& name) {
      std::vector<Rate> rates = results_.at(name);
      std::sort(rates.begin(), rates.end(), [](const Rate& a, const Rate& b) {
        return a.crops_per_second < b.crops_per_second;
      });
      return rates[rates.size() / 2];
    };
    const double baseline =
        results_.count(baseline_name) != 0 ? median(baseline_name).crops_per_second : 0.0;
    std::printf("\n%d hardware threads. Throughput relative to %s (> 1 = faster)\n",
                HardwareThreadCount(),
                baseline_name.c_str());
    std::printf(
        "%-44s %4s %10s %9s %9s %9s\n", "case", "runs", "ms/crop", "crops/s", "GFLOP/s", "ratio");
    for (const Case& c : Cases()) {  // In a fixed order, whatever order they ran in.
      const std::string name = c.Name();
      if (results_.count(name) == 0) continue;
      const Rate rate = median(name);
      std::printf("%-44s %4zu %10.2f %9.1f %9.1f %9.2f\n",
                  name.c_str(),
                  results_.at(name).size(),
                  1000.0 / rate.crops_per_second,
                  rate.crops_per_second,
                  rate.gflops,
                  baseline > 0 ? rate.crops_per_second / baseline : 0.0);
    }
    std::printf(
        "(medians over runs; ms/crop is wall time per crop: with 2 workers, 1 / total "
        "throughput)\n");
  }

 private:
  struct Rate {
    double crops_per_second;
    double gflops;
  };
  std::map<std::string, std::vector<Rate>> results_;
};

}  // namespace
}  // namespace woc

int main(int argc, char** argv) {
  for (const woc::Case& c : woc::Cases()) {
    benchmark::RegisterBenchmark(c.Name().c_str(),
                                 [c](benchmark::State& state) {
                                   woc::RunCase(state, c.model, c.workers, c.batch, c.threads);
                                 })
        ->Unit(benchmark::kMillisecond)
        ->UseRealTime();
  }
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  woc::SummaryReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  reporter.PrintSummary();
  benchmark::Shutdown();
  return 0;
}
