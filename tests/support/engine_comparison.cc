#include "engine_comparison.h"

#include <algorithm>
#include <cmath>
#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "tiny_networks.h"

#include "woc/runtime/base/file_reading.h"
#include "woc/runtime/base/sha256.h"

namespace woc::testing {

std::vector<cv::Mat> LoadCrops(const std::filesystem::path& dir, size_t count) {
  std::vector<std::filesystem::path> paths;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    if (entry.path().extension() == ".png") paths.push_back(entry.path());
  }
  std::sort(paths.begin(), paths.end());
  if (paths.size() > count) paths.resize(count);
  std::vector<cv::Mat> crops;
  for (const auto& path : paths) {
    cv::Mat crop = cv::imread(path.string(), cv::IMREAD_COLOR);
    if (crop.empty()) {
      ADD_FAILURE() << "cannot read " << path;
      continue;
    }
    crops.push_back(crop);
  }
  return crops;
}

double MaxRelativeErrorPerSample(const cv::Mat& expected, const cv::Mat& actual) {
  EXPECT_EQ(expected.total(), actual.total());
  EXPECT_TRUE(expected.isContinuous() && actual.isContinuous());
  if (expected.total() != actual.total() || expected.total() == 0) return HUGE_VAL;
  const int samples = expected.size[0];
  const size_t per_sample = expected.total() / static_cast<size_t>(samples);
  double worst = 0;
  for (int n = 0; n < samples; ++n) {
    const float* a = expected.ptr<float>() + n * per_sample;
    const float* b = actual.ptr<float>() + n * per_sample;
    double scale = 1e-30, error = 0;
    for (size_t i = 0; i < per_sample; ++i) {
      scale = std::max(scale, std::abs(static_cast<double>(a[i])));
      error = std::max(error, std::abs(static_cast<double>(a[i]) - b[i]));
    }
    worst = std::max(worst, error / scale);
  }
  return worst;
}

ResolvedModel CaffeNetWithRandomWeights(const std::filesystem::path& models_dir) {
  ResolvedModel model;
  model.description = LoadModelDescription(models_dir / "caffenet.json");
  const ModelVariant& variant = model.description.variants.front();
  ResolvedFile config;
  config.spec = *variant.File(ModelFileRole::kConfig);
  config.path = models_dir / config.spec.file_name;
  config.content = ReadFile(config.path);
  config.sha256 = Sha256Hex(config.content);
  ResolvedFile weights;
  weights.spec = *variant.File(ModelFileRole::kWeights);
  weights.path = "(random weights)";
  weights.content = RandomCaffeNetWeights();
  weights.sha256 = Sha256Hex(weights.content);
  model.files = {config, weights};
  model.model_sha256 = ModelSha256(model.files);
  return model;
}

}  // namespace woc::testing
