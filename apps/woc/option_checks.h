// Checks of command-line values, as CLI11 validators. Each refuses a value with "expected
// <what>, found <value>", which CLI11 puts after the flag as typed, so every bad value reads
// "--max-range: expected a distance in metres > 0, found -1" and exits with status 2. Its short
// description follows the type in --help ("FLOAT:>0").
//
// A value is checked here, at its option, rather than only in the library's options Check(),
// so the user is told the flag and nothing has started when it is refused. The rules are the
// library's; a check between two options (max_height_m above ground_threshold_m) stays in
// Check(), and the front end names the flag when it fails.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

namespace woc::cli {

// A number >= `min`. `what` names the number; the rule follows it ("a frame count >= 1") or
// takes the place of a '%' in it: "a thread count % (0 = all cores)", "a height % m".
CLI::Validator AtLeast(double min, const std::string& what);

// A number > `min`.
CLI::Validator Above(double min, const std::string& what);

// A number from `min` to `max`, both included.
CLI::Validator Between(double min, double max, const std::string& what);

// A number in an interval whose ends are open or closed as `ends` says: "()", "(]", "[)" or
// "[]", e.g. Interval(0, 1, "(]", "an IoU") accepts 1 and refuses 0.
CLI::Validator Interval(double min, double max, std::string_view ends, const std::string& what);

// One of `names`, which the message lists.
CLI::Validator OneOf(const std::vector<std::string>& names);

// A text of at least one character.
CLI::Validator NotEmpty(const std::string& what);

// Any other rule: `accept` gets the text as typed; `expected` follows "expected" in the message;
// `description` is what --help shows.
CLI::Validator Expect(std::function<bool(const std::string&)> accept,
                      const std::string& expected,
                      const std::string& description);

// Cross-validation folds as TrainingOptions takes them: 0 (none) or 2 to 1000.
CLI::Validator FoldCount();

// `text` as a message quotes a value: as it is when short and printable, else as a short JSON
// string; "nothing" when empty.
std::string DescribeValue(std::string_view text);

// True for a number written in decimal: an optional sign, digits with an optional '.', an
// optional exponent ("2", "-0.5", "1e-3"). Not "0x10" (which strtod reads as hex), "inf",
// "nan", " 2" or "2 ".
bool IsDecimalNumber(std::string_view text);

// A path woc may write a file to: missing or a regular file (RequireWritableFileTarget), so a
// FIFO, a device, a symlink or a folder is refused before any work is spent.
CLI::Validator OutputFile();

// A path woc reads a file from: an existing regular file (or a link to one), so a FIFO or a
// device cannot block or feed a read without end.
CLI::Validator RegularInputFile();

}  // namespace woc::cli
