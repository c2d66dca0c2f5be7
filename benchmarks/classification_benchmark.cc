// Classification and training time of the linear SVMs.
//
//   build/benchmarks/classification_benchmark [--benchmark_filter=Predict]
//
// Per-sample classification of one 4096-d feature vector: libsvm's svm_predict on the trained
// model (about 700 support vectors, three classes: one kernel per support vector) against the
// collapsed LinearClassifier (one dot product per pair), trained on the same 720 generated rows
// with the same C; printed as a ratio after Google Benchmark's table.
//
// Training time: TrainLinearSvm on 720 x 4096 rows (4 C values x 5 folds, the case)
// with 1 and 2 threads (printed as the speed-up), and on 20,000 x 512 rows (Tiny Darknet's
// dimension) with one C and no cross-validation: 20,000 x 4096 would need 1.3 GB of libsvm nodes
// and hours per training. The training cases take minutes; filter them out with
// --benchmark_filter=Predict.
#include <benchmark/benchmark.h>
#include <libsvm/svm.h>

#include <iomanip>
#include <iostream>
#include <optional>
#include <random>
#include <string>

#include "benchmark_support.h"

#include "woc/toolkit/training/svm_training.h"

namespace woc {
namespace {

void Quiet(const char*) {}

// Three overlapping Gaussian blobs (most rows end up support vectors, as with real features).
FeatureSet Blobs(int rows, int dimension, double separation, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> normal;
  FeatureSet set;
  set.identity = {"benchmark", "", "blobs", "none", dimension};
  set.class_names = {"forklift", "pallet", "human"};
  std::vector<std::vector<float>> means(3, std::vector<float>(dimension));
  for (auto& mean : means) {
    for (float& v : mean) v = normal(rng) * static_cast<float>(separation / std::sqrt(2.0 * dimension));
  }
  set.features.create(rows, dimension, CV_32F);
  for (int r = 0; r < rows; ++r) {
    const int label = r % 3;
    for (int c = 0; c < dimension; ++c) set.features.at<float>(r, c) = means[label][c] + normal(rng);
    FeatureRow row;
    row.id = "row" + std::to_string(r);
    row.label = label;
    row.split = "train";
    set.rows.push_back(row);
  }
  return set;
}

struct PredictionModels {
  cv::Mat samples;
  std::vector<std::vector<svm_node>> sample_nodes;
  LinearClassifier collapsed;
  LinearClassifier standardized;
  std::vector<std::vector<svm_node>> train_nodes;
  std::vector<svm_node*> train_pointers;
  std::vector<double> y;
  svm_problem problem{};
  svm_model* libsvm = nullptr;
};

std::vector<svm_node> Dense(const float* values, int dimension) {
  std::vector<svm_node> nodes;
  for (int c = 0; c < dimension; ++c) nodes.push_back({c + 1, values[c]});
  nodes.push_back({-1, 0});
  return nodes;
}

// Built once: libsvm on 720 x 4096 and the same problem collapsed.
PredictionModels& Models() {
  static PredictionModels* models = [] {
    auto* m = new PredictionModels;
    svm_set_print_string_function(&Quiet);
    constexpr int kDimension = 4096;
    const FeatureSet set = Blobs(720, kDimension, 3.0, 1);
    std::vector<int> order(720);
    for (int i = 0; i < 720; ++i) order[i] = i;
    std::stable_sort(order.begin(), order.end(),
                     [&](int a, int b) { return set.rows[a].label < set.rows[b].label; });
    for (const int i : order) {
      m->train_nodes.push_back(Dense(set.features.ptr<float>(i), kDimension));
      m->y.push_back(set.rows[i].label);
    }
    for (auto& nodes : m->train_nodes) m->train_pointers.push_back(nodes.data());
    m->problem = {720, m->y.data(), m->train_pointers.data()};
    svm_parameter parameter{};
    parameter.svm_type = C_SVC;
    parameter.kernel_type = LINEAR;
    parameter.cache_size = 100;
    parameter.eps = 1e-3;
    parameter.C = 0.01;
    parameter.shrinking = 1;
    m->libsvm = svm_train(&m->problem, &parameter);
    TrainingOptions options;
    options.normalization = FeatureNormalization::kNone;
    std::vector<int> labels;
    for (const FeatureRow& row : set.rows) labels.push_back(row.label);
    m->collapsed = TrainLinearSvmAtC(set.features, labels, set.class_names, 0.01, options);
    options.normalization = FeatureNormalization::kStandardize;
    m->standardized = TrainLinearSvmAtC(set.features, labels, set.class_names, 0.01, options);
    m->samples = Blobs(64, kDimension, 3.0, 2).features;
    for (int r = 0; r < m->samples.rows; ++r) {
      m->sample_nodes.push_back(Dense(m->samples.ptr<float>(r), kDimension));
    }
    std::cout << "libsvm model: " << m->libsvm->l << " support vectors, 3 classes, "
              << kDimension << "-d\n";
    return m;
  }();
  return *models;
}

void BM_LibsvmPredict(benchmark::State& state) {
  PredictionModels& m = Models();
  size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(svm_predict(m.libsvm, m.sample_nodes[i++ % m.sample_nodes.size()].data()));
  }
  state.SetItemsProcessed(state.iterations());
}

void BM_CollapsedPredict(benchmark::State& state) {
  PredictionModels& m = Models();
  int i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(m.collapsed.Predict(m.samples.ptr<float>(i++ % m.samples.rows), 4096));
  }
  state.SetItemsProcessed(state.iterations());
}

