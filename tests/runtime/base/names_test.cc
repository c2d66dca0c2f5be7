#include "woc/runtime/base/names.h"

#include <gtest/gtest.h>
#include <string>
#include <vector>

#include "error_message.h"

namespace woc {
namespace {

TEST(NamesTest, AcceptsPlainNames) {
  for (const std::string& name : std::vector<std::string>{"human",
                                                          "forklift",
                                                          "imagenet-n03384352_1",
                                                          "a.b",
                                                          "x..y",
                                                          std::string(kMaxNameLength, 'a')}) {
    EXPECT_TRUE(IsSafeName(name)) << name;
  }
}

TEST(NamesTest, RefusesAnythingThatCouldLeaveItsFolder) {
  for (const std::string& name : std::vector<std::string>{"",
                                                          ".",
                                                          "..",
                                                          "../../escaped",
                                                          "/etc",
                                                          "a/b",
                                                          "a\\b",
                                                          ".hidden",
                                                          "a b",
                                                          "tab\t",
                                                          std::string("nul\0x", 5),
                                                          "caf\xc3\xa9",
                                                          "\xff",
                                                          std::string(kMaxNameLength + 1, 'a')}) {
    EXPECT_FALSE(IsSafeName(name)) << name;
  }
}

TEST(NamesTest, TheErrorSaysWhatAndWhereAndQuotesThePrintableName) {
  const std::string message = testing::ErrorMessage([] {
    RequireSafeName("../\xff\n", "a class name", {"labels.json", 0, "frames[0].objects[1].class"});
  });
  EXPECT_NE(
      message.find(
          "labels.json: frames[0].objects[1].class: expected a class name of 1-128 characters"),
      std::string::npos)
      << message;
  EXPECT_NE(message.find("found \"../"), std::string::npos) << message;
  EXPECT_EQ(message.find('\n'), std::string::npos) << message;  // The newline is escaped.
  EXPECT_NO_THROW(RequireSafeName("pallet", "a class name", {}));
}

}  // namespace
}  // namespace woc
