#include "child_process.h"

#include <chrono>
#include <cstdio>
#include <fstream>
#include <signal.h>
#include <sstream>
#include <stdexcept>
#include <sys/resource.h>
#include <sys/wait.h>
#include <thread>
#include <unistd.h>

namespace woc::testing {
namespace {

std::string ReadAll(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream content;
  content << in.rdbuf();
  return content.str();
}

[[noreturn]] void StartChild(const std::vector<std::string>& args,
                             const ChildOptions& options,
                             const std::filesystem::path& out_path,
                             const std::filesystem::path& err_path) {
  const std::filesystem::path out = options.stdout_path.empty() ? out_path : options.stdout_path;
  if (std::freopen(out.c_str(), "w", stdout) == nullptr ||
      std::freopen(err_path.c_str(), "w", stderr) == nullptr) {
    ::_exit(127);
  }
  if (options.max_file_bytes > 0) {
    const rlimit limit{static_cast<rlim_t>(options.max_file_bytes),
                       static_cast<rlim_t>(options.max_file_bytes)};
    if (::setrlimit(RLIMIT_FSIZE, &limit) != 0) ::_exit(126);
  }
  std::vector<char*> argv;
  for (const std::string& arg : args) argv.push_back(const_cast<char*>(arg.c_str()));
  argv.push_back(nullptr);
  ::execv(argv[0], argv.data());
  ::_exit(127);
}

}  // namespace

ChildResult RunChild(const std::vector<std::string>& args, const ChildOptions& options) {
  TemporaryDirectory capture;
  const std::filesystem::path out_path = capture / "stdout";
  const std::filesystem::path err_path = capture / "stderr";
  const auto start = std::chrono::steady_clock::now();
  const pid_t pid = ::fork();
  if (pid < 0) throw std::runtime_error("fork failed");
  if (pid == 0) StartChild(args, options, out_path, err_path);
  const auto elapsed = [&] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  };
  ChildResult result;
  bool signalled = options.signal == 0;
  int status = 0;
  while (::waitpid(pid, &status, WNOHANG) == 0) {
    if (!signalled && elapsed() >= options.signal_after_seconds) {
      ::kill(pid, options.signal);
      signalled = true;
    }
    if (elapsed() >= options.deadline_seconds) {
      result.timed_out = true;
      ::kill(pid, SIGKILL);
      ::waitpid(pid, &status, 0);
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  result.seconds = elapsed();
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  result.out = options.stdout_path.empty() ? ReadAll(out_path) : std::string();
  result.err = ReadAll(err_path);
  return result;
}

ChildResult RunWocChild(std::vector<std::string> args, const ChildOptions& options) {
  args.insert(args.begin(), WocBinary().string());
  return RunChild(args, options);
}

}  // namespace woc::testing
