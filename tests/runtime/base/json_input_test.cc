#include "woc/runtime/base/json_input.h"

#include <gtest/gtest.h>
#include <string>
#include <vector>

#include "error_message.h"
#include "test_support.h"

#include "woc/runtime/base/error.h"

namespace woc {
namespace {

std::string Nested(int depth, const std::string& inner = "") {
  return std::string(static_cast<size_t>(depth), '[') + inner +
         std::string(static_cast<size_t>(depth), ']');
}

TEST(JsonInputTest, ParsesDocumentsUpToTheNestingLimit) {
  EXPECT_EQ(ParseJson(R"({"a": [1, 2.5, "x"]})", {}).at("a").size(), 3u);
  const nlohmann::json deepest = ParseJson(Nested(kMaxJsonDepth, "7"), {});
  const nlohmann::json* value = &deepest;
  for (int level = 0; level < kMaxJsonDepth; ++level) value = &value->at(0);
  EXPECT_EQ(*value, 7);
}

TEST(JsonInputTest, RefusesDeeperNestingNamingTheFile) {
  for (const int depth : {kMaxJsonDepth + 1, 100000}) {
    for (const std::string& text :
         {Nested(depth), "{\"a\": " + Nested(depth) + "}", std::string(depth, '[')}) {
      const std::string message = testing::ErrorMessage([&] {
        ParseJson(text, {"deep.json", 3, "record 'x'"});
      });
      EXPECT_NE(message.find("deep.json:3: record 'x': "), std::string::npos) << message;
      EXPECT_NE(message.find("nested deeper than 64 levels"), std::string::npos) << message;
    }
  }
  // Objects count as levels too.
  std::string objects;
  for (int level = 0; level <= kMaxJsonDepth; ++level) objects += "{\"k\":";
  objects += "1" + std::string(kMaxJsonDepth + 1, '}');
  EXPECT_NE(testing::ErrorMessage([&] { ParseJson(objects, {}); }).find("nested deeper"),
            std::string::npos);
}

TEST(JsonInputTest, MalformedJsonAndHugeNumbersAreInputErrors) {
  for (const char* text : {"{\"a\": ", "", "nul", "1e999", "[1,]"}) {
    const std::string message = testing::ErrorMessage([&] { ParseJson(text, {"f.json"}); });
    EXPECT_EQ(message.rfind("f.json: not valid JSON: ", 0), 0u) << text << ": " << message;
  }
}

TEST(JsonInputTest, ParseErrorsArePrintableShortAndFreeOfTheLibrarysTags) {
  const std::string binary = "{\"a\": \"" + std::string(5000, 'x') + "\xff\xfe\x01";
  const std::string message = testing::ErrorMessage([&] { ParseJson(binary, {"b.json"}); });
  EXPECT_EQ(message.find("[json.exception"), std::string::npos) << message;
  EXPECT_LT(message.size(), 300u) << message;
  EXPECT_NO_THROW((void)nlohmann::json(message).dump()) << "not UTF-8: " << message;
  EXPECT_EQ(message.find('\x01'), std::string::npos);
}

TEST(JsonInputTest, DescriptionsAreShortPrintableAndDepthBounded) {
  EXPECT_EQ(DescribeJson(nlohmann::json(1e-100)), "1e-100");
  EXPECT_EQ(DescribeJson(ParseJson(R"({"a": [1, 2]})", {})), R"({"a": [1, 2]})");
  EXPECT_EQ(DescribeJson(ParseJson(Nested(kMaxJsonDepth), {})), "[[[...]]]");

  const std::string long_text = DescribeJson(nlohmann::json(std::string(1'000'000, 'x')));
  EXPECT_LE(long_text.size(), 60u);
  EXPECT_EQ(long_text.substr(long_text.size() - 3), "...");

  const std::string long_array = DescribeJson(nlohmann::json(std::vector<int>(100000, 1)));
  EXPECT_LE(long_array.size(), 60u);

  // Bytes that are not UTF-8 are replaced, so the description can itself go into JSON.
  const std::string binary = DescribeJson(nlohmann::json(std::string("a\xff\xfe", 3)));
  EXPECT_NO_THROW((void)nlohmann::json(binary).dump()) << binary;
  EXPECT_EQ(binary.rfind("\"a", 0), 0u) << binary;
  // A cut never splits a multi-byte character.
  std::string accents;
  for (int i = 0; i < 100; ++i) accents += "\xc3\xa9";
  EXPECT_NO_THROW((void)nlohmann::json(DescribeJson(nlohmann::json(accents), 21)).dump());
}

TEST(JsonInputTest, ReadJsonFileSaysWhatIsWrongWithThePath) {
  testing::TemporaryDirectory dir;
  testing::WriteTextFile(dir / "ok.json", R"({"x": 1})");
  EXPECT_EQ(ReadJsonFile(dir / "ok.json").at("x"), 1);
  std::filesystem::create_directories(dir / "folder.json");
  const std::string folder = testing::ErrorMessage([&] { ReadJsonFile(dir / "folder.json"); });
  EXPECT_NE(folder.find("folder.json: is a folder; expected a file"), std::string::npos) << folder;
  EXPECT_THROW(ReadJsonFile(dir / "absent.json"), IoError);
  testing::WriteTextFile(dir / "bad.json", "{");
  EXPECT_THROW(ReadJsonFile(dir / "bad.json"), InputError);
}

}  // namespace
}  // namespace woc
