// Errors that carry context.
//
// woc separates two kinds of failure:
//  * bad input from a caller or a file (a manifest line, a depth frame, a model file, a
//    command-line value) throws one of the Error subclasses below, with the file, line or record
//    and what was expected, so the user can fix the input;
//  * a broken internal invariant is a bug: WOC_CHECK throws InternalError, which the command
//    line reports as a bug instead of blaming the input.
// Every Error records the call stack where it was made; `woc --verbose` prints it.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace woc {

// Where in the input the problem is. Every field is optional.
struct ErrorContext {
  ErrorContext(std::string file = {}, int64_t line = 0, std::string record = {})
      : file(std::move(file)), line(line), record(std::move(record)) {}

  std::string file;    // Path of the offending file.
  int64_t line;        // 1-based line number; 0 when the input is not line-based.
  std::string record;  // Record, key or element, e.g. "frame 12" or "layers[3].name".
};

// Base of all errors woc throws on purpose. what() gives "file:line: record: reason".
class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& reason, ErrorContext context = {});

  // The reason alone, without the location.
  const std::string& reason() const { return reason_; }
  const ErrorContext& context() const { return context_; }

  // The call stack where the error was constructed, one frame per line, symbolised lazily.
  std::string Backtrace() const;

 private:
  std::string reason_;
  ErrorContext context_;
  std::vector<void*> frames_;
};

// A file or a caller gave data that is wrong: malformed, out of range, inconsistent.
class InputError : public Error {
 public:
  using Error::Error;
};

// A file or a resource could not be read or written (missing, permissions, disk full, network).
class IoError : public Error {
 public:
  using Error::Error;
};

// A caller's option or argument is invalid: a value out of range, an unknown name, or options
// that cannot go together. The woc command maps it to exit status 2.
class UsageError : public Error {
 public:
  using Error::Error;
};

// The user asked a long operation to stop (Ctrl-C); finished work has been kept.
class CancelledError : public Error {
 public:
  using Error::Error;
};

// A broken invariant inside woc: a bug, never the user's fault.
class InternalError : public Error {
 public:
  using Error::Error;
};

// "file:line: record: " for the non-empty parts of a context, or "" when all are empty.
std::string FormatErrorLocation(const ErrorContext& context);

// "expected <expected>, found <found>", the phrase every input error ends with.
std::string ExpectedFound(std::string_view expected, std::string_view found);

// A number as messages quote it: whole numbers below 1e15 in full ("2000000000"), others with at
// most 6 significant digits ("0.0016", "1e-100", "1e+308").
std::string NumberText(double value);

// The check of an Options::Check(): unless `ok`, throws InputError "expected <expected>, found
// <found>" with the option's name as the record.
void RequireOption(bool ok, const std::string& option, const std::string& expected, double found);

namespace internal {
[[noreturn]] void ThrowCheckFailure(const char* condition,
                                    const char* file,
                                    int line,
                                    const std::string& message);
}  // namespace internal

}  // namespace woc

// Checks an internal invariant; on failure throws woc::InternalError naming the source line.
// Use only for conditions that input cannot violate.
#define WOC_CHECK(condition, message)                                                \
  do {                                                                               \
    if (!(condition)) {                                                              \
      ::woc::internal::ThrowCheckFailure(#condition, __FILE__, __LINE__, (message)); \
    }                                                                                \
  } while (false)
