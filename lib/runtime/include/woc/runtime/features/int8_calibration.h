// What an int8 network needs besides its weights: the range of the values that reach each
// quantized step, measured on calibration crops (OneDnnNetwork::Calibrate). It travels with the
// features it produced: a feature cache's attribute "int8_calibration" and a model bundle's
// manifest field feature.int8_calibration hold it, and its digest is part of the features'
// identity, so a bundle trained on int8 features runs on the truck with the same ranges.
#pragma once

#include <cstdint>
#include <map>
#include <nlohmann/json_fwd.hpp>
#include <optional>
#include <set>
#include <string>

#include "woc/runtime/base/error.h"

namespace woc {

struct Int8Calibration {
  // Step name as OneDnnNetwork::Describe() gives it ("conv_2+bn_2+leaky_3") -> largest |value|
  // at its input over the calibration crops, rounded up to 4 significant digits.
  std::map<std::string, float> input_ranges;
  // Steps that stay FP32 although they could run on int8: those whose quantization alone moved
  // the features most on the calibration crops (DnnFeatureExtractor::CalibrateInt8).
  std::set<std::string> fp32_steps;
  int64_t samples = 0;  // Crops the ranges were measured on.
  // Provenance, not identity: per step, the relative error of the features when that step
  // alone ran on int8 (mean over the crops that measured it); empty when not measured.
  std::map<std::string, float> step_errors;
  // Provenance too: the same error with all the int8 steps together; 0 when not measured.
  float feature_error = 0;
};

// "conv_2+leaky_3=11.1 conv_4+leaky_5=21.62 ... fp32=conv_2+leaky_3": the steps in name order
// with their exact ranges, then the steps kept FP32; equal text means the same int8 network for
// the same weights, and ranges that differ in any bit give different text. A range of 4
// significant digits (as calibration makes them) is written "%.4g" ("11.1"), any other by its
// shortest text that reads back as the same float ("11.104").
std::string CanonicalText(const Int8Calibration& calibration);

// The first 16 hex digits of SHA-256(CanonicalText): what a feature identity names
// ("int8=<digest>" in its preprocessing text).
std::string Int8Digest(const Int8Calibration& calibration);

// Throws InputError at `where` unless a feature identity's preprocessing text names the
// calibration's digest ("int8=<digest>") exactly when there is a calibration: a cache or bundle
// whose ranges were edited, or lost, would otherwise rebuild another network than it was made by.
void CheckInt8Identity(const std::string& preprocessing,
                       const std::optional<Int8Calibration>& calibration,
                       const ErrorContext& where);

// What reports show as the features' precision: "fp32", or "int8 (11 of 14 steps, calibrated
// on 651 crops, digest 0123456789abcdef)".
std::string DescribePrecision(const std::optional<Int8Calibration>& calibration);

// {"samples": 651, "input_ranges": {"conv_2+leaky_3": 11.1, ...}, "fp32_steps": [...],
//  "step_errors": {...}, "feature_error": 0.04}; the last three may be absent (empty, or 0).
nlohmann::json Int8CalibrationToJson(const Int8Calibration& calibration);

// The inverse. Throws InputError at `where` (the key named in the record) for anything else:
// not an object, a missing key, a range that is not a positive finite number, a negative count.
Int8Calibration Int8CalibrationFromJson(const nlohmann::json& value, const ErrorContext& where);

}  // namespace woc
