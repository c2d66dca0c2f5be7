// Writing files so that a crash or a kill never leaves a half-written one behind: write to a
// temporary file beside the target, flush it to disk, then rename it over the target.
#pragma once

#include <filesystem>
#include <functional>
#include <string_view>

#include "woc/runtime/base/file_reading.h"  // ReadFile, for the callers that write and read back.

namespace woc {

// A temporary path in the same folder as `target` (so the final rename stays on one file
// system), unique per process and call: "<dir>/.<name>.tmp-<pid>-<n>".
std::filesystem::path TemporaryPathFor(const std::filesystem::path& target);

// Calls `write(temporary_path)`, which must create the file; then fsyncs it and renames it onto
// `target`. On any exception the temporary file is removed and `target` is left as it was.
// Creates the parent folder of `target` if needed. Throws IoError when the rename fails.
void WriteAtomically(const std::filesystem::path& target,
                     const std::function<void(const std::filesystem::path& temporary)>& write);

// Writes `content` to `target` atomically.
void WriteFileAtomically(const std::filesystem::path& target, std::string_view content);

}  // namespace woc
