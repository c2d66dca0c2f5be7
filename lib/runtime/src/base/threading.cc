#include "woc/runtime/base/threading.h"

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <thread>

#include "woc/runtime/base/error.h"

namespace woc {

int HardwareThreadCount() {
  const unsigned count = std::thread::hardware_concurrency();
  return count == 0 ? 1 : static_cast<int>(count);
}

int ResolveThreadCount(int requested) {
  if (requested < 0) {
    throw InputError(ExpectedFound("a thread count >= 0 (0 = all cores)", std::to_string(requested)));
  }
  return requested == 0 ? HardwareThreadCount() : requested;
}

int SetLibraryThreadCount(int requested) {
  const int count = ResolveThreadCount(requested);
  cv::setNumThreads(count);
  Eigen::setNbThreads(count);
  return count;
}

}  // namespace woc
