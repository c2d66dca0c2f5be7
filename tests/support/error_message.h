// The message of the woc::Error an action throws, for tests that check an error names the file,
// line, key or record. Any other exception propagates and fails the test: woc reports every
// bad input as a woc::Error.
#pragma once

#include <string>
#include <utility>

#include "woc/runtime/error.h"

namespace woc::testing {

template <typename Action>
std::string ErrorMessage(Action&& action) {
  try {
    std::forward<Action>(action)();
  } catch (const Error& error) {
    return error.what();
  }
  return "(no error)";
}

}  // namespace woc::testing
