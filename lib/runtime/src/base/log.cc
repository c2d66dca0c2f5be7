#include "woc/runtime/base/log.h"

#include <atomic>
#include <iostream>
#include <memory>
#include <mutex>
#include <string>

namespace woc {
namespace {

std::atomic<LogLevel> g_level{LogLevel::kInfo};

// The sink is held by a shared pointer that Log copies under the lock and calls outside it: a
// sink may then log itself, replace the sink, or take its time, without blocking or deadlocking
// other threads' messages; one being replaced lives until its last call returns.
std::mutex& SinkMutex() {
  static std::mutex mutex;
  return mutex;
}

std::shared_ptr<const LogSink>& Sink() {
  static std::shared_ptr<const LogSink> sink;
  return sink;
}

std::shared_ptr<const LogSink> CurrentSink() {
  std::lock_guard<std::mutex> lock(SinkMutex());
  return Sink();
}

// Whole lines on stderr even when threads log at once.
void WriteToStderr(LogLevel level, std::string_view message) {
  static std::mutex mutex;
  std::string line = level >= LogLevel::kWarning
                         ? "woc: " + std::string(ToString(level)) + ": " + std::string(message)
                         : std::string(message);
  line += '\n';
  std::lock_guard<std::mutex> lock(mutex);
  std::cerr << line;
}

}  // namespace

std::string_view ToString(LogLevel level) {
  switch (level) {
    case LogLevel::kDebug:
      return "debug";
    case LogLevel::kInfo:
      return "info";
    case LogLevel::kWarning:
      return "warning";
    case LogLevel::kError:
      return "error";
  }
  return "unknown";
}

void SetLogLevel(LogLevel level) { g_level.store(level); }

LogLevel GetLogLevel() { return g_level.load(); }

void SetLogSink(LogSink sink) {
  std::shared_ptr<const LogSink> replacement =
      sink ? std::make_shared<const LogSink>(std::move(sink)) : nullptr;
  std::lock_guard<std::mutex> lock(SinkMutex());
  Sink().swap(replacement);
  // `replacement` now holds the old sink; it is released after the lock, so a sink whose
  // destructor logs cannot deadlock here.
}

void Log(LogLevel level, std::string_view message) {
  if (static_cast<int>(level) < static_cast<int>(g_level.load())) return;
  if (const std::shared_ptr<const LogSink> sink = CurrentSink()) {
    (*sink)(level, message);
    return;
  }
  WriteToStderr(level, message);
}

}  // namespace woc
