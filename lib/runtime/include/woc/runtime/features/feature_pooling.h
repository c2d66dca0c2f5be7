// The arithmetic of a feature recipe (model_description.h): a network blob pooled into one row
// per sample, rows scaled to unit L2 norm, parts concatenated. Pure functions on CV_32F
// matrices, so a test can check each against a hand computation.
#pragma once

#include <opencv2/core.hpp>
#include <vector>

#include "woc/runtime/features/model_description.h"

namespace woc {

// The number of values `pooling` makes of one sample of a blob of `blob_shape` (N first, e.g.
// {1, 512, 14, 14}; {N, D} counts as {N, D, 1, 1}). Throws InputError saying why when the
// pooling cannot apply: a pyramid level larger than the blob's height or width (a cell would be
// empty), or a pyramid over a blob with more than 4 dimensions.
int PooledDimension(const FeaturePooling& pooling, const std::vector<int>& blob_shape);

// Applies `pooling` to a network output (N x C x H x W, N x C x H, or N x D; continuous CV_32F)
// and returns N rows of PooledDimension() values, as model_description.h defines each pooling.
// Means are summed in double. Throws InputError as PooledDimension does.
cv::Mat PoolBlob(const cv::Mat& blob, const FeaturePooling& pooling);

// A copy of `rows` (CV_32F) with each row divided by its L2 norm; a row of zeros stays zeros.
cv::Mat L2NormalizedRows(const cv::Mat& rows);

// The parts side by side, in order: rows x (sum of cols). All parts must be CV_32F with the same
// number of rows (a broken invariant otherwise: InternalError); at least one part.
cv::Mat ConcatenateParts(const std::vector<cv::Mat>& parts);

}  // namespace woc
