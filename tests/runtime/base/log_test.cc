#include "woc/runtime/base/log.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <functional>
#include <future>
#include <memory>
#include <string>
#include <thread>
#include <vector>

namespace woc {
namespace {

// Restores the stderr sink and the default level after each test.
class LogTest : public ::testing::Test {
 protected:
  void TearDown() override {
    SetLogSink(nullptr);
    SetLogLevel(LogLevel::kInfo);
  }
};

// Runs `action` on its own thread; false when it has not returned within 10 s (a deadlock). The
// thread is then left behind, stuck, and the process ends with it at exit.
bool FinishesInTime(std::function<void()> action) {
  auto done = std::make_shared<std::promise<void>>();
  std::future<void> finished = done->get_future();
  std::thread([action = std::move(action), done] {
    action();
    done->set_value();
  }).detach();
  return finished.wait_for(std::chrono::seconds(10)) == std::future_status::ready;
}

TEST_F(LogTest, DropsMessagesBelowTheLevel) {
  std::vector<std::string> seen;
  SetLogSink([&](LogLevel, std::string_view message) { seen.emplace_back(message); });
  SetLogLevel(LogLevel::kWarning);
  LogInfo("quiet");
  LogWarning("loud");
  Log(LogLevel::kError, "louder");
  EXPECT_EQ(seen, (std::vector<std::string>{"loud", "louder"}));
}

// A sink that logs from inside itself (a logger that reports its own trouble) must not deadlock.
TEST_F(LogTest, ASinkMayLogItself) {
  std::vector<std::string> seen;
  SetLogSink([&](LogLevel, std::string_view message) {
    seen.emplace_back(message);
    if (message == "outer") LogWarning("inner");
  });
  ASSERT_TRUE(FinishesInTime([] { LogWarning("outer"); })) << "Log deadlocked in its sink";
  EXPECT_EQ(seen, (std::vector<std::string>{"outer", "inner"}));
}

// A sink may replace itself while it runs; the call under way finishes with the old one.
TEST_F(LogTest, ASinkMayReplaceItself) {
  std::vector<std::string> first;
  std::vector<std::string> second;
  SetLogSink([&](LogLevel, std::string_view message) {
    SetLogSink([&](LogLevel, std::string_view later) { second.emplace_back(later); });
    first.emplace_back(message);  // Still alive: the old sink outlives its own replacement.
  });
  ASSERT_TRUE(FinishesInTime([] {
    LogWarning("a");
    LogWarning("b");
  })) << "SetLogSink deadlocked inside the sink";
  EXPECT_EQ(first, std::vector<std::string>{"a"});
  EXPECT_EQ(second, std::vector<std::string>{"b"});
}

// A slow sink on one thread does not hold up the others' messages.
TEST_F(LogTest, ThreadsDeliverEveryMessageWithoutWaitingForEachOther) {
  std::atomic<int> delivered{0};
  std::atomic<bool> release{false};
  SetLogSink([&](LogLevel, std::string_view message) {
    if (message == "slow") {
      while (!release.load()) std::this_thread::yield();
    }
    ++delivered;
  });
  std::thread slow([] { LogWarning("slow"); });
  const bool others_done = FinishesInTime([] {
    std::vector<std::thread> threads;
    for (int t = 0; t < 4; ++t) {
      threads.emplace_back([] {
        for (int i = 0; i < 100; ++i) LogWarning("fast");
      });
    }
    for (std::thread& thread : threads) thread.join();
  });
  release = true;
  slow.join();
  ASSERT_TRUE(others_done) << "the other threads waited for the slow sink call";
  EXPECT_EQ(delivered.load(), 401);
}

}  // namespace
}  // namespace woc
