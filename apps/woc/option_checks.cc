#include "option_checks.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/file_reading.h"
#include "woc/runtime/base/json_input.h"
#include "woc/toolkit/support/atomic_file.h"

namespace woc::cli {
namespace {

// Integer options have been through the front end's decimal check already; what is left to
// read is a finite number, which "nan", "inf" and "2x" are not.
std::optional<double> ParseNumber(const std::string& text) {
  if (!IsDecimalNumber(text)) return std::nullopt;
  char* end = nullptr;
  const double value = std::strtod(text.c_str(), &end);
  if (end != text.c_str() + text.size() || !std::isfinite(value)) return std::nullopt;
  return value;
}

CLI::Validator NumberCheck(std::function<bool(double)> accept,
                           const std::string& expected,
                           const std::string& description) {
  return Expect(
      [accept = std::move(accept)](const std::string& text) {
        const std::optional<double> value = ParseNumber(text);
        return value && accept(*value);
      },
      expected,
      description);
}

// The rule goes where `what` has its '%', else after it: "a height % m" and "in (0.2, 5)" read
// "a height in (0.2, 5) m".
std::string Named(const std::string& what, const std::string& rule) {
  if (what.empty()) return "a number " + rule;
  const size_t at = what.find('%');
  if (at == std::string::npos) return what + " " + rule;
  return what.substr(0, at) + rule + what.substr(at + 1);
}

}  // namespace

std::string DescribeValue(std::string_view text) {
  if (text.empty()) return "nothing";
  constexpr size_t kShort = 40;
  bool printable = text.size() <= kShort;
  for (const char c : text) printable = printable && c > ' ' && c < 127;
  if (printable) return std::string(text);
  return DescribeJson(nlohmann::json(std::string(text)));
}

bool IsDecimalNumber(std::string_view text) {
  size_t at = 0;
  const auto digits = [&] {
    const size_t begin = at;
    while (at < text.size() && text[at] >= '0' && text[at] <= '9') ++at;
    return at - begin;
  };
  if (at < text.size() && (text[at] == '+' || text[at] == '-')) ++at;
  size_t mantissa = digits();
  if (at < text.size() && text[at] == '.') {
    ++at;
    mantissa += digits();
  }
  if (mantissa == 0) return false;
  if (at < text.size() && (text[at] == 'e' || text[at] == 'E')) {
    ++at;
    if (at < text.size() && (text[at] == '+' || text[at] == '-')) ++at;
    if (digits() == 0) return false;
  }
  return at == text.size();
}

CLI::Validator OutputFile() {
  return CLI::Validator(
      [](const std::string& text) -> std::string {
        if (text.empty()) return ExpectedFound("a file path", "nothing");
        try {
          RequireWritableFileTarget(text, "the output file");
        } catch (const Error& error) {
          return error.what();
        }
        return {};
      },
      "");
}

CLI::Validator RegularInputFile() {
  return CLI::Validator(
      [](const std::string& text) -> std::string {
        std::error_code error;
        if (!std::filesystem::exists(text, error)) {
          return ExpectedFound("an existing file", "no file at " + text);
        }
        try {
          RequireRegularInputFile(text);
        } catch (const Error& failure) {
          return failure.what();
        }
        return {};
      },
      "");
}

CLI::Validator Expect(std::function<bool(const std::string&)> accept,
                      const std::string& expected,
                      const std::string& description) {
  return CLI::Validator(
      [accept = std::move(accept), expected](const std::string& text) -> std::string {
        if (accept(text)) return {};
        return ExpectedFound(expected, DescribeValue(text));
      },
      description);
}

CLI::Validator AtLeast(double min, const std::string& what) {
  return NumberCheck([min](double x) { return x >= min; },
                     Named(what, ">= " + NumberText(min)),
                     ">=" + NumberText(min));
}

CLI::Validator Above(double min, const std::string& what) {
  return NumberCheck([min](double x) { return x > min; },
                     Named(what, "> " + NumberText(min)),
                     ">" + NumberText(min));
}

CLI::Validator Between(double min, double max, const std::string& what) {
  return NumberCheck([min, max](double x) { return x >= min && x <= max; },
                     Named(what, "from " + NumberText(min) + " to " + NumberText(max)),
                     NumberText(min) + ".." + NumberText(max));
}

CLI::Validator Interval(double min, double max, std::string_view ends, const std::string& what) {
  WOC_CHECK(ends == "()" || ends == "(]" || ends == "[)" || ends == "[]", std::string(ends));
  const bool min_open = ends[0] == '(';
  const bool max_open = ends[1] == ')';
  const auto interval = [&](const char* comma) {
    return std::string(1, ends[0]) + NumberText(min) + comma + NumberText(max) + ends[1];
  };
  return NumberCheck(
      [=](double x) { return (min_open ? x > min : x >= min) && (max_open ? x < max : x <= max); },
      Named(what, "in " + interval(", ")),
      interval(","));
}

CLI::Validator OneOf(const std::vector<std::string>& names) {
  std::string listed;
  std::string description = "{";
  for (size_t i = 0; i < names.size(); ++i) {
    listed += (i == 0 ? "" : (i + 1 == names.size() ? " or " : ", ")) + names[i];
    description += (i == 0 ? "" : ",") + names[i];
  }
  return Expect(
      [names](const std::string& text) {
        return std::find(names.begin(), names.end(), text) != names.end();
      },
      listed,
      description + "}");
}

CLI::Validator FoldCount() {
  return NumberCheck([](double x) { return x == 0 || (x >= 2 && x <= 1000); },
                     "a fold count of 0 (no cross-validation) or 2 to 1000",
                     "0|2..1000");
}

CLI::Validator NotEmpty(const std::string& what) {
  return Expect([](const std::string& text) { return !text.empty(); }, what, "");
}

}  // namespace woc::cli
