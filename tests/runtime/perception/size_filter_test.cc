#include "woc/runtime/perception/size_filter.h"

#include <algorithm>
#include <gtest/gtest.h>

#include "test_support.h"

#include "woc/runtime/base/error.h"

namespace woc {
namespace {

using Classes = std::vector<std::string>;

TEST(SizeFilterTest, PaperTableBordersAreInclusive) {
  const SizeTable table = SizeTable::PaperTable();
  // Forklift 1.0-4.0 x 1.0-3.0.
  EXPECT_EQ(table.CandidateClasses(1.0, 1.0), Classes{"forklift"});
  EXPECT_EQ(table.CandidateClasses(4.0, 3.0), Classes{"forklift"});
  EXPECT_EQ(table.CandidateClasses(4.01, 2.0), Classes{});
  EXPECT_EQ(table.CandidateClasses(2.0, 3.01), Classes{});
  EXPECT_EQ(table.CandidateClasses(0.99, 2.0), Classes{});
  // Pallet 0.75-1.25 x 0.12-0.9.
  EXPECT_EQ(table.CandidateClasses(0.75, 0.12), Classes{"pallet"});
  EXPECT_EQ(table.CandidateClasses(1.25, 0.9), Classes{"pallet"});
  EXPECT_EQ(table.CandidateClasses(0.74, 0.5), Classes{});
  EXPECT_EQ(table.CandidateClasses(1.0, 0.11), Classes{});
  EXPECT_EQ(table.CandidateClasses(1.0, 0.91), Classes{});
  // Human 0.2-0.7 x 1.4-2.1.
  EXPECT_EQ(table.CandidateClasses(0.2, 1.4), Classes{"human"});
  EXPECT_EQ(table.CandidateClasses(0.7, 2.1), Classes{"human"});
  EXPECT_EQ(table.CandidateClasses(0.19, 1.8), Classes{});
  EXPECT_EQ(table.CandidateClasses(0.5, 2.11), Classes{});
  // Pallet and forklift overlap in width 1.0-1.25 but not in height.
  EXPECT_EQ(table.CandidateClasses(1.1, 0.95), Classes{});
  EXPECT_EQ(table.CandidateClasses(1.1, 1.0), Classes{"forklift"});
}

// A JSON object has no order, so the table comes back sorted by class name (size_filter.h) with
// every bound of every class as it was.
TEST(SizeFilterTest, JsonRoundTripKeepsEveryBoundInClassNameOrder) {
  const SizeTable table = SizeTable::PaperTable();
  const SizeTable copy = SizeTable::FromJson(table.ToJson(), "test");
  std::vector<SizeRange> expected = table.ranges();
  std::sort(expected.begin(), expected.end(), [](const SizeRange& a, const SizeRange& b) {
    return a.class_name < b.class_name;
  });
  ASSERT_EQ(copy.ranges().size(), expected.size());
  for (size_t i = 0; i < expected.size(); ++i) {
    const SizeRange& range = expected[i];
    const SizeRange& other = copy.ranges()[i];
    EXPECT_EQ(other.class_name, range.class_name) << "entry " << i;
    EXPECT_EQ(other.min_width_m, range.min_width_m) << range.class_name;
    EXPECT_EQ(other.max_width_m, range.max_width_m) << range.class_name;
    EXPECT_EQ(other.min_height_m, range.min_height_m) << range.class_name;
    EXPECT_EQ(other.max_height_m, range.max_height_m) << range.class_name;
  }
  // Read back again, nothing moves.
  const SizeTable again = SizeTable::FromJson(copy.ToJson(), "test");
  ASSERT_EQ(again.ranges().size(), copy.ranges().size());
  for (size_t i = 0; i < copy.ranges().size(); ++i) {
    EXPECT_EQ(again.ranges()[i].class_name, copy.ranges()[i].class_name);
  }
}

TEST(SizeFilterTest, BadTablesNameFileAndClass) {
  testing::TemporaryDirectory dir;
  const auto path = dir / "sizes.json";
  const std::vector<std::pair<std::string, std::string>> cases = {
      {R"({"pallet": {"width_m": [1.2, 0.7], "height_m": [0.1, 0.9]}})", "pallet"},
      {R"({"pallet": {"width_m": [0.7], "height_m": [0.1, 0.9]}})", "width_m"},
      {R"({"human": {"width_m": [0.2, 0.7]}})", "human"},
      {R"({"human": {"width_m": [-1, 0.7], "height_m": [1, 2]}})", "human"},
      {R"([1, 2])", "sizes.json"},
      {R"({"a": )", "not valid JSON"},
      // Regression: nlohmann throws out_of_range (not parse_error) for this.
      {R"({"pallet": {"width_m": [1e999, 2], "height_m": [0.1, 0.9]}})", "not valid JSON"},
  };
  for (const auto& [content, expected] : cases) {
    testing::WriteTextFile(path, content);
    try {
      LoadSizeTable(path);
      ADD_FAILURE() << "no error for " << content;
    } catch (const InputError& error) {
      const std::string what = error.what();
      EXPECT_NE(what.find("sizes.json"), std::string::npos) << what;
      EXPECT_NE(what.find(expected), std::string::npos) << what;
    }
  }
  EXPECT_THROW(LoadSizeTable(dir / "absent.json"), IoError);
}

TEST(SizeFilterTest, ParsesTextLikeTheFile) {
  const SizeTable table =
      ParseSizeTable(R"({"cart": {"width_m": [0.5, 1], "height_m": [0.2, 0.4]}})", "t.json");
  ASSERT_EQ(table.ranges().size(), 1u);
  EXPECT_EQ(table.ranges()[0].class_name, "cart");
  EXPECT_EQ(table.ranges()[0].max_height_m, 0.4);
  try {
    ParseSizeTable(R"({"cart": {"width_m": [1, 0.5], "height_m": [0.2, 0.4]}})", "t.json");
    ADD_FAILURE() << "no error for min > max";
  } catch (const InputError& error) {
    EXPECT_EQ(error.context().file, "t.json");
    EXPECT_EQ(error.context().record, "class 'cart'");
  }
}

}  // namespace
}  // namespace woc
