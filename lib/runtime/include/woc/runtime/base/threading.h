// Thread count for the numeric libraries woc uses (OpenCV's parallel loops, Eigen).
#pragma once

namespace woc {

// The number of hardware threads, at least 1.
int HardwareThreadCount();

// Turns a requested thread count into an effective one: 0 means all hardware threads.
// Throws InputError for negative values.
int ResolveThreadCount(int requested);

// Sets the thread count of OpenCV's parallel loops for this process, and Eigen's where Eigen is
// built with OpenMP (woc builds it without, so Eigen stays on one thread and
// Eigen::nbThreads() is 1); 0 means all hardware threads. Returns the effective count.
int SetLibraryThreadCount(int requested);

}  // namespace woc
