#include "woc/runtime/base/file_reading.h"

#include <chrono>
#include <filesystem>
#include <fstream>
#include <future>
#include <gtest/gtest.h>
#include <random>
#include <string>
#include <sys/stat.h>
#include <vector>

#include "error_message.h"
#include "test_support.h"

#include "woc/runtime/base/error.h"

namespace woc {
namespace {

TEST(FileReadingTest, ReadsEveryByte) {
  testing::TemporaryDirectory dir;
  std::string bytes;
  for (int i = 0; i < 200000; ++i) bytes.push_back(static_cast<char>(i * 7));
  testing::WriteTextFile(dir / "blob.bin", bytes);
  EXPECT_EQ(ReadFile(dir / "blob.bin"), bytes);
  testing::WriteTextFile(dir / "empty", "");
  EXPECT_EQ(ReadFile(dir / "empty"), "");
}

TEST(FileReadingTest, RefusesAFileAboveTheLimitBeforeReadingIt) {
  testing::TemporaryDirectory dir;
  testing::WriteTextFile(dir / "big.json", std::string(1001, 'x'));
  EXPECT_EQ(ReadFile(dir / "big.json", 1001).size(), 1001u);
  const std::string message = testing::ErrorMessage([&] { ReadFile(dir / "big.json", 1000); });
  EXPECT_NE(message.find("big.json"), std::string::npos) << message;
  EXPECT_NE(message.find("expected a file of at most 1000 bytes, found 1001 bytes"),
            std::string::npos)
      << message;
  EXPECT_THROW(ReadFile(dir / "big.json", 1000), InputError);
}

// A FIFO with no writer would block open() for ever, and one with a writer could feed bytes
// without end: it is refused at once, naming the path and what it is.
TEST(FileReadingTest, RefusesAFifoWithoutBlocking) {
  testing::TemporaryDirectory dir;
  const std::filesystem::path fifo = dir / "stream";
  ASSERT_EQ(mkfifo(fifo.c_str(), 0600), 0);
  auto read = std::async(std::launch::async,
                         [&] { return testing::ErrorMessage([&] { ReadFile(fifo, 1000); }); });
  auto lines = std::async(std::launch::async,
                          [&] { return testing::ErrorMessage([&] { LineReader reader(fifo); }); });
  const bool ended = read.wait_for(std::chrono::seconds(10)) == std::future_status::ready &&
                     lines.wait_for(std::chrono::seconds(10)) == std::future_status::ready;
  if (!ended) {
    // Unblock the readers so that the test fails instead of hanging.
    std::ofstream writer(fifo);
    FAIL() << "reading a FIFO blocked";
  }
  for (const std::string& message : {read.get(), lines.get()}) {
    EXPECT_NE(message.find(fifo.string() + ": is a FIFO; expected a regular file"),
              std::string::npos)
        << message;
  }
  EXPECT_THROW(ReadFile(fifo), IoError);
  EXPECT_THROW(RequireRegularInputFile(fifo, "--groups"), IoError);
  const std::string named =
      testing::ErrorMessage([&] { RequireRegularInputFile(fifo, "--groups"); });
  EXPECT_NE(named.find("--groups: is a FIFO"), std::string::npos) << named;
}

TEST(FileReadingTest, RefusesDevices) {
  for (const char* device : {"/dev/zero", "/dev/null"}) {
    if (!std::filesystem::exists(device)) continue;
    const std::string message = testing::ErrorMessage([&] { ReadFile(device, 1000); });
    EXPECT_NE(message.find(std::string(device) + ": is a character device; expected a regular "
                                                 "file"),
              std::string::npos)
        << message;
    EXPECT_THROW(LineReader reader(device), IoError);
  }
}

// A /proc file says it is empty and holds more: the cap holds while reading, and no more than
// the cap plus one byte is read.
TEST(FileReadingTest, StopsAtTheLimitWhenTheSizeLies) {
  const std::filesystem::path status = "/proc/self/status";
  if (!std::filesystem::exists(status)) GTEST_SKIP() << "no /proc on this system";
  ASSERT_EQ(std::filesystem::file_size(status), 0u);
  const std::string whole = ReadFile(status);
  ASSERT_GT(whole.size(), 100u);
  const std::string message = testing::ErrorMessage([&] { ReadFile(status, 100); });
  EXPECT_NE(message.find("expected a file of at most 100 bytes, found more than that"),
            std::string::npos)
      << message;
  EXPECT_EQ(ReadFile(status, static_cast<int64_t>(whole.size()) + 1000).substr(0, 5), "Name:");
}

std::vector<std::string> AllLines(const std::filesystem::path& path, int64_t max_line_bytes) {
  LineReader reader(path, max_line_bytes);
  std::vector<std::string> lines;
  std::string line;
  while (reader.Next(line)) {
    lines.push_back(line);
    EXPECT_EQ(reader.line_number(), static_cast<int64_t>(lines.size()));
  }
  return lines;
}

TEST(FileReadingTest, ReadsLinesWithOrWithoutAFinalNewline) {
  testing::TemporaryDirectory dir;
  testing::WriteTextFile(dir / "a.txt", "one\r\ntwo\n\nthree");
  EXPECT_EQ(AllLines(dir / "a.txt", 100), (std::vector<std::string>{"one", "two", "", "three"}));
  testing::WriteTextFile(dir / "b.txt", "one\n");
  EXPECT_EQ(AllLines(dir / "b.txt", 100), (std::vector<std::string>{"one"}));
  testing::WriteTextFile(dir / "empty.txt", "");
  EXPECT_TRUE(AllLines(dir / "empty.txt", 100).empty());
}

// A line beyond the bound is refused with its number, however long the rest of the file is;
// memory stays near the bound (the reader never holds the whole line).
TEST(FileReadingTest, RefusesALongLineNamingItsNumber) {
  testing::TemporaryDirectory dir;
  testing::WriteTextFile(dir / "long.txt", "short\n" + std::string(300000, 'x') + "\nafter\n");
  const std::string message = testing::ErrorMessage([&] { AllLines(dir / "long.txt", 1000); });
  EXPECT_NE(message.find("long.txt:2: expected a line of at most 1000 bytes"), std::string::npos)
      << message;
  EXPECT_EQ(AllLines(dir / "long.txt", 300000).size(), 3u);
  testing::WriteTextFile(dir / "exact.txt", std::string(1000, 'y'));
  EXPECT_EQ(AllLines(dir / "exact.txt", 1000).size(), 1u);
  EXPECT_THROW(AllLines(dir / "exact.txt", 999), InputError);
}

TEST(FileReadingTest, LineReaderRefusesAFileAboveItsCapFromItsSize) {
  testing::TemporaryDirectory dir;
  testing::WriteTextFile(dir / "big.txt", std::string(5000, '\n'));
  const std::string message =
      testing::ErrorMessage([&] { LineReader reader(dir / "big.txt", 100, 4000); });
  EXPECT_NE(message.find("expected a file of at most 4000 bytes, found 5000 bytes"),
            std::string::npos)
      << message;
}

// Property: on any text, the lines are those of splitting at '\n' (the last one kept when it is
// not empty) with one '\r' dropped from each end, across chunk boundaries too.
TEST(FileReadingTest, LinesMatchASplitOfTheTextOnRandomInput) {
  testing::TemporaryDirectory dir;
  std::mt19937 random(7);
  for (int round = 0; round < 60; ++round) {
    std::string text;
    const int length = static_cast<int>(random() % 200000);
    const char alphabet[] = {'a', 'b', '\n', '\r', ' ', '\0'};
    const int newline_odds = 2 + static_cast<int>(random() % 5000);
    for (int i = 0; i < length; ++i) {
      text.push_back(static_cast<int>(random() % newline_odds) == 0
                         ? '\n'
                         : alphabet[random() % sizeof(alphabet)]);
    }
    std::vector<std::string> expected;
    size_t start = 0;
    while (start < text.size()) {
      size_t end = text.find('\n', start);
      if (end == std::string::npos) end = text.size();
      std::string line = text.substr(start, end - start);
      if (!line.empty() && line.back() == '\r') line.pop_back();
      expected.push_back(line);
      start = end + 1;
    }
    testing::WriteTextFile(dir / "random.txt", text);
    EXPECT_EQ(AllLines(dir / "random.txt", 1 << 20), expected) << "round " << round;
  }
}

TEST(FileReadingTest, SaysWhatIsWrongWithThePath) {
  testing::TemporaryDirectory dir;
  std::filesystem::create_directories(dir / "folder");
  const std::string folder = testing::ErrorMessage([&] { ReadFile(dir / "folder"); });
  EXPECT_NE(folder.find("folder: is a folder; expected a file"), std::string::npos) << folder;
  const std::string absent = testing::ErrorMessage([&] { ReadFile(dir / "absent"); });
  EXPECT_NE(absent.find("absent: cannot open file"), std::string::npos) << absent;
  EXPECT_THROW(ReadFile(dir / "absent"), IoError);
}

}  // namespace
}  // namespace woc
