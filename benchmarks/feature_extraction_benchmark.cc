// Feature extraction speed per inference engine: milliseconds per crop, GFLOP/s and the share of
// this machine's FP32 peak, for OpenCV dnn and oneDNN side by side, measured in the same run.
// Networks: the real CaffeNet architecture (models/bvlc_reference_caffenet_deploy.prototxt with
// random weights, ~61 M parameters, read to fc7) and Tiny Darknet from ../shared/realdata (read
// to leaky_18; its cases are skipped when the folder is absent); HOG once as the classical
// baseline. Cases, per network and engine:
//   <net>/<engine>/workers:1/batch:{1,3,8}/threads:all  one network on all threads
//   <net>/<engine>/workers:2/batch:8/threads:1          throughput: 2 workers with one
//                                                       single-thread network each
//   hog/workers:1/batch:8/threads:all
// Each case sets the engine explicitly and is skipped with an error when the extractor reports
// another one. Engine "onednn-int8" is oneDNN with int8 convolutions and inner products,
// calibrated as bench::Int8CalibrationCrops says (which steps stay FP32 depends on the crops).
// % peak is against the FP32 peak, so int8 cases can pass 100 %.
//
//   build/benchmarks/feature_extraction_benchmark --benchmark_min_time=1
//   (about 3 minutes on 2 cores; add --benchmark_filter=caffenet for one network,
//   --benchmark_repetitions=3 --benchmark_enable_random_interleaving=true for medians with a
//   busy machine's noise spread over all cases instead of biasing the ratios)
//
// Before and after the cases, the program measures the FP32 peak with an FMA loop on all
// hardware threads (benchmark_support.h); % peak uses the higher figure. Each iteration extracts
// 8 crops (320x240, resized by the extractor) per network, rounded up to a whole number of
// batches (9 at batch 3). After Google Benchmark's table it prints the peak and the ISA that
// reached it, the library versions, then one row per case: ms per crop, crops/s, GFLOP/s (2 x
// multiply-adds counted from the architecture), % of the measured peak, and throughput relative
// to the OpenCV case of the same network, batch, workers and threads (> 1 = faster than
// OpenCV). Nothing passes or fails on time.
#include <algorithm>
#include <benchmark/benchmark.h>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "benchmark_support.h"
#include "engine_comparison.h"

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/file_reading.h"
#include "woc/runtime/base/sha256.h"
#include "woc/runtime/base/threading.h"
#include "woc/runtime/features/dnn_feature_extractor.h"
#include "woc/runtime/features/hog_feature_extractor.h"
#include "woc/runtime/features/model_description.h"

