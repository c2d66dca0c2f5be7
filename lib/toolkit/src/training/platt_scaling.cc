#include "woc/toolkit/training/platt_scaling.h"

#include <cmath>

#include "woc/runtime/base/error.h"

namespace woc {

PlattSigmoid FitPlattSigmoid(const std::vector<double>& decision_values,
                             const std::vector<char>& is_positive) {
  WOC_CHECK(decision_values.size() == is_positive.size(),
            "decision values and labels differ in length");
  const size_t n = decision_values.size();
  double prior1 = 0, prior0 = 0;
  for (const char positive : is_positive) (positive ? prior1 : prior0) += 1;
  // Smoothed targets (Platt 1999) keep the fit finite on separable data.
  const double high = (prior1 + 1) / (prior1 + 2);
  const double low = 1 / (prior0 + 2);
  std::vector<double> target(n);
  for (size_t i = 0; i < n; ++i) target[i] = is_positive[i] ? high : low;

  const auto objective = [&](double a, double b) {
    double f = 0;
    for (size_t i = 0; i < n; ++i) {
      const double z = decision_values[i] * a + b;
      f += z >= 0 ? target[i] * z + std::log1p(std::exp(-z))
                  : (target[i] - 1) * z + std::log1p(std::exp(z));
    }
    return f;
  };
  constexpr int kMaxIterations = 100;
  constexpr double kMinStep = 1e-10;
  constexpr double kSigma = 1e-12;  // Keeps the Hessian strictly positive definite.
  constexpr double kEpsilon = 1e-5;
  double a = 0;
  double b = std::log((prior0 + 1) / (prior1 + 1));
  double value = objective(a, b);
  for (int iteration = 0; iteration < kMaxIterations; ++iteration) {
    double h11 = kSigma, h22 = kSigma, h21 = 0, g1 = 0, g2 = 0;
    for (size_t i = 0; i < n; ++i) {
      const double z = decision_values[i] * a + b;
      double p, q;  // p = P(positive) = 1 / (1 + exp(z)), q = 1 - p.
      if (z >= 0) {
        p = std::exp(-z) / (1 + std::exp(-z));
        q = 1 / (1 + std::exp(-z));
      } else {
        p = 1 / (1 + std::exp(z));
        q = std::exp(z) / (1 + std::exp(z));
      }
      const double d2 = p * q;
      h11 += decision_values[i] * decision_values[i] * d2;
      h22 += d2;
      h21 += decision_values[i] * d2;
      const double d1 = target[i] - p;
      g1 += decision_values[i] * d1;
      g2 += d1;
    }
    if (std::abs(g1) < kEpsilon && std::abs(g2) < kEpsilon) break;
    const double det = h11 * h22 - h21 * h21;
    const double da = -(h22 * g1 - h21 * g2) / det;
    const double db = -(-h21 * g1 + h11 * g2) / det;
    const double gd = g1 * da + g2 * db;
    double step = 1;
    while (step >= kMinStep) {
      const double new_a = a + step * da;
      const double new_b = b + step * db;
      const double new_value = objective(new_a, new_b);
      if (new_value < value + 0.0001 * step * gd) {
        a = new_a;
        b = new_b;
        value = new_value;
        break;
      }
      step /= 2;
    }
    if (step < kMinStep) break;  // The line search failed: keep the best point found.
  }
  return {a, b};
}
}  // namespace woc
