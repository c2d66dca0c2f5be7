#include "woc/internal/parallel.h"

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <gtest/gtest.h>
#include <mutex>
#include <set>
#include <stdexcept>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/threading.h"

namespace woc::internal {
namespace {

// Holds every caller until `parties` of them are inside at once: a body that passes it proves
// that many threads ran bodies at the same time. A loop that used fewer threads would never let
// anyone through, so the wait gives up (and says so) instead of hanging the test.
class Rendezvous {
 public:
  explicit Rendezvous(int parties) : parties_(parties) {}

  // False when the others did not all arrive.
  bool ArriveAndWait() {
    std::unique_lock<std::mutex> lock(mutex_);
    ++arrived_;
    all_here_.notify_all();
    return all_here_.wait_for(lock, std::chrono::seconds(60), [&] { return arrived_ >= parties_; });
  }

 private:
  const int parties_;
  int arrived_ = 0;
  std::mutex mutex_;
  std::condition_variable all_here_;
};

// A one-shot event with a deadline, like Rendezvous.
class Event {
 public:
  void Set() {
    std::lock_guard<std::mutex> lock(mutex_);
    set_ = true;
    changed_.notify_all();
  }
  bool Wait() {
    std::unique_lock<std::mutex> lock(mutex_);
    return changed_.wait_for(lock, std::chrono::seconds(60), [&] { return set_; });
  }

