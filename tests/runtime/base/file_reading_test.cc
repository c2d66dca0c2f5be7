#include "woc/runtime/base/file_reading.h"

#include <gtest/gtest.h>
#include <sys/stat.h>

#include <csignal>

#include <filesystem>
#include <fstream>
#include <string>
#include <thread>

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

TEST(FileReadingTest, StopsReadingAStreamAtTheLimit) {
  // A FIFO has no size to check up front: the limit must hold while reading.
  testing::TemporaryDirectory dir;
  const std::filesystem::path fifo = dir / "stream";
  ASSERT_EQ(mkfifo(fifo.c_str(), 0600), 0);
  // The reader stops early and closes its end: the writer then gets EPIPE, not a signal.
  std::signal(SIGPIPE, SIG_IGN);
  std::thread writer([&] {
    std::ofstream out(fifo, std::ios::binary);
    const std::string block(1 << 16, 'y');
    for (int i = 0; i < 8 && out; ++i) out.write(block.data(), static_cast<std::streamsize>(block.size()));
  });
  const std::string message = testing::ErrorMessage([&] { ReadFile(fifo, 100000); });
  writer.join();
  EXPECT_NE(message.find("expected a file of at most 100000 bytes, found more than that"),
            std::string::npos)
      << message;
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
