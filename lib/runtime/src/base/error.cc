#include "woc/runtime/base/error.h"

#include <cmath>
#include <cstdlib>
#include <cxxabi.h>
#include <execinfo.h>
#include <memory>
#include <sstream>

namespace woc {
namespace {

constexpr int kMaxFrames = 48;

std::string ComposeWhat(const std::string& reason, const ErrorContext& context) {
  return FormatErrorLocation(context) + reason;
}

// backtrace_symbols gives "binary(mangled+0x1f) [0xaddr]"; demangle the middle part.
std::string DemangleFrame(const char* symbol) {
  std::string text(symbol);
  const auto open = text.find('(');
  const auto plus = text.find('+', open);
  if (open == std::string::npos || plus == std::string::npos || plus == open + 1) return text;
  const std::string mangled = text.substr(open + 1, plus - open - 1);
  int status = 0;
  std::unique_ptr<char, void (*)(void*)> demangled(
      abi::__cxa_demangle(mangled.c_str(), nullptr, nullptr, &status), std::free);
  if (status != 0 || !demangled) return text;
  return text.substr(0, open + 1) + demangled.get() + text.substr(plus);
}

}  // namespace

Error::Error(const std::string& reason, ErrorContext context)
    : std::runtime_error(ComposeWhat(reason, context)),
      reason_(reason),
      context_(std::move(context)),
      frames_(kMaxFrames) {
  const int count = ::backtrace(frames_.data(), kMaxFrames);
  frames_.resize(count > 0 ? static_cast<size_t>(count) : 0);
}

std::string Error::Backtrace() const {
  if (frames_.empty()) return {};
  std::unique_ptr<char*, void (*)(void*)> symbols(
      ::backtrace_symbols(frames_.data(), static_cast<int>(frames_.size())), std::free);
  if (!symbols) return {};
  std::ostringstream out;
  // Frame 0 is this constructor; start at the caller.
  for (size_t i = 1; i < frames_.size(); ++i) {
    out << "  #" << i << ' ' << DemangleFrame(symbols.get()[i]) << '\n';
  }
  return out.str();
}

std::string FormatErrorLocation(const ErrorContext& context) {
  std::string location;
  if (!context.file.empty()) {
    location += context.file;
    if (context.line > 0) location += ':' + std::to_string(context.line);
    location += ": ";
  } else if (context.line > 0) {
    location += "line " + std::to_string(context.line) + ": ";
  }
  if (!context.record.empty()) location += context.record + ": ";
  return location;
}

std::string ExpectedFound(std::string_view expected, std::string_view found) {
  std::string text = "expected ";
  text += expected;
  text += ", found ";
  text += found;
  return text;
}

std::string NumberText(double value) {
  // A count such as 2000000000 is quoted as the user typed it, not as 2e+09.
  if (std::abs(value) < 1e15 && value == std::trunc(value)) {
    return std::to_string(static_cast<int64_t>(value));
  }
  std::ostringstream text;
  text << value;
  return text.str();
}

void RequireOption(bool ok, const std::string& option, const std::string& expected, double found) {
  if (!ok) throw InputError(ExpectedFound(expected, NumberText(found)), {"", 0, option});
}

namespace internal {

void ThrowCheckFailure(const char* condition,
                       const char* file,
                       int line,
                       const std::string& message) {
  throw InternalError("internal error (a bug in woc, please report it): check '" +
                      std::string(condition) + "' failed at " + file + ":" + std::to_string(line) +
                      (message.empty() ? "" : ": " + message));
}

}  // namespace internal
}  // namespace woc
