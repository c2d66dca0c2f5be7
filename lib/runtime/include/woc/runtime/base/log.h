// Minimal logging for the library. The vehicle can route messages to its own logger with
// SetLogSink; by default they go to stderr.
#pragma once

#include <functional>
#include <string>
#include <string_view>

namespace woc {

enum class LogLevel { kDebug = 0, kInfo = 1, kWarning = 2, kError = 3 };

// "debug", "info", "warning", "error".
std::string_view ToString(LogLevel level);

using LogSink = std::function<void(LogLevel level, std::string_view message)>;

// Messages below this level are dropped. Default: kInfo.
void SetLogLevel(LogLevel level);
LogLevel GetLogLevel();

// Replaces the sink; an empty function restores the stderr sink. Thread-safe. A call of the old
// sink that is under way finishes with the old sink.
void SetLogSink(LogSink sink);

// Sends a message to the sink if its level is enabled. Thread-safe. The sink is called without
// any lock of woc's held, from whichever thread logs, possibly from several at once: it must be
// thread-safe itself, and it may call Log or SetLogSink (a message it logs goes to the sink
// again, so it must not do so for every message). The stderr sink writes whole lines.
void Log(LogLevel level, std::string_view message);

inline void LogDebug(std::string_view message) { Log(LogLevel::kDebug, message); }
inline void LogInfo(std::string_view message) { Log(LogLevel::kInfo, message); }
inline void LogWarning(std::string_view message) { Log(LogLevel::kWarning, message); }

}  // namespace woc
