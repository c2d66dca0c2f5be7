// The name rule: which names from input (manifest ids, class names, model, layer and file names)
// may become a file or folder name.
#pragma once

#include <cstddef>
#include <string>
#include <string_view>

#include "woc/runtime/base/error.h"

namespace woc {

inline constexpr size_t kMaxNameLength = 128;

// The rule in words, for error messages: "<what> of <rule>".
inline constexpr const char* kSafeNameRule =
    "1-128 characters of A-Z a-z 0-9 . _ -, not starting with '.'";

// True when `name` follows the rule: such a name is exactly one path component, and it can
// neither climb out of its folder ("..", "/"), hide (".x"), nor hold a separator or control byte.
bool IsSafeName(std::string_view name);

// Throws InputError at `where` unless IsSafeName(name): "expected <what> of <the rule>, found
// <the name, quoted printably>"; `what` is e.g. "a class name".
void RequireSafeName(std::string_view name, std::string_view what, const ErrorContext& where);

}  // namespace woc
