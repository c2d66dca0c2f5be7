// Helpers shared by woc's tests: a temporary folder per test, the locations ctest passes in the
// environment, and running a child process.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace woc::testing {

// A fresh folder under the system temp dir, removed with everything in it on destruction.
class TemporaryDirectory {
 public:
  TemporaryDirectory();
  ~TemporaryDirectory();
  TemporaryDirectory(const TemporaryDirectory&) = delete;
  TemporaryDirectory& operator=(const TemporaryDirectory&) = delete;

  const std::filesystem::path& path() const { return path_; }
  std::filesystem::path operator/(const std::string& name) const { return path_ / name; }

 private:
  std::filesystem::path path_;
};

// The project's source folder (WOC_SOURCE_DIR, set by ctest).
std::filesystem::path SourceDir();

// ../shared/realdata when present, else nullopt. Tests that need it GTEST_SKIP() with
// RealDataMissingMessage().
std::optional<std::filesystem::path> RealDataDir();
std::string RealDataMissingMessage();

// The woc executable under test (WOC_BINARY, set by ctest).
std::filesystem::path WocBinary();

struct ProcessResult {
  int exit_code = -1;  // Exit status, or 128 + signal number when killed by a signal.
  std::string out;
  std::string err;
  int64_t peak_rss_kb = 0;  // The child's peak resident memory, from wait4's rusage.
};

// Runs `args` (args[0] is the program) with stdout and stderr captured, waiting for it to end.
ProcessResult RunProcess(const std::vector<std::string>& args);

// Runs the woc executable under test with `args` (without the program name), as RunProcess.
ProcessResult RunWoc(std::vector<std::string> args);

// RunProcess with the child's address space limited (RLIMIT_AS), so that a runaway allocation
// fails inside the child instead of taking the machine's memory. Under AddressSanitizer, which
// reserves terabytes of address space, no limit is set; peak_rss_kb still tells.
ProcessResult RunProcessWithMemoryLimit(const std::vector<std::string>& args,
                                        int64_t max_address_space_bytes);

// Writes `content` to `path`, creating parent folders.
void WriteTextFile(const std::filesystem::path& path, const std::string& content);

}  // namespace woc::testing
