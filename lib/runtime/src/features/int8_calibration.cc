#include "woc/runtime/features/int8_calibration.h"

#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <nlohmann/json.hpp>
#include <string_view>

#include "woc/internal/json_object_reader.h"
#include "woc/runtime/base/json_input.h"
#include "woc/runtime/base/sha256.h"

namespace woc {
namespace {

// Text that names the range exactly, so that any change to a range changes the digest.
// Calibrated ranges have 4 significant digits (OneDnnNetwork::Calibrate rounds them up) and keep
// the "%.4g" text the digest always used, so caches and bundles made before still verify; any
// other value gets the shortest text that reads back as the same float.
std::string RangeText(float range) {
  char text[32];
  std::snprintf(text, sizeof(text), "%.4g", static_cast<double>(range));
  if (std::strtof(text, nullptr) == range) return text;
  const auto [end, error] = std::to_chars(text, text + sizeof(text), range);
  WOC_CHECK(error == std::errc(), "a float's shortest text fits 32 characters");
  return std::string(text, end);
}

}  // namespace

std::string CanonicalText(const Int8Calibration& calibration) {
  std::string text;
  for (const auto& [step, range] : calibration.input_ranges) {
    text += (text.empty() ? "" : " ") + step + "=" + RangeText(range);
  }
  std::string fp32;
  for (const std::string& step : calibration.fp32_steps) fp32 += (fp32.empty() ? "" : ",") + step;
  if (!fp32.empty()) text += " fp32=" + fp32;
  return text;
}

std::string Int8Digest(const Int8Calibration& calibration) {
  return Sha256Hex(CanonicalText(calibration)).substr(0, 16);
}

void CheckInt8Identity(const std::string& preprocessing,
                       const std::optional<Int8Calibration>& calibration,
                       const ErrorContext& where) {
  constexpr std::string_view kKey = " int8=";
  const size_t at = preprocessing.find(kKey);
  const std::string named =
      at == std::string::npos ? "" : preprocessing.substr(at + kKey.size(), 16);
  if (!calibration && named.empty()) return;
  if (!calibration) {
    throw InputError("the features are int8 (int8=" + named + " in their preprocessing), but "
                     "their int8 calibration is missing", where);
  }
  const std::string digest = Int8Digest(*calibration);
  if (named != digest) {
    throw InputError(ExpectedFound("features made with this int8 calibration (int8=" + digest + ")",
                                   named.empty() ? "FP32 features" : "int8=" + named),
                     where);
  }
}

std::string DescribePrecision(const std::optional<Int8Calibration>& calibration) {
  if (!calibration) return "fp32";
  const size_t steps = calibration->input_ranges.size();
  return "int8 (" + std::to_string(steps - calibration->fp32_steps.size()) + " of " +
         std::to_string(steps) + " steps, calibrated on " + std::to_string(calibration->samples) +
         " crops, digest " + Int8Digest(*calibration) + ")";
}

nlohmann::json Int8CalibrationToJson(const Int8Calibration& calibration) {
  nlohmann::json ranges = nlohmann::json::object();
  for (const auto& [step, range] : calibration.input_ranges) ranges[Utf8ForJson(step)] = range;
  nlohmann::json json = {{"samples", calibration.samples}, {"input_ranges", ranges}};
  if (!calibration.fp32_steps.empty()) {
    nlohmann::json fp32 = nlohmann::json::array();
    for (const std::string& step : calibration.fp32_steps) fp32.push_back(Utf8ForJson(step));
    json["fp32_steps"] = fp32;
  }
  if (!calibration.step_errors.empty()) {
    nlohmann::json errors = nlohmann::json::object();
    for (const auto& [step, error] : calibration.step_errors) errors[Utf8ForJson(step)] = error;
    json["step_errors"] = errors;
  }
  if (calibration.feature_error > 0) json["feature_error"] = calibration.feature_error;
  return json;
}

Int8Calibration Int8CalibrationFromJson(const nlohmann::json& value, const ErrorContext& where) {
  if (!value.is_object()) {
    throw InputError(ExpectedFound("an int8 calibration object", DescribeJson(value)), where);
  }
  const internal::ObjectReader reader(value, where);
  const auto fail = [&](const std::string& key, const std::string& expected,
                        const nlohmann::json& found) {
    reader.Fail(reader.Child(key), ExpectedFound(expected, DescribeJson(found)));
  };
  // A range (> 0) or an error (>= 0), finite and within float's range.
  const auto to_float = [&](const nlohmann::json& number, const std::string& key, bool zero_ok,
                            const std::string& expected) {
    const double x = number.is_number() ? number.get<double>() : -1.0;
    if (!(x > 0 || (zero_ok && x == 0)) || x > 3.0e38) fail(key, expected, number);
    return static_cast<float>(x);
  };
  const nlohmann::json& samples = reader.Required("samples");
  if (!samples.is_number_integer() || samples.get<int64_t>() < 0) {
    fail("samples", "a crop count >= 0", samples);
  }
  const nlohmann::json& ranges = reader.Required("input_ranges");
  if (!ranges.is_object() || ranges.empty()) {
    fail("input_ranges", "an object of step name -> range", ranges);
  }
  Int8Calibration calibration;
  calibration.samples = samples.get<int64_t>();
  for (const auto& [step, range] : ranges.items()) {
    calibration.input_ranges[step] =
        to_float(range, "input_ranges." + step, false, "a positive finite range");
  }
  if (reader.Has("fp32_steps")) {
    const nlohmann::json& fp32 = reader.Required("fp32_steps");
    if (!fp32.is_array()) fail("fp32_steps", "an array of step names", fp32);
    for (const nlohmann::json& step : fp32) {
      if (!step.is_string() || calibration.input_ranges.count(step.get<std::string>()) == 0) {
        fail("fp32_steps", "names of steps in input_ranges", step);
      }
      calibration.fp32_steps.insert(step.get<std::string>());
    }
  }
  if (reader.Has("step_errors")) {
    const nlohmann::json& errors = reader.Required("step_errors");
    if (!errors.is_object()) fail("step_errors", "an object of step name -> error", errors);
    for (const auto& [step, error] : errors.items()) {
      calibration.step_errors[step] = to_float(error, "step_errors." + step, true, "an error >= 0");
    }
  }
  if (reader.Has("feature_error")) {
    calibration.feature_error =
        to_float(reader.Required("feature_error"), "feature_error", true, "an error >= 0");
  }
  return calibration;
}

}  // namespace woc
