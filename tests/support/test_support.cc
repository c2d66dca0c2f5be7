#include "test_support.h"

#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cstdlib>
#include <fstream>
#include <random>
#include <sstream>
#include <stdexcept>

namespace woc::testing {
namespace {

#if defined(__SANITIZE_ADDRESS__)
constexpr bool kAddressSanitizer = true;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
constexpr bool kAddressSanitizer = true;
#else
constexpr bool kAddressSanitizer = false;
#endif
#else
constexpr bool kAddressSanitizer = false;
#endif

std::string EnvOrEmpty(const char* name) {
  const char* value = std::getenv(name);
  return value == nullptr ? "" : value;
}

std::string ReadAll(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream content;
  content << in.rdbuf();
  return content.str();
}

}  // namespace

TemporaryDirectory::TemporaryDirectory() {
  static std::atomic<unsigned> counter{0};
  std::random_device random;
  const std::string name = "woc-test-" + std::to_string(::getpid()) + "-" +
                           std::to_string(counter++) + "-" + std::to_string(random() % 100000);
  path_ = std::filesystem::temp_directory_path() / name;
  std::filesystem::create_directories(path_);
}

TemporaryDirectory::~TemporaryDirectory() {
  std::error_code error;
  std::filesystem::remove_all(path_, error);
}

std::filesystem::path SourceDir() {
  const std::string dir = EnvOrEmpty("WOC_SOURCE_DIR");
  if (dir.empty()) throw std::runtime_error("WOC_SOURCE_DIR is not set: run the tests with ctest");
  return dir;
}

std::optional<std::filesystem::path> RealDataDir() {
  std::string shared = EnvOrEmpty("WOC_SHARED_DIR");
  if (shared.empty()) return std::nullopt;
  const std::filesystem::path dir = std::filesystem::path(shared) / "realdata";
  if (!std::filesystem::is_directory(dir)) return std::nullopt;
  return dir;
}

std::string RealDataMissingMessage() {
  return "real data not found at " + EnvOrEmpty("WOC_SHARED_DIR") +
         "/realdata (../shared/realdata beside the project); this test needs it and is skipped";
}

std::filesystem::path WocBinary() {
  const std::string binary = EnvOrEmpty("WOC_BINARY");
  if (binary.empty()) throw std::runtime_error("WOC_BINARY is not set: run the tests with ctest");
  return binary;
}

ProcessResult RunProcess(const std::vector<std::string>& args) {
  return RunProcessWithMemoryLimit(args, 0);
}

ProcessResult RunWoc(std::vector<std::string> args) {
  args.insert(args.begin(), WocBinary().string());
  return RunProcess(args);
}

ProcessResult RunProcessWithMemoryLimit(const std::vector<std::string>& args,
                                        int64_t max_address_space_bytes) {
  TemporaryDirectory capture;
  const std::filesystem::path out_path = capture / "stdout";
  const std::filesystem::path err_path = capture / "stderr";
  const pid_t pid = ::fork();
  if (pid < 0) throw std::runtime_error("fork failed");
  if (pid == 0) {
    if (std::freopen(out_path.c_str(), "w", stdout) == nullptr ||
        std::freopen(err_path.c_str(), "w", stderr) == nullptr) {
      ::_exit(127);
    }
    if (max_address_space_bytes > 0 && !kAddressSanitizer) {
      const rlimit limit{static_cast<rlim_t>(max_address_space_bytes),
                         static_cast<rlim_t>(max_address_space_bytes)};
      if (::setrlimit(RLIMIT_AS, &limit) != 0) ::_exit(126);
    }
    std::vector<char*> argv;
    for (const std::string& arg : args) argv.push_back(const_cast<char*>(arg.c_str()));
    argv.push_back(nullptr);
    ::execv(argv[0], argv.data());
    ::_exit(127);
  }
  int status = 0;
  rusage usage{};
  ::wait4(pid, &status, 0, &usage);
  ProcessResult result;
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  result.out = ReadAll(out_path);
  result.err = ReadAll(err_path);
  result.peak_rss_kb = usage.ru_maxrss;  // Kilobytes on Linux.
  return result;
}

void WriteTextFile(const std::filesystem::path& path, const std::string& content) {
  if (path.has_parent_path()) std::filesystem::create_directories(path.parent_path());
  std::ofstream out(path, std::ios::binary);
  out << content;
  if (!out) throw std::runtime_error("cannot write " + path.string());
}

}  // namespace woc::testing
