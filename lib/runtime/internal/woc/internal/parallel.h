// A parallel loop over an index range, with cancellation, shared by the runtime and the toolkit.
// Internal: this header is on woc::runtime's include path inside the build tree only and is not
// installed (see ARCHITECTURE.md, "Internal support").
#pragma once

#include <cstddef>
#include <functional>

namespace woc::internal {

// Runs body(i) for each i in [0, count) on up to `threads` threads and returns when all have
// stopped.
//
// Threads: `threads` goes through ResolveThreadCount (woc/runtime/base/threading.h): 0 means all
// hardware threads, a negative count throws InputError. The loop uses min(threads, count)
// threads, at least one, and the calling thread is one of them: threads == 1 runs everything on
// the caller, and count == 0 starts nothing. If the system refuses to start a thread, the work
// runs on the threads that did start.
//
// Hand-out: the indices are handed out in increasing order from one shared counter, so each
// index runs at most once, and exactly once when nothing throws and nothing is cancelled.
// Which thread runs an index, and the order in which bodies finish, are not specified: body
// must be safe to call concurrently for different indices (each writing its own slot, say).
//
// Exceptions: a body that throws stops the loop. Its thread takes no further index; every other
// thread finishes the body it is running and takes no new index once it has seen the stop (a
// thread already past that check when the exception was caught may start one more body). After
// every thread has stopped, the first exception caught is rethrown on the calling thread; later
// ones are dropped. So with one thread nothing after the throwing index runs, and when every
// body throws, at most one body per thread runs.
//
// Cancellation: `is_cancelled`, when given, is polled before each index is handed out, from
// every thread, so it must be thread-safe and, once true, stay true (CancellationToken's
// IsCancelled is both). No index is handed out after a poll that returned true: each thread
// finishes the body it is running (a long body polls the token itself) and stops. A cancelled
// loop returns normally; the caller says what was kept, e.g. with
// CancellationToken::ThrowIfCancelled. An exception thrown by `is_cancelled` is treated like one
// thrown by a body.
void ParallelFor(size_t count,
                 int threads,
                 const std::function<void(size_t)>& body,
                 const std::function<bool()>& is_cancelled = {});

}  // namespace woc::internal
