// Utf8ForJson: any bytes become UTF-8 that nlohmann-json can write, and the bytes can be read
// back by the rule its header documents.
#include <cctype>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <vector>

#include "woc/runtime/base/json_input.h"

namespace woc {
namespace {

// The decoding rule of json_input.h, written independently of the encoder.
std::string DecodeUtf8ForJson(const std::string& text) {
  const auto hex = [](char c) { return std::isxdigit(static_cast<unsigned char>(c)) != 0; };
  std::string bytes;
  for (size_t i = 0; i < text.size(); ++i) {
    if (text[i] == '\\' && i + 1 < text.size() && text[i + 1] == '\\') {
      bytes += '\\';
      ++i;
    } else if (text[i] == '\\' && i + 3 < text.size() && text[i + 1] == 'x' && hex(text[i + 2]) &&
               hex(text[i + 3])) {
      bytes += static_cast<char>(std::stoi(text.substr(i + 2, 2), nullptr, 16));
      i += 3;
    } else {
      bytes += text[i];
    }
  }
  return bytes;
}

// What a JSON file holds: dump() throws on bytes that are not UTF-8.
std::string RoundTripThroughJson(const std::string& text) {
  return nlohmann::json::parse(nlohmann::json(text).dump()).get<std::string>();
}

TEST(Utf8ForJsonTest, KeepsValidUtf8Unchanged) {
  const std::vector<std::string> texts = {"",
                                          "plain/path.h5",
                                          "crops/human/00001_0.png",
                                          "caf\xC3\xA9 \xE2\x82\xAC \xF0\x9F\x93\xA6",
                                          "a\\b",
                                          "tab\tend\\",
                                          std::string("nul\0byte", 8)};
  for (const std::string& text : texts) {
    EXPECT_EQ(Utf8ForJson(text), text);
  }
}

TEST(Utf8ForJsonTest, WritesEachInvalidByteAsHexEscape) {
  EXPECT_EQ(Utf8ForJson("o\xFF.h5"), "o\\xFF.h5");
  EXPECT_EQ(Utf8ForJson("\x80"), "\\x80");
  EXPECT_EQ(Utf8ForJson("\xC3"), "\\xC3");                             // A lead byte cut short.
  EXPECT_EQ(Utf8ForJson("\xC0\xAF"), "\\xC0\\xAF");                    // An overlong '/'.
  EXPECT_EQ(Utf8ForJson("\xED\xA0\x80"), "\\xED\\xA0\\x80");           // A UTF-16 surrogate.
  EXPECT_EQ(Utf8ForJson("\xF4\x90\x80\x80"), "\\xF4\\x90\\x80\\x80");  // Above U+10FFFF.
  EXPECT_EQ(Utf8ForJson("\xE2\x82"), "\\xE2\\x82");
  EXPECT_EQ(Utf8ForJson("\xE2\x82\xAC\xFF"), "\xE2\x82\xAC\\xFF");
}

TEST(Utf8ForJsonTest, DoublesOnlyBackslashesThatWouldReadAsEscapes) {
  EXPECT_EQ(Utf8ForJson("\\x41"), "\\\\x41");
  EXPECT_EQ(Utf8ForJson("\\\\"), "\\\\\\");
  EXPECT_EQ(Utf8ForJson("\\\xFF"), "\\\\\\xFF");
  EXPECT_EQ(Utf8ForJson("a\\\"b"), "a\\\"b");
}

TEST(Utf8ForJsonTest, AnyBytesSurviveJsonAndDecodeBack) {
  std::mt19937 random(7);
  // Bytes weighted towards the ones that make trouble: backslash, 'x', hex digits, high bytes.
  const std::string alphabet =
      "\\xX0aF/.\x7F\x80\xBF\xC2\xC3\xA9\xE2\x82\xAC\xED\xA0\xF0\x9F\xF4\xFF";
  std::uniform_int_distribution<size_t> pick(0, alphabet.size() - 1), length(0, 12);
  std::uniform_int_distribution<int> any_byte(0, 255);
  for (int trial = 0; trial < 20000; ++trial) {
    std::string bytes;
    const size_t n = length(random);
    for (size_t i = 0; i < n; ++i) {
      bytes += trial % 2 ? alphabet[pick(random)] : static_cast<char>(any_byte(random));
    }
    const std::string text = Utf8ForJson(bytes);
    std::string stored;
    ASSERT_NO_THROW(stored = RoundTripThroughJson(text)) << "trial " << trial;
    ASSERT_EQ(DecodeUtf8ForJson(stored), bytes) << "trial " << trial << ": " << text;
  }
}

}  // namespace
}  // namespace woc
