// The message of the woc::Error an action throws, for tests that check an error names the file,
// line, key or record. Any other exception propagates and fails the test: woc reports every
// bad input as a woc::Error.
#pragma once

#include <string>
#include <utility>

#include "woc/runtime/base/error.h"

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

// The message of the UsageError that `options.Check()` throws once `change(options)` has run;
// "(accepted)" when it throws none. For tests of an options struct's refusals.
template <typename Options, typename Change>
std::string CheckRefusal(Options options, Change change) {
  change(options);
  try {
    options.Check();
  } catch (const UsageError& error) {
    return error.what();
  }
  return "(accepted)";
}

}  // namespace woc::testing
