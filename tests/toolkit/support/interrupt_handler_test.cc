// What the first SIGTERM does to a step that is blocked in a system call: the call ends with
// EINTR (no SA_RESTART), and a step that goes on waiting regardless is ended after the grace
// period with the status SIGTERM gives. Each case runs in a forked child, with a deadline.
#include <cerrno>
#include <chrono>
#include <gtest/gtest.h>
#include <optional>
#include <signal.h>
#include <sys/wait.h>
#include <thread>
#include <unistd.h>

#include "woc/toolkit/support/progress.h"

namespace woc {
namespace {

constexpr int kEndedByEintr = 42;

// Forks a child that runs `step`, sends it SIGTERM after 200 ms, and returns its wait status,
// or nullopt when it has not ended within `limit` (it is then killed).
template <typename Step>
std::optional<int> StatusAfterSigterm(Step step, std::chrono::seconds limit) {
  int pipe_ends[2];
  if (::pipe(pipe_ends) != 0) return std::nullopt;
  const pid_t pid = ::fork();
  if (pid == 0) {
    InstallInterruptHandler();
    ::_exit(step(pipe_ends[0]));  // The write end stays open: the read blocks.
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  ::kill(pid, SIGTERM);
  const auto deadline = std::chrono::steady_clock::now() + limit;
  int status = 0;
  while (::waitpid(pid, &status, WNOHANG) == 0) {
    if (std::chrono::steady_clock::now() > deadline) {
      ::kill(pid, SIGKILL);
      ::waitpid(pid, &status, 0);
      ::close(pipe_ends[0]);
      ::close(pipe_ends[1]);
      return std::nullopt;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ::close(pipe_ends[0]);
  ::close(pipe_ends[1]);
  return status;
}

TEST(InterruptHandlerTest, SigtermEndsABlockingReadWithEintr) {
  const auto status = StatusAfterSigterm(
      [](int fd) {
        char byte = 0;
        const ssize_t count = ::read(fd, &byte, 1);
        return count < 0 && errno == EINTR && InterruptToken().IsCancelled() ? kEndedByEintr : 1;
      },
      std::chrono::seconds(5));
  ASSERT_TRUE(status.has_value()) << "the read went on after SIGTERM";
  ASSERT_TRUE(WIFEXITED(*status)) << "ended by signal " << WTERMSIG(*status);
  EXPECT_EQ(WEXITSTATUS(*status), kEndedByEintr);
  EXPECT_EQ(InterruptSignal(), 0) << "the test process itself was not signalled";
}

// A step that retries on EINTR (as many libraries do) and never checks the token still ends:
// the first SIGTERM is enough, with status 143.
TEST(InterruptHandlerTest, SigtermEndsAStepThatKeepsWaitingAfterTheGracePeriod) {
  const auto started = std::chrono::steady_clock::now();
  const auto status = StatusAfterSigterm(
      [](int fd) {
        char byte = 0;
        while (::read(fd, &byte, 1) < 0 && errno == EINTR) {
        }
        return 1;
      },
      std::chrono::seconds(30));
  ASSERT_TRUE(status.has_value()) << "a blocked step outlived SIGTERM by 30 s";
  ASSERT_TRUE(WIFEXITED(*status)) << "ended by signal " << WTERMSIG(*status);
  EXPECT_EQ(WEXITSTATUS(*status), 128 + SIGTERM);
  EXPECT_GE(std::chrono::steady_clock::now() - started, std::chrono::seconds(5))
      << "ended before the grace period: the step had no chance to stop cleanly";
}

}  // namespace
}  // namespace woc
