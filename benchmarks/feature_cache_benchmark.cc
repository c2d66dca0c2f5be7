// Write and read rate of the HDF5 feature cache, against writing and reading the same bytes as
// a plain binary file in the same run (both atomically: temporary file, fsync, rename).
//
//   build/benchmarks/feature_cache_benchmark [--benchmark_filter=720]
//
// Arguments of each case: rows, dimension, deflate level. The values are ReLU'd Gaussian noise,
// half zeros like real fc7 features; the noise itself compresses poorly, so the file size is an
// upper bound for real features. After Google Benchmark's table the program prints each HDF5
// case as a ratio to its binary baseline.
#include <benchmark/benchmark.h>
#include <cstdio>
#include <filesystem>
#include <optional>
#include <string>
#include <unistd.h>
#include <vector>

#include "benchmark_support.h"

#include "woc/toolkit/features/feature_cache.h"
#include "woc/toolkit/support/atomic_file.h"

namespace woc {
namespace {

namespace fs = std::filesystem;

fs::path ScratchDir() {
  static const fs::path dir = [] {
    fs::path path = fs::temp_directory_path() / ("woc-cache-bench-" + std::to_string(::getpid()));
    fs::create_directories(path);
    return path;
  }();
  return dir;
}

FeatureSet MakeSet(int rows, int dimension) {
  FeatureSet set;
  set.identity = {"caffenet", std::string(64, 'a'), "relu7", "benchmark", dimension};
  set.class_names = {"forklift", "human", "pallet"};
  set.features.create(rows, dimension, CV_32F);
  cv::RNG rng(1);
  rng.fill(set.features, cv::RNG::NORMAL, 0, 1);
  set.features = cv::max(set.features, 0.0f);
  for (int i = 0; i < rows; ++i) {
    FeatureRow row;
    row.id = "train/class/image_" + std::to_string(i) + ".png";
    row.path = row.id;
    row.label = i % 3;
    row.split = i % 3 == 0 ? "test" : "train";
    row.sha256 = std::string(64, static_cast<char>('a' + i % 6));
    set.rows.push_back(std::move(row));
  }
  return set;
}

std::string RawBytes(const FeatureSet& set) {
  return std::string(reinterpret_cast<const char*>(set.features.data),
                     set.features.total() * sizeof(float));
}

void SetRates(benchmark::State& state, const FeatureSet& set, const fs::path& file) {
  const int64_t rows = static_cast<int64_t>(set.size());
  state.SetItemsProcessed(state.iterations() * rows);  // items/s = rows/s.
  state.SetBytesProcessed(state.iterations() * rows * set.features.cols *
                          static_cast<int64_t>(sizeof(float)));
  state.counters["file_MB"] = static_cast<double>(fs::file_size(file)) / 1e6;
}

void BM_Hdf5Write(benchmark::State& state) {
  const FeatureSet set =
      MakeSet(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
  FeatureCacheWriteOptions options;
  options.deflate_level = static_cast<int>(state.range(2));
  const fs::path file = ScratchDir() / "write.h5";
  for (auto _ : state) WriteFeatureCache(file, set, options);
  SetRates(state, set, file);
}

void BM_BinaryWrite(benchmark::State& state) {
  const FeatureSet set =
      MakeSet(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
  const std::string bytes = RawBytes(set);
  const fs::path file = ScratchDir() / "write.bin";
  for (auto _ : state) WriteFileAtomically(file, bytes);
  SetRates(state, set, file);
}

void BM_Hdf5Read(benchmark::State& state) {
  const FeatureSet set =
      MakeSet(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
  FeatureCacheWriteOptions options;
  options.deflate_level = static_cast<int>(state.range(2));
  const fs::path file = ScratchDir() / "read.h5";
  WriteFeatureCache(file, set, options);
  for (auto _ : state) benchmark::DoNotOptimize(LoadFeatureCache(file));
  SetRates(state, set, file);
}

void BM_BinaryRead(benchmark::State& state) {
  const FeatureSet set =
      MakeSet(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
  const fs::path file = ScratchDir() / "read.bin";
  WriteFileAtomically(file, RawBytes(set));
  std::vector<char> buffer;
  for (auto _ : state) {
    // Read into a buffer of the file's size, as a loader of a raw float file would.
    std::FILE* in = std::fopen(file.c_str(), "rb");
    buffer.resize(fs::file_size(file));
    const size_t read = std::fread(buffer.data(), 1, buffer.size(), in);
    std::fclose(in);
    benchmark::DoNotOptimize(read);
    benchmark::DoNotOptimize(buffer.data());
  }
  SetRates(state, set, file);
}

// rows, dimension, deflate level (the binary baselines ignore the level).
void Cases(benchmark::internal::Benchmark* benchmark) {
  for (const auto& size : {std::pair{720, 4096}, std::pair{20000, 512}}) {
    for (int level : {0, 1, 4}) benchmark->Args({size.first, size.second, level});
  }
  benchmark->Unit(benchmark::kMillisecond)->UseRealTime();
}

BENCHMARK(BM_BinaryWrite)->Apply(Cases);
BENCHMARK(BM_Hdf5Write)->Apply(Cases);
BENCHMARK(BM_BinaryRead)->Apply(Cases);
BENCHMARK(BM_Hdf5Read)->Apply(Cases);

// Each HDF5 case against the binary case of the same arguments, in the order of their names.
void PrintRatios(const bench::RunRecorder& runs) {
  std::printf("\nHDF5 relative to the plain binary file (time ratio; > 1 = HDF5 slower)\n");
  for (const std::string& name : runs.Names()) {
    for (const char* kind : {"Write", "Read"}) {
      const std::string prefix = std::string("BM_Hdf5") + kind + "/";
      if (name.rfind(prefix, 0) != 0) continue;
      const std::string args = name.substr(prefix.size());
      const std::string baseline = std::string("BM_Binary") + kind + "/" + args;
      const std::optional<double> ratio = runs.Ratio(name, baseline);
      if (!ratio) continue;
      std::printf("  %-5s %-22s time x%.2f   file %.1f MB vs %.1f MB\n",
                  kind,
                  args.c_str(),
                  *ratio,
                  runs.Counter(name, "file_MB").value_or(0.0),
                  runs.Counter(baseline, "file_MB").value_or(0.0));
    }
  }
}

}  // namespace
}  // namespace woc

int main(int argc, char** argv) {
  const int status = woc::bench::RunBenchmarks(argc, argv, woc::PrintRatios);
  std::error_code error;
  std::filesystem::remove_all(woc::ScratchDir(), error);
  return status;
}