namespace woc {
namespace {

namespace fs = std::filesystem;
using bench::SourceDir;

// Crops per network and iteration, rounded up to a multiple of the batch size.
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

const ResolvedModel& CaffeNet() {
  static const ResolvedModel model = testing::CaffeNetWithRandomWeights(SourceDir() / "models");
  return model;
}

const std::optional<ResolvedModel>& TinyDarknet() {
  static const std::optional<ResolvedModel> model = []() -> std::optional<ResolvedModel> {
    const fs::path files = bench::TinyDarknetFiles();
    if (!fs::is_directory(files)) return std::nullopt;
    return ResolveModel(LoadModelDescription(SourceDir() / "models" / "tiny-darknet.json"),
                        {files});
  }();
  return model;
}

int CropsPerIteration(int batch) { return (kCropsPerNetwork + batch - 1) / batch * batch; }

std::vector<cv::Mat> Crops(uint32_t seed, int count) {
  cv::RNG rng(seed);
  std::vector<cv::Mat> crops;
  for (int i = 0; i < count; ++i) {
    cv::Mat crop(240, 320, CV_8UC3);
    rng.fill(crop, cv::RNG::UNIFORM, 0, 256);
    cv::GaussianBlur(crop, crop, cv::Size(7, 7), 2.0);
    crops.push_back(crop);
  }
  return crops;
}

struct Case {
  std::string model;   // "caffenet", "tiny-darknet" or "hog".
  std::string engine;  // "opencv", "onednn" or "onednn-int8"; "" for HOG, which runs none.
  int workers;
  int batch;
  int threads;  // Per network; 0 = all cores.
  std::string Name() const {
    return model + (engine.empty() ? "" : "/" + engine) + "/workers:" + std::to_string(workers) +
           "/batch:" + std::to_string(batch) +
           "/threads:" + (threads == 0 ? std::string("all") : std::to_string(threads));
  }
  // The same case on OpenCV dnn: what the ratio column compares with.
  std::string OpenCvName() const {
    Case opencv = *this;
    opencv.engine = "opencv";
    return opencv.Name();
  }
};

constexpr const char* kEngines[] = {"opencv", "onednn", "onednn-int8"};

std::vector<Case> Cases() {
  std::vector<Case> cases;
  for (const char* model : {"caffenet", "tiny-darknet"}) {
    for (const int batch : {1, 3, 8}) {
      for (const char* engine : kEngines) cases.push_back({model, engine, 1, batch, 0});
    }
    for (const char* engine : kEngines) cases.push_back({model, engine, 2, 8, 1});
  }
  cases.push_back({"hog", "", 1, 8, 0});
  return cases;
}

double MacsPerCrop(const std::string& model) {
  return model == "caffenet" ? kCaffeNetMacs : model == "tiny-darknet" ? kTinyDarknetMacs : 0.0;
}

// What each network's int8 cases ran, for the summary: "int8 (8 of 13 steps, ...)".
std::map<std::string, std::string>& Int8Precisions() {
  static std::map<std::string, std::string> precisions;
  return precisions;
}

// Throws as the extractors do, and InputError when the extractor runs another engine than asked.
std::unique_ptr<FeatureExtractor> MakeExtractor(const Case& c) {
  if (c.model == "hog") return std::make_unique<HogFeatureExtractor>();
  DnnExtractorOptions options;
  options.batch_size = c.batch;
  options.threads = c.threads;
  const bool int8 = c.engine == "onednn-int8";
  options.engine = ParseInferenceEngine(int8 ? "onednn" : c.engine);
  const ResolvedModel& model = c.model == "caffenet" ? CaffeNet() : *TinyDarknet();
  if (int8) {
    DnnExtractorOptions fp32 = options;
    fp32.keep_opencv_network = true;
    options.int8 = DnnFeatureExtractor(model, fp32).CalibrateInt8(bench::Int8CalibrationCrops(c.model));
    Int8Precisions()[c.model] = DescribePrecision(options.int8);
  }
  auto extractor = std::make_unique<DnnFeatureExtractor>(model, options);
  if (extractor->engine() != c.engine) {
    throw InputError("asked for engine " + c.engine + ", the extractor runs " +
                     extractor->engine());
  }
  return extractor;
}

// `c.workers` threads, each with its own network of `c.threads` threads, each extracting
// CropsPerIteration(c.batch) crops per iteration in batches of `c.batch`.
void RunCase(benchmark::State& state, const Case& c) {
  if (c.model == "tiny-darknet" && !TinyDarknet()) {
    state.SkipWithError("no ../shared/realdata/models/tiny-darknet");
    return;
  }
  // OpenCV's thread count is process-wide and no extractor sets it: the process's owner does.
  if (c.engine == "opencv") SetLibraryThreadCount(c.threads);
  std::vector<std::unique_ptr<FeatureExtractor>> extractors;
  std::vector<std::vector<cv::Mat>> crops;
  try {
    for (int w = 0; w < c.workers; ++w) {
      extractors.push_back(MakeExtractor(c));
      crops.push_back(Crops(static_cast<uint32_t>(w + 1), CropsPerIteration(c.batch)));
      extractors.back()->Extract(crops.back());  // Warm up: buffers and plans for this batch.
    }
  } catch (const std::exception& error) {
    state.SkipWithError(error.what());
    return;
  }
  for (auto _ : state) {
    if (c.workers == 1) {
      benchmark::DoNotOptimize(extractors[0]->Extract(crops[0]));
      continue;
    }
    std::vector<std::thread> pool;
    std::vector<std::string> errors(static_cast<size_t>(c.workers));
    for (int w = 0; w < c.workers; ++w) {
      pool.emplace_back([&, w] {
        try {
          benchmark::DoNotOptimize(extractors[w]->Extract(crops[w]));
        } catch (const std::exception& error) {  // A worker's error ends the case, not the run.
          errors[static_cast<size_t>(w)] = error.what();
        }
      });
    }
    for (std::thread& thread : pool) thread.join();
    const auto failed = std::find_if(
        errors.begin(), errors.end(), [](const std::string& error) { return !error.empty(); });
    if (failed != errors.end()) {
      state.SkipWithError(failed->c_str());
      break;
    }
  }
  const double crops_done =
      static_cast<double>(state.iterations()) * c.workers * CropsPerIteration(c.batch);
  state.SetItemsProcessed(static_cast<int64_t>(crops_done));
  state.counters["GFLOP/s"] =
      benchmark::Counter(crops_done * 2 * MacsPerCrop(c.model) / 1e9, benchmark::Counter::kIsRate);
  cv::setNumThreads(HardwareThreadCount());
}

std::string Format(const char* format, double value) {
  char text[32];
  std::snprintf(text, sizeof(text), format, value);
  return text;
}

// The peaks, the engines, what the int8 cases ran and the column titles.
void PrintSummaryHeading(const bench::Fp32Peak& peak_before, const bench::Fp32Peak& peak_after) {
  std::printf("\n%s before the cases, %.1f after\n",
              bench::Describe(peak_before).c_str(),
              peak_after.gflops);
  std::printf(
      "%s, %d hardware threads. ratio = crops/s over the OpenCV case of the same network, "
      "batch, workers and threads (> 1 = faster)\n",
      bench::EngineVersions().c_str(),
      HardwareThreadCount());
  for (const auto& [model, precision] : Int8Precisions()) {
    std::printf("%s/onednn-int8: %s\n", model.c_str(), precision.c_str());
  }
  std::printf("%-52s %4s %9s %9s %9s %7s %8s\n",
              "case",
              "runs",
              "ms/crop",
              "crops/s",
              "GFLOP/s",
              "% peak",
              "ratio");
}

// One row per case that ran, from its median crops/s over the repetitions. `peak_after` is
// measured after the cases; % peak uses the higher of the two measurements.
void PrintSummary(const bench::RunRecorder& runs,
                  const bench::Fp32Peak& peak_before,
                  const bench::Fp32Peak& peak_after) {
  const bench::Fp32Peak& peak = peak_after.gflops > peak_before.gflops ? peak_after : peak_before;
  PrintSummaryHeading(peak_before, peak_after);
  const auto crops_per_second = [&runs](const std::string& name) {
    return runs.Counter(name, "items_per_second");
  };
  for (const Case& c : Cases()) {  // In a fixed order, whatever order they ran in.
    const std::optional<double> rate = crops_per_second(c.Name());
    if (!rate) continue;
    const double gflops = *rate * 2 * MacsPerCrop(c.model) / 1e9;
    const std::optional<double> opencv =
        c.engine.empty() ? std::nullopt : crops_per_second(c.OpenCvName());
    std::printf("%-52s %4zu %9.2f %9.1f %9s %7s %8s\n",
                c.Name().c_str(),
                runs.Runs(c.Name()).size(),
                1000.0 / *rate,
                *rate,
                gflops > 0 ? Format("%.1f", gflops).c_str() : "-",
                gflops > 0 && peak.gflops > 0
                    ? Format("%.1f", 100.0 * gflops / peak.gflops).c_str()
                    : "-",
                opencv ? Format("%.2f", *rate / *opencv).c_str() : "-");
  }
  std::printf(
      "(medians over runs; ms/crop is wall time per crop: with 2 workers, 1 / total "
      "throughput)\n");
}

void RegisterCases() {
  for (const Case& c : Cases()) {
    bench::RegisterWallTimeCase(c.Name(), [c](benchmark::State& state) { RunCase(state, c); });
  }
}

}  // namespace
}  // namespace woc

// The FP32 peak is measured once the flags are known good, and again after the cases.
int main(int argc, char** argv) {
  woc::RegisterCases();
  woc::bench::Fp32Peak peak_before;
  const auto measure_peak_before = [&peak_before] {
    peak_before = woc::bench::MeasureFp32Peak();
    std::printf("%s\n", woc::bench::Describe(peak_before).c_str());
  };
  const auto print_summary = [&peak_before](const woc::bench::RunRecorder& runs) {
    woc::PrintSummary(runs, peak_before, woc::bench::MeasureFp32Peak());
  };
  return woc::bench::RunBenchmarks(argc, argv, print_summary, measure_peak_before);
}
