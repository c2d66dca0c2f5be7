// Links only woc::runtime, as a truck's software would, and uses its public API through the
// umbrella header.
#include <iostream>

#include "woc/runtime.h"

int main() {
  try {
    throw woc::InputError(woc::ExpectedFound("a depth frame", "nothing"), {"frame.png", 0, ""});
  } catch (const woc::Error& error) {
    std::cout << "woc " << woc::GetBuildInfo().version << ": " << error.what() << '\n';
  }
  return 0;
}