 private:
  bool set_ = false;
  std::mutex mutex_;
  std::condition_variable changed_;
};

// Sets `ended` when the calling thread ends. A loop thread ends only after its worker has
// caught its body's exception and stopped the loop, so a body on another thread that waits for
// this event knows the stop has happened.
void SetWhenThisThreadEnds(Event& ended) {
  struct SetOnExit {
    Event* event = nullptr;
    ~SetOnExit() {
      if (event != nullptr) event->Set();
    }
  };
  thread_local SetOnExit on_exit;
  on_exit.event = &ended;
}

class EveryIndexOnceTest : public ::testing::TestWithParam<std::tuple<int, size_t>> {};

TEST_P(EveryIndexOnceTest, RunsEachIndexExactlyOnceOnAtMostThatManyThreads) {
  const auto [threads, count] = GetParam();
  std::vector<std::atomic<int>> runs(count);
  std::mutex ids_mutex;
  std::set<std::thread::id> ids;
  ParallelFor(count, threads, [&](size_t i) {
    runs[i].fetch_add(1);
    std::lock_guard<std::mutex> lock(ids_mutex);
    ids.insert(std::this_thread::get_id());
  });
  for (size_t i = 0; i < count; ++i) EXPECT_EQ(runs[i].load(), 1) << "index " << i;
  EXPECT_LE(ids.size(), std::min(static_cast<size_t>(threads), count));
  if (threads == 1 && count > 0) {
    EXPECT_EQ(ids, std::set<std::thread::id>{std::this_thread::get_id()})
        << "one thread means the calling thread";
  }
}

INSTANTIATE_TEST_SUITE_P(ThreadsAndCounts,
                         EveryIndexOnceTest,
                         ::testing::Combine(::testing::Values(1, 2, 8),
                                            ::testing::Values(size_t{0}, size_t{1}, size_t{1000})),
                         [](const auto& info) {
                           return "threads" + std::to_string(std::get<0>(info.param)) + "_count" +
                                  std::to_string(std::get<1>(info.param));
                         });

TEST(ParallelForTest, RunsTheRequestedThreadsAtOnce) {
  Rendezvous rendezvous(8);
  std::atomic<int> passed{0};
  ParallelFor(8, 8, [&](size_t) {
    if (rendezvous.ArriveAndWait()) passed.fetch_add(1);
  });
  EXPECT_EQ(passed.load(), 8) << "8 threads were asked for, fewer ran bodies at once";
}

TEST(ParallelForTest, ZeroThreadsMeansAllHardwareThreads) {
  const int cores = HardwareThreadCount();
  Rendezvous rendezvous(cores);
  std::atomic<int> passed{0};
  std::mutex ids_mutex;
  std::set<std::thread::id> ids;
  // Twice as many indices as cores, so that a loop with more threads than cores could show more
  // ids than cores.
  ParallelFor(2 * static_cast<size_t>(cores), 0, [&](size_t i) {
    {
      std::lock_guard<std::mutex> lock(ids_mutex);
      ids.insert(std::this_thread::get_id());
    }
    if (i < static_cast<size_t>(cores) && rendezvous.ArriveAndWait()) passed.fetch_add(1);
  });
  EXPECT_EQ(passed.load(), cores) << "fewer than " << cores << " threads ran at once";
  EXPECT_EQ(ids.size(), static_cast<size_t>(cores));
}

TEST(ParallelForTest, NegativeThreadCountIsAnInputError) {
  bool ran = false;
  try {
    ParallelFor(10, -1, [&](size_t) { ran = true; });
    FAIL() << "no error for -1 threads";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("found -1"), std::string::npos) << error.what();
  }
  EXPECT_FALSE(ran);
}

TEST(ParallelForTest, OneThreadStopsAtTheFirstExceptionAndRethrowsIt) {
  std::vector<size_t> ran;
  try {
    ParallelFor(1000, 1, [&](size_t i) {
      ran.push_back(i);
      if (i == 3 || i == 5) throw std::runtime_error("index " + std::to_string(i));
    });
    FAIL() << "the exception was not rethrown";
  } catch (const std::runtime_error& error) {
    EXPECT_STREQ(error.what(), "index 3");
  }
  EXPECT_EQ(ran, (std::vector<size_t>{0, 1, 2, 3}));
}

TEST(ParallelForTest, AThreadWhoseBodyThrewTakesNoMoreIndices) {
  for (const int threads : {2, 8}) {
    std::mutex ran_mutex;
    std::set<std::string> ran;
    try {
      ParallelFor(1000, threads, [&](size_t i) {
        const std::string name = "index " + std::to_string(i);
        {
          std::lock_guard<std::mutex> lock(ran_mutex);
          ran.insert(name);
        }
        throw std::runtime_error(name);
      });
      FAIL() << "the exception was not rethrown with " << threads << " threads";
    } catch (const std::runtime_error& error) {
      EXPECT_EQ(ran.count(error.what()), 1u) << "rethrew " << error.what() << ", which never ran";
    }
    EXPECT_GE(ran.size(), 1u);
    EXPECT_LE(ran.size(), static_cast<size_t>(threads)) << "with " << threads << " threads";
  }
}

// Two threads: the body on the pool thread throws; the one on the calling thread waits until the
// pool thread has ended, then returns (or throws).
TEST(ParallelForTest, OtherThreadsTakeNoIndexAfterTheExceptionIsCaught) {
  const std::thread::id caller = std::this_thread::get_id();
  Event pool_thread_ended;
  std::atomic<int> ran{0};
  bool waited = false;
  EXPECT_THROW(ParallelFor(1000,
                           2,
                           [&](size_t) {
                             ran.fetch_add(1);
                             if (std::this_thread::get_id() == caller) {
                               waited = pool_thread_ended.Wait();
                               return;
                             }
                             SetWhenThisThreadEnds(pool_thread_ended);
                             throw std::runtime_error("pool thread");
                           }),
               std::runtime_error);
  EXPECT_TRUE(waited) << "the pool thread did not end";
  EXPECT_EQ(ran.load(), 2) << "the calling thread went on after the pool thread's exception";
}

TEST(ParallelForTest, TheFirstExceptionCaughtIsRethrownAndLaterOnesDropped) {
  const std::thread::id caller = std::this_thread::get_id();
  Event pool_thread_ended;
  try {
    ParallelFor(1000, 2, [&](size_t) {
      if (std::this_thread::get_id() == caller) {
        pool_thread_ended.Wait();
        throw std::runtime_error("second");
      }
      SetWhenThisThreadEnds(pool_thread_ended);
      throw std::runtime_error("first");
    });
    FAIL() << "the exception was not rethrown";
  } catch (const std::runtime_error& error) {
    EXPECT_STREQ(error.what(), "first");
  }
}

TEST(ParallelForTest, AWocErrorKeepsItsType) {
  EXPECT_THROW(ParallelFor(100,
                           2,
                           [](size_t i) {
                             if (i == 50) throw IoError("disk full", {"out.h5"});
                           }),
               IoError);
}

TEST(ParallelForTest, OneThreadStopsHandingOutIndicesOnceCancelled) {
  std::vector<size_t> ran;
  bool cancelled = false;
  ParallelFor(
      1000,
      1,
      [&](size_t i) {
        ran.push_back(i);
        if (i == 9) cancelled = true;
      },
      [&] { return cancelled; });
  ASSERT_EQ(ran.size(), 10u);
  EXPECT_EQ(ran.back(), 9u);
}

TEST(ParallelForTest, CancelledBeforeTheStartRunsNothing) {
  std::atomic<int> ran{0};
  std::atomic<int> polls{0};
  ParallelFor(
      1000,
      8,
      [&](size_t) { ran.fetch_add(1); },
      [&] {
        polls.fetch_add(1);
        return true;
      });
  EXPECT_EQ(ran.load(), 0);
  EXPECT_GE(polls.load(), 1);
}

TEST(ParallelForTest, EachThreadFinishesAtMostItsCurrentBodyAfterCancellation) {
  for (const int threads : {2, 8}) {
    std::atomic<bool> cancelled{false};
    std::atomic<int> ran{0};
    // Every body cancels: each thread polls again only after its first body, so sees it.
    ParallelFor(
        1000,
        threads,
        [&](size_t) {
          cancelled.store(true);
          ran.fetch_add(1);
        },
        [&] { return cancelled.load(); });
    EXPECT_GE(ran.load(), 1);
    EXPECT_LE(ran.load(), threads) << "with " << threads << " threads";
  }
}

TEST(ParallelForTest, AThrowingPredicateIsRethrownLikeABody) {
  std::atomic<int> ran{0};
  EXPECT_THROW(ParallelFor(
                   1000,
                   2,
                   [&](size_t) { ran.fetch_add(1); },
                   []() -> bool { throw std::logic_error("token broke"); }),
               std::logic_error);
  EXPECT_EQ(ran.load(), 0);
}

}  // namespace
}  // namespace woc::internal
