#include "woc/internal/parallel.h"

#include <algorithm>
#include <atomic>
#include <exception>
#include <mutex>
#include <system_error>
#include <thread>
#include <vector>

#include "woc/runtime/base/threading.h"

namespace woc::internal {
namespace {

// What the threads of one loop share.
class Loop {
 public:
  Loop(size_t count,
       const std::function<void(size_t)>& body,
       const std::function<bool()>& is_cancelled)
      : count_(count), body_(body), is_cancelled_(is_cancelled) {}

  // One thread's share: takes indices until they run out, a body throws or the loop is
  // cancelled.
  void Work() {
    while (!stop_.load()) {
      try {
        // Polled before the index is taken, so a cancelled loop hands out nothing more; stop_
        // tells the other threads without another poll.
        if (is_cancelled_ && is_cancelled_()) {
          stop_.store(true);
          return;
        }
        const size_t index = next_.fetch_add(1);
        if (index >= count_) return;
        body_(index);
      } catch (...) {
        std::lock_guard<std::mutex> lock(error_mutex_);
        if (!error_) error_ = std::current_exception();
        stop_.store(true);
        return;
      }
    }
  }

  void RethrowFirstError() const {
    if (error_) std::rethrow_exception(error_);
  }

 private:
  const size_t count_;
  const std::function<void(size_t)>& body_;
  const std::function<bool()>& is_cancelled_;
  std::atomic<size_t> next_{0};
  std::atomic<bool> stop_{false};  // Set on the first exception or on cancellation.
  std::mutex error_mutex_;
  std::exception_ptr error_;
};

}  // namespace

void ParallelFor(size_t count,
                 int threads,
                 const std::function<void(size_t)>& body,
                 const std::function<bool()>& is_cancelled) {
  const size_t wanted =
      std::max<size_t>(1, std::min(static_cast<size_t>(ResolveThreadCount(threads)), count));
  Loop loop(count, body, is_cancelled);
  std::vector<std::thread> pool;
  pool.reserve(wanted - 1);
  for (size_t t = 1; t < wanted; ++t) {
    try {
      pool.emplace_back([&loop] { loop.Work(); });
    } catch (const std::system_error&) {
      // Out of threads (EAGAIN): fewer threads still do all the work, so this is no error.
      break;
    }
  }
  loop.Work();
  for (std::thread& thread : pool) thread.join();
  loop.RethrowFirstError();
}

}  // namespace woc::internal
