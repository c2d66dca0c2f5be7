// Reading JSON that comes from outside woc (files, the command line, downloads) and quoting its
// values in error messages, safely whatever the input.
//
// Every JSON reader in woc parses through ParseJson and quotes values through DescribeJson:
//  * nlohmann-json parses iteratively, but copying, comparing and dumping a value recurse, so a
//    file of 100,000 nested brackets would overflow the stack later; ParseJson refuses it up front;
//  * a quoted value could be megabytes long or hold bytes that are not UTF-8; DescribeJson keeps
//    messages short and printable.
#pragma once

#include <cstddef>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/file_reading.h"

namespace woc {

// Deepest nesting of arrays and objects accepted in any JSON input. woc's own files nest at most
// six levels deep; 64 leaves room for other tools' files and keeps recursion shallow.
inline constexpr int kMaxJsonDepth = 64;

// Parses `text` as one JSON document. Throws InputError at `where` when it is not valid JSON
// (including numbers beyond a double's range) or nests deeper than kMaxJsonDepth.
nlohmann::json ParseJson(std::string_view text, const ErrorContext& where);

// Reads and parses a whole JSON file of at most `max_bytes` (ReadFile; pass the cap of the
// file's kind, e.g. kMaxSettingsFileBytes). Throws IoError when it cannot be read (missing, a
// folder, not a regular file, no permission) and InputError when it is larger or as ParseJson
// does; both name `path`.
nlohmann::json ReadJsonFile(const std::filesystem::path& path,
                            int64_t max_bytes = kMaxReadFileBytes);

// A one-line rendering of `value` for error messages: JSON syntax, at most `max_chars`
// characters (longer renderings end in "..."), nested containers beyond two levels shown as
// [...] or {...}, bytes that are not UTF-8 replaced. Never throws.
std::string DescribeJson(const nlohmann::json& value, size_t max_chars = 60);

// `bytes` (a path, a name, a message) as valid UTF-8 text that JSON, Markdown and CSV files can
// hold, losslessly. Valid UTF-8 is copied; each byte that is not part of a valid UTF-8 sequence
// becomes the four characters \xHH (HH: the byte in upper-case hex), and a backslash that would
// otherwise start such an escape (one followed by 'x', by a backslash or by an invalid byte)
// becomes two. To recover the bytes, read "\\" as one backslash and "\x" with two hex digits as
// that byte; every other character stands for itself. Valid UTF-8 without those two sequences
// comes back unchanged. Never throws (nlohmann's dump() throws on invalid UTF-8).
std::string Utf8ForJson(std::string_view bytes);

// True when `bytes` is valid UTF-8 by the rule Utf8ForJson and nlohmann's dump() apply.
bool IsValidUtf8(std::string_view bytes);

}  // namespace woc
