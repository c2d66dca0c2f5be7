// What the dataset builder's checks cost per image, against plain cv::imdecode of the same JPEG
// in the same run: the header probe (format, size, end marker), the checked decode, and the
// perceptual hashes; and the all-pairs near-duplicate scan over N hashes.
//
//   build/benchmarks/dataset_benchmark [--benchmark_filter=Hash]
//
// After Google Benchmark's table the program prints each per-image case as a ratio to imdecode.
#include <benchmark/benchmark.h>
#include <cstdio>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <string>
#include <vector>

#include "woc/toolkit/image_check.h"
#include "woc/toolkit/perceptual_hash.h"

namespace woc {
namespace {

// A 640x480 photo-like JPEG: shapes over a gradient, quality 90.
const std::string& Jpeg() {
  static const std::string bytes = [] {
    cv::Mat image(480, 640, CV_8UC3);
    for (int y = 0; y < image.rows; ++y) {
      for (int x = 0; x < image.cols; ++x) {
        image.at<cv::Vec3b>(y, x) = cv::Vec3b(x * 255 / 640, y * 255 / 480, 128);
      }
    }
    cv::RNG rng(1);
    for (int i = 0; i < 40; ++i) {
      cv::circle(image,
                 cv::Point(rng.uniform(0, 640), rng.uniform(0, 480)),
                 rng.uniform(5, 80),
                 cv::Scalar(rng.uniform(0, 255), rng.uniform(0, 255), rng.uniform(0, 255)),
                 cv::FILLED);
    }
    std::vector<uchar> buffer;
    cv::imencode(".jpg", image, buffer, {cv::IMWRITE_JPEG_QUALITY, 90});
    return std::string(buffer.begin(), buffer.end());
  }();
  return bytes;
}

cv::Mat Decoded() {
  const std::string& bytes = Jpeg();
  return cv::imdecode(
      cv::Mat(1, static_cast<int>(bytes.size()), CV_8U, const_cast<char*>(bytes.data())),
      cv::IMREAD_COLOR);
}

void BM_Imdecode(benchmark::State& state) {
  const std::string& bytes = Jpeg();
  for (auto _ : state) {
    benchmark::DoNotOptimize(cv::imdecode(
        cv::Mat(1, static_cast<int>(bytes.size()), CV_8U, const_cast<char*>(bytes.data())),
        cv::IMREAD_COLOR));
  }
  state.SetItemsProcessed(state.iterations());
}

void BM_Probe(benchmark::State& state) {
  const std::string& bytes = Jpeg();
  for (auto _ : state) benchmark::DoNotOptimize(ProbeImage(bytes));
  state.SetItemsProcessed(state.iterations());
}

void BM_DecodeChecked(benchmark::State& state) {
  const std::string& bytes = Jpeg();
  for (auto _ : state) benchmark::DoNotOptimize(DecodeImageChecked(bytes, ImageLimits{}));
  state.SetItemsProcessed(state.iterations());
}

void BM_PerceptualHash(benchmark::State& state) {
  const cv::Mat image = Decoded();
  for (auto _ : state) benchmark::DoNotOptimize(PerceptualHash(image));
  state.SetItemsProcessed(state.iterations());
}

void BM_DifferenceHash(benchmark::State& state) {
  const cv::Mat image = Decoded();
  for (auto _ : state) benchmark::DoNotOptimize(DifferenceHash(image));
  state.SetItemsProcessed(state.iterations());
}

// All pairs of N hashes within distance 6, as the builder scans them.
void BM_NearDuplicateScan(benchmark::State& state) {
  const size_t n = static_cast<size_t>(state.range(0));
  std::mt19937_64 random(1);
  std::vector<uint64_t> hashes(n);
  for (uint64_t& hash : hashes) hash = random();
  for (auto _ : state) {
    size_t pairs = 0;
    for (size_t i = 0; i < n; ++i) {
      for (size_t j = i + 1; j < n; ++j) pairs += HammingDistance(hashes[i], hashes[j]) <= 6;
    }
    benchmark::DoNotOptimize(pairs);
  }
  state.SetItemsProcessed(state.iterations() * static_cast<int64_t>(n * (n - 1) / 2));
}

BENCHMARK(BM_Imdecode)->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK(BM_Probe)->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK(BM_DecodeChecked)->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK(BM_PerceptualHash)->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK(BM_DifferenceHash)->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK(BM_NearDuplicateScan)
    ->Arg(1080)
    ->Arg(10000)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

class RatioReporter : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    for (const Run& run : runs) {
      if (run.run_type == Run::RT_Iteration && !run.error_occurred) {
        std::string name = run.benchmark_name();
        name = name.substr(0, name.find('/'));  // "BM_Imdecode/real_time" -> "BM_Imdecode".
        seconds_[name] = run.GetAdjustedRealTime();
      }
    }
    ConsoleReporter::ReportRuns(runs);
  }

  void PrintRatios() const {
    const auto baseline = seconds_.find("BM_Imdecode");
    if (baseline == seconds_.end()) return;
    std::printf("\nPer image, relative to cv::imdecode of the same 640x480 JPEG (time ratio)\n");
    for (const char* name :
         {"BM_Probe", "BM_DecodeChecked", "BM_PerceptualHash", "BM_DifferenceHash"}) {
      const auto it = seconds_.find(name);
      if (it != seconds_.end()) {
        std::printf("  %-20s x%.3f\n", name + 3, it->second / baseline->second);
      }
    }
  }

 private:
  std::map<std::string, double> seconds_;
};

}  // namespace
}  // namespace woc

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  woc::RatioReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  reporter.PrintRatios();
  benchmark::Shutdown();
  return 0;
}
