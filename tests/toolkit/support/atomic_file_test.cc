#include "woc/toolkit/support/atomic_file.h"

#include <gtest/gtest.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include "error_message.h"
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

// The pid of a process that has exited and been reaped: no process has it until the kernel
// reuses it, which it does only after cycling through the whole pid range.
pid_t ExitedPid() {
  const pid_t child = ::fork();
  if (child == 0) ::_exit(0);
  int status = 0;
  ::waitpid(child, &status, 0);
  return child;
}

TEST(AtomicFileTest, RemovesTemporariesOfDeadProcessesOnly) {
  testing::TemporaryDirectory dir;
  const auto target = dir / "cache.h5";
  const std::string dead = std::to_string(ExitedPid());
  const std::string alive = std::to_string(::getppid());
  testing::WriteTextFile(dir / (".cache.h5.tmp-" + dead + "-0"), "killed run");
  std::filesystem::create_directory(dir / (".cache.h5.tmp-" + dead + "-3.old"));
  testing::WriteTextFile(dir / (".cache.h5.tmp-" + dead + "-3.old/weights"), "x");
  testing::WriteTextFile(dir / (".cache.h5.tmp-" + alive + "-1"), "a run still going");
  testing::WriteTextFile(dir / (".other.h5.tmp-" + dead + "-0"), "another target's");
  testing::WriteTextFile(dir / ".cache.h5.tmp-notes", "the user's");

  const std::vector<std::filesystem::path> removed = RemoveStaleTemporaries(target);
  EXPECT_EQ(removed.size(), 2u);
  EXPECT_FALSE(std::filesystem::exists(dir / (".cache.h5.tmp-" + dead + "-0")));
  EXPECT_FALSE(std::filesystem::exists(dir / (".cache.h5.tmp-" + dead + "-3.old")));
  EXPECT_TRUE(std::filesystem::exists(dir / (".cache.h5.tmp-" + alive + "-1")));
  EXPECT_TRUE(std::filesystem::exists(dir / (".other.h5.tmp-" + dead + "-0")));
  EXPECT_TRUE(std::filesystem::exists(dir / ".cache.h5.tmp-notes"));
}

TEST(AtomicFileTest, TemporariesWithTheTargetsExtensionAreTheirsToo) {
  // OpenCV's video writer needs the name to end in .avi: .annotated.avi.tmp-PID-N.avi.
  testing::TemporaryDirectory dir;
  const std::string dead = std::to_string(ExitedPid());
  testing::WriteTextFile(dir / (".annotated.avi.tmp-" + dead + "-2.avi"), "killed run");
  testing::WriteTextFile(dir / (".annotated.avi.tmp-" + dead + "-2.mp4"), "not ours");
  EXPECT_EQ(RemoveStaleTemporaries(dir / "annotated.avi").size(), 1u);
  EXPECT_FALSE(std::filesystem::exists(dir / (".annotated.avi.tmp-" + dead + "-2.avi")));
  EXPECT_TRUE(std::filesystem::exists(dir / (".annotated.avi.tmp-" + dead + "-2.mp4")));
}

TEST(AtomicFileTest, AWriteRemovesTheStaleTemporariesOfItsTarget) {
  testing::TemporaryDirectory dir;
  const auto target = dir / "summary.json";
  testing::WriteTextFile(dir / (".summary.json.tmp-" + std::to_string(ExitedPid()) + "-7"), "old");
  WriteFileAtomically(target, "{}");
  EXPECT_EQ(CountEntries(dir.path()), 1u);
}

TEST(AtomicFileTest, RefusesToReplaceWhatIsNotARegularFile) {
  testing::TemporaryDirectory dir;
  const auto regular = dir / "target.txt";
  testing::WriteTextFile(regular, "kept");
  const auto link = dir / "link.txt";
  std::filesystem::create_symlink(regular, link);
  const auto fifo = dir / "fifo";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  const auto folder = dir / "folder";
  std::filesystem::create_directory(folder);

  const std::string link_error = testing::ErrorMessage([&] { WriteFileAtomically(link, "new"); });
  EXPECT_NE(link_error.find("a symbolic link"), std::string::npos) << link_error;
  EXPECT_NE(link_error.find(link.string()), std::string::npos) << link_error;
  EXPECT_TRUE(std::filesystem::is_symlink(link));
  EXPECT_EQ(ReadFile(regular), "kept");

  const std::string fifo_error =
      testing::ErrorMessage([&] { RequireWritableFileTarget(fifo, "the --summary file"); });
  EXPECT_NE(fifo_error.find("the --summary file"), std::string::npos) << fifo_error;
  EXPECT_NE(fifo_error.find("a FIFO"), std::string::npos) << fifo_error;
  EXPECT_TRUE(std::filesystem::is_fifo(fifo));

  EXPECT_NE(testing::ErrorMessage([&] { WriteFileAtomically(folder, "x"); }).find("a folder"),
            std::string::npos);
  EXPECT_NE(testing::ErrorMessage([&] {
              RequireWritableFileTarget("/dev/null");
            }).find("a character device"),
            std::string::npos);
  EXPECT_NO_THROW(RequireWritableFileTarget(regular));
  EXPECT_NO_THROW(RequireWritableFileTarget(dir / "missing.txt"));
}

}  // namespace
}  // namespace woc
