// Generated labelled features for the training, evaluation and export tests: Gaussian blobs,
// one per class, with per-dimension scales and offsets so that standardising matters.
#pragma once

#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "woc/toolkit/features/feature_set.h"

namespace woc::testing {

struct GeneratedFeaturesOptions {
  std::vector<std::string> class_names = {"forklift", "pallet", "human"};
  int dimension = 50;
  std::vector<int> train_per_class = {60, 60, 60};
  std::vector<int> test_per_class = {40, 40, 40};
  double separation = 4.0;  // Distance between class means, in noise standard deviations.
  uint64_t seed = 7;
};

// Rows are ordered by split (train first), then class; ids are "<split>-<class>-<i>".
inline FeatureSet GeneratedFeatures(const GeneratedFeaturesOptions& options = {}) {
  std::mt19937_64 rng(options.seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  const int k = static_cast<int>(options.class_names.size());
  const int d = options.dimension;
  std::vector<std::vector<double>> means(k, std::vector<double>(d));
  for (auto& mean : means) {
    double norm = 0;
    for (double& v : mean) {
      v = normal(rng);
      norm += v * v;
    }
    // Means at distance about `separation` from each other (random directions, |m| = sep/sqrt2).
    for (double& v : mean) v *= options.separation / std::sqrt(2.0 * norm);
  }
  std::vector<double> scale(d), offset(d);
  for (int j = 0; j < d; ++j) {
    scale[j] = 0.2 + 5 * uniform(rng);
    offset[j] = 10 * normal(rng);
  }
  FeatureSet set;
  set.identity = {"generated", std::string(64, 'e'), "blobs", "none", d};
  set.class_names = options.class_names;
  std::vector<std::vector<float>> values;
  for (const std::string split : {"train", "test"}) {
    const std::vector<int>& counts = split == "train" ? options.train_per_class : options.test_per_class;
    for (int c = 0; c < k; ++c) {
      for (int i = 0; i < counts[c]; ++i) {
        std::vector<float> row(d);
        for (int j = 0; j < d; ++j) {
          row[j] = static_cast<float>((means[c][j] + normal(rng)) * scale[j] + offset[j]);
        }
        values.push_back(std::move(row));
        FeatureRow description;
        description.id = split + "-" + options.class_names[c] + "-" + std::to_string(i);
        description.path = description.id + ".png";
        description.label = c;
        description.split = split;
        description.sha256 = std::string(64, '0');
        set.rows.push_back(description);
      }
    }
  }
  set.features.create(static_cast<int>(values.size()), d, CV_32F);
  for (size_t r = 0; r < values.size(); ++r) {
    for (int j = 0; j < d; ++j) set.features.at<float>(static_cast<int>(r), j) = values[r][j];
  }
  return set;
}

// `set` with a derived "flip" row right after each row (augmentation "flip", id "<id>#flip",
// the same path, class, split, SHA-256 and group), as `woc features --augment flip` makes them;
// its features are the original's plus `noise` times a standard normal draw (seeded).
inline FeatureSet WithMirrorRows(const FeatureSet& set, double noise = 0.3, uint64_t seed = 11) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  FeatureSet out = set;
  out.rows.clear();
  out.features.create(2 * set.features.rows, set.features.cols, CV_32F);
  for (size_t i = 0; i < set.rows.size(); ++i) {
    const int r = static_cast<int>(i);
    FeatureRow mirror = set.rows[i];
    mirror.id += "#flip";
    mirror.augmentation = "flip";
    out.rows.push_back(set.rows[i]);
    out.rows.push_back(std::move(mirror));
    set.features.row(r).copyTo(out.features.row(2 * r));
    for (int j = 0; j < set.features.cols; ++j) {
      out.features.at<float>(2 * r + 1, j) =
          static_cast<float>(set.features.at<float>(r, j) + noise * normal(rng));
    }
  }
  return out;
}

}  // namespace woc::testing
