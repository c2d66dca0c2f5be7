#include "woc/runtime/base/names.h"

#include <algorithm>

#include "woc/runtime/base/json_input.h"

namespace woc {

bool IsSafeName(std::string_view name) {
  if (name.empty() || name.size() > kMaxNameLength || name.front() == '.') return false;
  return std::all_of(name.begin(), name.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '.' ||
           c == '_' || c == '-';
  });
}

void RequireSafeName(std::string_view name, std::string_view what, const ErrorContext& where) {
  if (IsSafeName(name)) return;
  throw InputError(ExpectedFound(std::string(what) + " of " + kSafeNameRule,
                                 DescribeJson(nlohmann::json(std::string(name)))),
                   where);
}

}  // namespace woc
