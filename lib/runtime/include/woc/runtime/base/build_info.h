// What this build of woc is: version, commit and compiler. Reports, caches and model bundles
// record these so a figure can be traced back to the code that produced it.
#pragma once

#include <string>

namespace woc {

struct BuildInfo {
  std::string version;     // Semantic version of woc, e.g. "0.1.0".
  std::string git_commit;  // `git describe --always --dirty` at build time, or "unknown".
  std::string build_type;  // CMake build type, e.g. "Release".
  std::string compiler;    // Compiler id and version.
};

// The build information of the linked woc runtime library.
const BuildInfo& GetBuildInfo();

}  // namespace woc
