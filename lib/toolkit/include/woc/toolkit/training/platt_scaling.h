// Platt scaling: a sigmoid that turns a binary SVM's decision values into probability-like
// scores (Platt 1999, in the form of Lin, Lin and Weng 2007 that libsvm uses).
#pragma once

#include <vector>

#include "woc/runtime/classification/linear_classifier.h"

namespace woc {

// Platt's sigmoid fitted to decision values with libsvm's Newton method and smoothed targets.
// WOC_CHECKs equal lengths.
PlattSigmoid FitPlattSigmoid(const std::vector<double>& decision_values,
                             const std::vector<char>& is_positive);

}  // namespace woc
