#include "woc/toolkit/support/atomic_file.h"

#include <gtest/gtest.h>

#include "test_support.h"
#include "woc/runtime/base/error.h"

namespace woc {
namespace {

size_t CountEntries(const std::filesystem::path& dir) {
  size_t count = 0;
  for ([[maybe_unused]] const auto& entry : std::filesystem::directory_iterator(dir)) ++count;
  return count;
}

TEST(AtomicFileTest, WritesAndReplaces) {
  testing::TemporaryDirectory dir;
  const auto target = dir / "nested/model.json";
  WriteFileAtomically(target, "first");
  EXPECT_EQ(ReadFile(target), "first");
  WriteFileAtomically(target, "second");
  EXPECT_EQ(ReadFile(target), "second");
  EXPECT_EQ(CountEntries(target.parent_path()), 1u) << "a temporary file was left behind";
}

TEST(AtomicFileTest, FailedWriteKeepsTheOldFileAndNoTemporary) {
  testing::TemporaryDirectory dir;
  const auto target = dir / "cache.h5";
  WriteFileAtomically(target, "good");
  EXPECT_THROW(WriteAtomically(target,
                               [](const std::filesystem::path& temporary) {
                                 testing::WriteTextFile(temporary, "half");
                                 throw IoError("simulated failure");
                               }),
               IoError);
  EXPECT_EQ(ReadFile(target), "good");
  EXPECT_EQ(CountEntries(dir.path()), 1u);
}

TEST(AtomicFileTest, TemporaryPathsAreUniqueAndBesideTheTarget) {
  const std::filesystem::path target = "/data/out/index.jsonl";
  const auto a = TemporaryPathFor(target);
  const auto b = TemporaryPathFor(target);
  EXPECT_NE(a, b);
  EXPECT_EQ(a.parent_path(), target.parent_path());
}

TEST(AtomicFileTest, ReadingAMissingFileNamesIt) {
  try {
    ReadFile("/nonexistent/woc/file.txt");
    FAIL() << "no error";
  } catch (const IoError& error) {
    EXPECT_NE(std::string(error.what()).find("/nonexistent/woc/file.txt"), std::string::npos);
  }
}

}  // namespace
}  // namespace woc
