// Writing files so that a crash or a kill never leaves a half-written one behind: write to a
// temporary file beside the target, flush it to disk, then rename it over the target.
#pragma once

#include <filesystem>
#include <functional>
#include <string_view>
#include <vector>

#include "woc/runtime/base/file_reading.h"  // ReadFile, for the callers that write and read back.

namespace woc {

// A temporary path in the same folder as `target` (so the final rename stays on one file
// system), unique per process and call: "<dir>/.<name>.tmp-<pid>-<n>".
std::filesystem::path TemporaryPathFor(const std::filesystem::path& target);

// Removes the temporaries that killed runs left for `target`: entries beside it named as
// TemporaryPathFor names them (optionally with the suffix ".old"), whose process is gone. Files
// and folders of live processes, and anything else, are left alone. Returns what it removed.
// Never throws: a temporary it cannot remove stays where it is.
std::vector<std::filesystem::path> RemoveStaleTemporaries(const std::filesystem::path& target);

// Throws IoError naming `target` unless it is missing or a regular file (not a symlink, FIFO,
// socket, device or folder): the writers below replace what is at the path, and replacing a
// device or a link's name with a regular file loses what was there. `what` names the file in
// the message, e.g. "the --summary file". Call it before spending work on the content.
void RequireWritableFileTarget(const std::filesystem::path& target, std::string_view what = "");

// Calls `write(temporary_path)`, which must create the file; then fsyncs it and renames it onto
// `target`. On any exception the temporary file is removed and `target` is left as it was.
// Creates the parent folder of `target` if needed. Checks RequireWritableFileTarget first and
// removes stale temporaries of `target` (RemoveStaleTemporaries). Throws IoError when the
// rename fails.
void WriteAtomically(const std::filesystem::path& target,
                     const std::function<void(const std::filesystem::path& temporary)>& write);

// Writes `content` to `target` atomically.
void WriteFileAtomically(const std::filesystem::path& target, std::string_view content);

}  // namespace woc
