// What the dataset builder's checks cost per image, against plain cv::imdecode of the same JPEG
// in the same run: the header probe (format, size, end marker), the checked decode, and the
// perceptual hashes; and the near-duplicate search over N hashes, the index against comparing
// all pairs.
//
//   build/benchmarks/dataset_benchmark [--benchmark_filter=Hash]
//
// After Google Benchmark's table the program prints each per-image case as a ratio to imdecode,
// and the index's speed-up over the all-pairs search.
#include <benchmark/benchmark.h>
#include <cstdio>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "benchmark_support.h"

#include "woc/toolkit/dataset/hamming_index.h"
#include "woc/toolkit/dataset/perceptual_hash.h"
#include "woc/toolkit/support/image_check.h"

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

// N hashes as a dataset has them: random ones, and one in ten a copy of an earlier hash with
// 0..6 bits flipped, so there are near duplicates to find at the builder's default distance.
const std::vector<uint64_t>& PlantedHashes(size_t n) {
  static std::map<size_t, std::vector<uint64_t>> made;
  std::vector<uint64_t>& hashes = made[n];
  if (!hashes.empty()) return hashes;
  std::mt19937_64 random(1);
  for (size_t i = 0; i < n; ++i) {
    if (i % 10 != 9) {
      hashes.push_back(random());
      continue;
    }
    uint64_t copy = hashes[random() % i];
    for (int flips = static_cast<int>(random() % 7); flips > 0; --flips) {
      copy ^= uint64_t{1} << (random() % 64);
    }
    hashes.push_back(copy);
  }
  return hashes;
}

constexpr int kNearDistance = 6;  // DatasetBuildOptions::near_duplicate_distance's default.

// The builder's near-duplicate search (multi-index hashing, hamming_index.h).
void BM_NearPairsIndex(benchmark::State& state) {
  const std::vector<uint64_t>& hashes = PlantedHashes(static_cast<size_t>(state.range(0)));
  size_t pairs = 0;
  for (auto _ : state) {
    pairs = FindHammingPairs(hashes, kNearDistance).size();
    benchmark::DoNotOptimize(pairs);
  }
  state.counters["pairs"] = static_cast<double>(pairs);
  state.counters["chunks"] = HammingIndexChunkCount(hashes.size(), kNearDistance);
}

// The same pairs by comparing all n (n - 1) / 2 of them, as the builder did before the index.
void BM_NearPairsAllPairs(benchmark::State& state) {
  const std::vector<uint64_t>& hashes = PlantedHashes(static_cast<size_t>(state.range(0)));
  size_t pairs = 0;
  for (auto _ : state) {
    pairs = FindHammingPairsAllPairs(hashes, kNearDistance).size();
    benchmark::DoNotOptimize(pairs);
  }
  state.counters["pairs"] = static_cast<double>(pairs);
}

BENCHMARK(BM_Imdecode)->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK(BM_Probe)->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK(BM_DecodeChecked)->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK(BM_PerceptualHash)->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK(BM_DifferenceHash)->Unit(benchmark::kMicrosecond)->UseRealTime();
// 1M only on the index: all pairs would be 5e11 comparisons (about 17 minutes).
BENCHMARK(BM_NearPairsIndex)
    ->Arg(10000)
    ->Arg(100000)
    ->Arg(1000000)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
// At 100k one pass is 5e9 comparisons (about 10 s): Google Benchmark then runs one iteration.
BENCHMARK(BM_NearPairsAllPairs)
    ->Arg(10000)
    ->Arg(100000)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

void PrintImageRatios(const bench::RunRecorder& runs) {
  if (!runs.Seconds("BM_Imdecode")) return;
  std::printf("\nPer image, relative to cv::imdecode of the same 640x480 JPEG (time ratio)\n");
  for (const char* name :
       {"BM_Probe", "BM_DecodeChecked", "BM_PerceptualHash", "BM_DifferenceHash"}) {
    const std::optional<double> ratio = runs.Ratio(name, "BM_Imdecode");
    if (ratio) std::printf("  %-20s x%.3f\n", name + 3, *ratio);
  }
}

// How the index's time grows per 10x more hashes: x100 is quadratic, x10 linear.
void PrintIndexGrowth(const bench::RunRecorder& runs) {
  const char* sizes[] = {"10000", "100000", "1000000"};
  for (size_t i = 0; i + 1 < 3; ++i) {
    const std::optional<double> growth =
        runs.Ratio(std::string("BM_NearPairsIndex/") + sizes[i + 1],
                   std::string("BM_NearPairsIndex/") + sizes[i]);
    if (!growth) continue;
    std::printf("  index time from %s to %s hashes: x%.1f (quadratic would be x100)\n",
                sizes[i],
                sizes[i + 1],
                *growth);
  }
}

void PrintNearPairRatios(const bench::RunRecorder& runs) {
  bool header = false;
  for (const char* n : {"10000", "100000", "1000000"}) {
    const std::string index = std::string("BM_NearPairsIndex/") + n;
    if (!runs.Seconds(index)) continue;
    if (!header) {
      std::printf("\nNear-duplicate search, distance %d, random hashes with 10%% planted copies\n",
                  kNearDistance);
      header = true;
    }
    const std::optional<double> speed_up =
        runs.Ratio(std::string("BM_NearPairsAllPairs/") + n, index);
    if (!speed_up) {
      std::printf("  %7s hashes: index only (the all-pairs search was not run)\n", n);
    } else {
      std::printf(
          "  %7s hashes: all pairs / index = x%.1f (both measured in this run)\n", n, *speed_up);
    }
  }
  PrintIndexGrowth(runs);
}

void PrintRatios(const bench::RunRecorder& runs) {
  PrintImageRatios(runs);
  PrintNearPairRatios(runs);
}

}  // namespace
}  // namespace woc

int main(int argc, char** argv) { return woc::bench::RunBenchmarks(argc, argv, woc::PrintRatios); }