void BM_CollapsedPredictStandardized(benchmark::State& state) {
  PredictionModels& m = Models();
  int i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(m.standardized.Predict(m.samples.ptr<float>(i++ % m.samples.rows), 4096));
  }
  state.SetItemsProcessed(state.iterations());
}

void BM_TrainCrossValidated720x4096(benchmark::State& state) {
  const FeatureSet set = Blobs(720, 4096, 3.0, 3);
  TrainingOptions options;
  options.c_grid = {1e-3, 1e-2, 1e-1, 1};
  options.folds = 5;
  options.threads = static_cast<int>(state.range(0));
  for (auto _ : state) benchmark::DoNotOptimize(TrainLinearSvm(set, options));
}

void BM_TrainOnce20000x512(benchmark::State& state) {
  const FeatureSet set = Blobs(20000, 512, 4.0, 4);
  TrainingOptions options;
  options.c_grid = {1e-2};
  options.folds = 0;
  for (auto _ : state) {
    const TrainedClassifier trained = TrainLinearSvm(set, options);
    state.counters["support_vectors"] = trained.summary.support_vectors;
  }
}

BENCHMARK(BM_LibsvmPredict)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_CollapsedPredict)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_CollapsedPredictStandardized)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_TrainCrossValidated720x4096)->Arg(1)->Arg(2)->Iterations(1)->Unit(benchmark::kSecond);
BENCHMARK(BM_TrainOnce20000x512)->Iterations(1)->Unit(benchmark::kSecond);

// "<label>: 2.61e+03 x (BM_LibsvmPredict 0.00431 s, BM_CollapsedPredict 1.65e-06 s)" when both
// ran.
void PrintRatio(const bench::RunRecorder& runs,
                const std::string& label,
                const std::string& slow,
                const std::string& fast) {
  const std::optional<double> ratio = runs.Ratio(slow, fast);
  if (!ratio) return;
  std::cout << std::setprecision(3) << label << ": " << *ratio << " x (" << slow << " "
            << *runs.Seconds(slow) << " s, " << fast << " " << *runs.Seconds(fast) << " s)\n";
}

void PrintRatios(const bench::RunRecorder& runs) {
  PrintRatio(runs,
             "collapsed model faster than svm_predict by",
             "BM_LibsvmPredict",
             "BM_CollapsedPredict");
  PrintRatio(runs,
             "collapsed model (standardising) faster than svm_predict by",
             "BM_LibsvmPredict",
             "BM_CollapsedPredictStandardized");
  PrintRatio(runs,
             "cross-validation speed-up with 2 threads",
             "BM_TrainCrossValidated720x4096/1",
             "BM_TrainCrossValidated720x4096/2");
}

}  // namespace
}  // namespace woc

int main(int argc, char** argv) { return woc::bench::RunBenchmarks(argc, argv, woc::PrintRatios); }
