// The int8 calibration record: its canonical text and digest (part of a feature identity), its
// JSON form (caches and bundles) and the identity check that keeps the two together.
#include "woc/runtime/features/int8_calibration.h"

#include <cmath>
#include <cstdlib>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <string>

#include "woc/runtime/base/error.h"

namespace woc {
namespace {

Int8Calibration TwoSteps() {
  Int8Calibration calibration;
  calibration.input_ranges = {{"conv_4+leaky_5", 21.62f}, {"conv_2+leaky_3", 11.1f}};
  calibration.samples = 651;
  return calibration;
}

std::string ErrorOf(const nlohmann::json& value) {
  try {
    Int8CalibrationFromJson(value, {"bundle/manifest.json", 0, "feature.int8_calibration"});
  } catch (const InputError& error) {
    return error.what();
  }
  return "(accepted)";
}

TEST(Int8CalibrationTest, CanonicalTextListsStepsInNameOrderToFourDigits) {
  EXPECT_EQ(CanonicalText(TwoSteps()), "conv_2+leaky_3=11.1 conv_4+leaky_5=21.62");
  Int8Calibration other = TwoSteps();
  other.samples = 10;  // How many crops measured it does not change the network.
  EXPECT_EQ(Int8Digest(other), Int8Digest(TwoSteps()));
  other.input_ranges["conv_2+leaky_3"] = 11.2f;
  EXPECT_NE(Int8Digest(other), Int8Digest(TwoSteps()));
  EXPECT_EQ(Int8Digest(TwoSteps()).size(), 16u);
  EXPECT_EQ(DescribePrecision(std::nullopt), "fp32");
  EXPECT_EQ(DescribePrecision(TwoSteps()),
            "int8 (2 of 2 steps, calibrated on 651 crops, digest " + Int8Digest(TwoSteps()) + ")");

  // Steps kept FP32 are part of what the network is; measured errors are not.
  Int8Calibration kept = TwoSteps();
  kept.fp32_steps = {"conv_2+leaky_3"};
  EXPECT_EQ(CanonicalText(kept), "conv_2+leaky_3=11.1 conv_4+leaky_5=21.62 fp32=conv_2+leaky_3");
  EXPECT_NE(Int8Digest(kept), Int8Digest(TwoSteps()));
  EXPECT_EQ(DescribePrecision(kept).rfind("int8 (1 of 2 steps, ", 0), 0u) << DescribePrecision(kept);
  Int8Calibration measured = kept;
  measured.step_errors = {{"conv_2+leaky_3", 0.06f}};
  measured.feature_error = 0.03f;
  EXPECT_EQ(Int8Digest(measured), Int8Digest(kept));
}

// Issue 21: the digest rounded each range to 4 significant digits, so a range edited by +0.004
// kept it. Now any change shows, down to one float step, while calibrated (4-digit) ranges keep
// the text they always had.
TEST(Int8CalibrationTest, AnyChangeOfARangeChangesTheDigest) {
  for (const float moved :
       {11.104f, 11.1004f, std::nextafter(11.1f, 12.0f), std::nextafter(11.1f, 11.0f)}) {
    Int8Calibration edited = TwoSteps();
    edited.input_ranges["conv_2+leaky_3"] = moved;
    EXPECT_NE(Int8Digest(edited), Int8Digest(TwoSteps())) << moved;
    const std::string text = CanonicalText(edited);
    const std::string number = text.substr(text.find('=') + 1, text.find(' ') - text.find('=') - 1);
    EXPECT_EQ(std::strtof(number.c_str(), nullptr), moved) << text << ": the exact value";
  }
  Int8Calibration moved = TwoSteps();
  moved.input_ranges["conv_2+leaky_3"] = 11.104f;
  EXPECT_EQ(CanonicalText(moved), "conv_2+leaky_3=11.104 conv_4+leaky_5=21.62");
  // Ranges as calibration makes them (up to 4 digits) keep the "%.4g" text of older caches and
  // bundles, large and small ones too.
  Int8Calibration calibrated;
  calibrated.input_ranges = {{"a", 12340.0f}, {"b", 0.0001234f}, {"c", 3.0f}};
  EXPECT_EQ(CanonicalText(calibrated), "a=1.234e+04 b=0.0001234 c=3");
}

TEST(Int8CalibrationTest, JsonRoundTripKeepsTheDigest) {
  const nlohmann::json json = Int8CalibrationToJson(TwoSteps());
  const Int8Calibration back = Int8CalibrationFromJson(nlohmann::json::parse(json.dump()), {});
  EXPECT_EQ(back.samples, 651);
  EXPECT_EQ(CanonicalText(back), CanonicalText(TwoSteps()));
  EXPECT_FALSE(json.contains("fp32_steps"));

  Int8Calibration full = TwoSteps();
  full.fp32_steps = {"conv_4+leaky_5"};
  full.step_errors = {{"conv_2+leaky_3", 0.01f}, {"conv_4+leaky_5", 0.07f}};
  full.feature_error = 0.012f;
  const Int8Calibration again =
      Int8CalibrationFromJson(nlohmann::json::parse(Int8CalibrationToJson(full).dump()), {});
  EXPECT_EQ(again.fp32_steps, full.fp32_steps);
  EXPECT_EQ(again.step_errors, full.step_errors);
  EXPECT_FLOAT_EQ(again.feature_error, 0.012f);
  EXPECT_EQ(Int8Digest(again), Int8Digest(full));
}

TEST(Int8CalibrationTest, BadJsonIsRefusedNamingTheKey) {
  EXPECT_NE(ErrorOf(nlohmann::json::array()).find("expected an int8 calibration object"),
            std::string::npos);
  nlohmann::json json = Int8CalibrationToJson(TwoSteps());
  json["samples"] = -1;
  EXPECT_NE(ErrorOf(json).find("feature.int8_calibration.samples: expected a crop count >= 0"),
            std::string::npos) << ErrorOf(json);
  json = Int8CalibrationToJson(TwoSteps());
  json["input_ranges"] = nlohmann::json::object();
  EXPECT_NE(ErrorOf(json).find("input_ranges: expected an object of step name -> range"),
            std::string::npos) << ErrorOf(json);
  for (const nlohmann::json bad : {nlohmann::json(0), nlohmann::json(-2.5), nlohmann::json("3"),
                                   nlohmann::json(1e300)}) {
    json = Int8CalibrationToJson(TwoSteps());
    json["input_ranges"]["conv_2+leaky_3"] = bad;
    EXPECT_NE(ErrorOf(json).find("input_ranges.conv_2+leaky_3: expected a positive finite range"),
              std::string::npos) << ErrorOf(json);
    EXPECT_NE(ErrorOf(json).find("bundle/manifest.json"), std::string::npos);
  }
  json = Int8CalibrationToJson(TwoSteps());
  json["fp32_steps"] = {"conv_9+leaky_10"};
  EXPECT_NE(ErrorOf(json).find("fp32_steps: expected names of steps in input_ranges"),
            std::string::npos) << ErrorOf(json);
  json = Int8CalibrationToJson(TwoSteps());
  json["step_errors"] = {{"conv_2+leaky_3", -1}};
  EXPECT_NE(ErrorOf(json).find("step_errors.conv_2+leaky_3: expected an error >= 0"),
            std::string::npos) << ErrorOf(json);
}

TEST(Int8CalibrationTest, IdentityAndCalibrationMustAgree) {
  const std::string fp32 = "input=224x224 blob=leaky_18 pooling=spatial_mean";
  const std::string int8 = fp32 + " int8=" + Int8Digest(TwoSteps());
  EXPECT_NO_THROW(CheckInt8Identity(fp32, std::nullopt, {}));
  EXPECT_NO_THROW(CheckInt8Identity(int8, TwoSteps(), {}));
  const auto message = [](const std::string& preprocessing,
                          const std::optional<Int8Calibration>& calibration) -> std::string {
    try {
      CheckInt8Identity(preprocessing, calibration, {"cache.h5", 0, "attribute int8_calibration"});
    } catch (const InputError& error) {
      return error.what();
    }
    return "(accepted)";
  };
  EXPECT_NE(message(int8, std::nullopt).find("their int8 calibration is missing"),
            std::string::npos);
  EXPECT_NE(message(fp32, TwoSteps()).find("found FP32 features"), std::string::npos);
  Int8Calibration edited = TwoSteps();
  edited.input_ranges["conv_4+leaky_5"] = 40;
  const std::string text = message(int8, edited);
  EXPECT_NE(text.find("expected features made with this int8 calibration (int8=" +
                      Int8Digest(edited) + "), found int8=" + Int8Digest(TwoSteps())),
            std::string::npos) << text;
  EXPECT_NE(text.find("cache.h5"), std::string::npos) << text;
}

}  // namespace
}  // namespace woc
