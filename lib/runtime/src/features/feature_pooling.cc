#include "woc/runtime/features/feature_pooling.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>

#include "woc/runtime/base/error.h"

namespace woc {
namespace {

// A sample's values seen as C planes of H x W (a N x D blob is D planes of 1 x 1).
struct Planes {
  int channels = 1;
  int height = 1;
  int width = 1;
};

std::string ShapeText(const std::vector<int>& shape) {
  std::string text;
  for (const int dim : shape) text += (text.empty() ? "" : "x") + std::to_string(dim);
  return text.empty() ? "(empty)" : text;
}

// Throws InputError when `pooling` needs H and W that a blob of `shape` does not have.
Planes PlanesOf(const std::vector<int>& shape, const FeaturePooling& pooling) {
  WOC_CHECK(!shape.empty() && shape[0] > 0, "a blob has samples");
  Planes planes;
  if (shape.size() >= 2) planes.channels = shape[1];
  if (shape.size() >= 3) planes.height = shape[2];
  for (size_t i = 3; i < shape.size(); ++i) planes.width *= shape[i];
  if (pooling.kind != FeaturePooling::kPyramid) return planes;
  if (shape.size() > 4) {
    throw InputError("pooling " + ToString(pooling) + " needs a blob of N x C x H x W (or fewer "
                     "dimensions), not one of shape " + ShapeText(shape));
  }
  for (const int level : pooling.pyramid_levels) {
    if (level > std::min(planes.height, planes.width)) {
      throw InputError("pooling " + ToString(pooling) + ": level " + std::to_string(level) +
                       " cuts H and W into " + std::to_string(level) + " x " +
                       std::to_string(level) + " cells, more than a blob of shape " +
                       ShapeText(shape) + " has (" + std::to_string(planes.height) + " x " +
                       std::to_string(planes.width) + "), so a cell would be empty");
    }
  }
  return planes;
}

float PlaneMean(const float* plane, int width, int y0, int y1, int x0, int x1) {
  double sum = 0;
  for (int y = y0; y < y1; ++y) {
    for (int x = x0; x < x1; ++x) sum += plane[static_cast<size_t>(y) * width + x];
  }
  return static_cast<float>(sum / (static_cast<double>(y1 - y0) * (x1 - x0)));
}

// Writes one sample's pyramid: level, then cell row-major, then channel.
void PoolPyramid(const float* sample, const Planes& planes, const std::vector<int>& levels,
                 float* out) {
  const size_t plane_size = static_cast<size_t>(planes.height) * planes.width;
  for (const int level : levels) {
    for (int row = 0; row < level; ++row) {
      const int y0 = row * planes.height / level;
      const int y1 = (row + 1) * planes.height / level;
      for (int column = 0; column < level; ++column) {
        const int x0 = column * planes.width / level;
        const int x1 = (column + 1) * planes.width / level;
        for (int c = 0; c < planes.channels; ++c) {
          *out++ = PlaneMean(sample + c * plane_size, planes.width, y0, y1, x0, x1);
        }
      }
    }
  }
}

// The length of one pooled sample of `planes` (which PlanesOf has checked against `pooling`).
// Counted in 64 bits: a blob's channels times the pyramid's cells can exceed an int.
int64_t CountValues(const Planes& planes, const FeaturePooling& pooling) {
  const int64_t channels = planes.channels;
  switch (pooling.kind) {
    case FeaturePooling::kNone:
      return channels * planes.height * planes.width;
    case FeaturePooling::kMean:
    case FeaturePooling::kMax:
      return channels;
    case FeaturePooling::kMeanMax:
      return 2 * channels;
    case FeaturePooling::kPyramid: {
      int64_t cells = 0;
      for (const int level : pooling.pyramid_levels) cells += int64_t{level} * level;
      return channels * cells;
    }
  }
  WOC_CHECK(false, "every pooling kind has a dimension");
  return 0;
}

int DimensionOf(const Planes& planes, const FeaturePooling& pooling) {
  const int64_t values = CountValues(planes, pooling);
  if (values > std::numeric_limits<int>::max()) {
    throw InputError(ExpectedFound("a pooled feature of at most " +
                                       std::to_string(std::numeric_limits<int>::max()) + " values",
                                   std::to_string(values) + " (" + ToString(pooling) + ")"));
  }
  return static_cast<int>(values);
}

}  // namespace

int PooledDimension(const FeaturePooling& pooling, const std::vector<int>& blob_shape) {
  return DimensionOf(PlanesOf(blob_shape, pooling), pooling);
}

cv::Mat PoolBlob(const cv::Mat& blob, const FeaturePooling& pooling) {
  WOC_CHECK(blob.type() == CV_32F && blob.dims >= 1 && blob.isContinuous(),
            "network outputs are continuous CV_32F blobs");
  const std::vector<int> shape(blob.size.p, blob.size.p + blob.dims);
  const int samples = shape[0];
  // Checked once per call: the loop below runs per sample.
  const Planes planes = PlanesOf(shape, pooling);
  const int dimension = DimensionOf(planes, pooling);
  const size_t plane_size = static_cast<size_t>(planes.height) * planes.width;
  const int per_sample = static_cast<int>(planes.channels * plane_size);
  const cv::Mat flat(samples, per_sample, CV_32F, const_cast<float*>(blob.ptr<float>()));
  if (pooling.kind == FeaturePooling::kNone) return flat.clone();

  cv::Mat pooled(samples, dimension, CV_32F);
  for (int n = 0; n < samples; ++n) {
    const float* sample = flat.ptr<float>(n);
    float* out = pooled.ptr<float>(n);
    if (pooling.kind == FeaturePooling::kPyramid) {
      PoolPyramid(sample, planes, pooling.pyramid_levels, out);
      continue;
    }
    const bool mean = pooling.kind != FeaturePooling::kMax;
    const bool max = pooling.kind != FeaturePooling::kMean;
    float* max_out = pooling.kind == FeaturePooling::kMeanMax ? out + planes.channels : out;
    for (int c = 0; c < planes.channels; ++c) {
      const float* values = sample + c * plane_size;
      if (mean) {
        out[c] = PlaneMean(values, planes.width, 0, planes.height, 0, planes.width);
      }
      if (max) max_out[c] = *std::max_element(values, values + plane_size);
    }
  }
  return pooled;
}

cv::Mat L2NormalizedRows(const cv::Mat& rows) {
  WOC_CHECK(rows.type() == CV_32F, "features are CV_32F");
  cv::Mat normalized = rows.clone();
  for (int i = 0; i < normalized.rows; ++i) {
    const double norm = cv::norm(normalized.row(i), cv::NORM_L2);
    if (norm > 0) normalized.row(i) *= 1.0 / norm;
  }
  return normalized;
}

cv::Mat ConcatenateParts(const std::vector<cv::Mat>& parts) {
  WOC_CHECK(!parts.empty(), "a recipe has parts");
  for (const cv::Mat& part : parts) {
    WOC_CHECK(part.type() == CV_32F && part.rows == parts.front().rows,
              "the parts of a recipe are CV_32F with one row per crop");
  }
  if (parts.size() == 1) return parts.front();
  cv::Mat joined;
  cv::hconcat(parts, joined);
  return joined;
}

}  // namespace woc
