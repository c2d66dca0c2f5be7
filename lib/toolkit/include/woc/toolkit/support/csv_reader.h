// Reading CSV files (RFC 4180) with a header row, as spreadsheets and the real crops' crops.csv
// write them: what `woc features --groups` reads.
//
// Records are separated by LF or CRLF and fields by commas. A field that starts with a double
// quote is quoted: it ends at the next quote not doubled, may hold commas, line breaks and
// doubled quotes (`""` is one quote), and must be followed by a comma or the end of the record.
// An unquoted field is taken as it is (spaces kept) and may not hold a quote. A UTF-8 byte order
// mark at the start of the text is skipped, and so are empty lines.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

namespace woc {

struct CsvRow {
  int64_t line = 0;                 // 1-based line on which the record starts.
  std::vector<std::string> fields;  // As many as the header has columns.
};

struct CsvTable {
  std::vector<std::string> header;  // The first record: the column names, each once.
  int64_t header_line = 0;          // Its line (1 unless empty lines come first).
  std::vector<CsvRow> rows;         // The records after it.

  // The position of the column named `name` (exact, case-sensitive), or -1.
  int Column(std::string_view name) const;
  // "path, split, class": the column names, for messages.
  std::string DescribeColumns() const;
};

// Parses the text of a CSV file. `source` names it in errors. Throws InputError with
// ErrorContext{source, line} for text without a header row, a header naming a column twice, a
// record with another number of fields than the header, a quote inside an unquoted field,
// anything but a comma or the end of the record after a closing quote, and a quoted field that
// is never closed (naming the line where it opens). Never throws anything else on any input.
CsvTable ParseCsv(std::string_view text, const std::string& source);

// Largest CSV file ReadCsvFile reads unless told otherwise. ../shared/realdata/crops.csv holds
// about 380 bytes per crop, so this is some 170,000 crops; a parsed row costs about 100 bytes
// more than its text, so even a file of one-byte rows stays within a few GB.
inline constexpr int64_t kMaxCsvFileBytes = int64_t{64} << 20;  // 64 MiB

// Reads and parses the file at `path`: IoError when it cannot be read, InputError naming it when
// it is larger than `max_bytes` (checked before anything is read, ReadFile), else as ParseCsv.
CsvTable ReadCsvFile(const std::filesystem::path& path, int64_t max_bytes = kMaxCsvFileBytes);

// One record as ParseCsv reads it back, with its line break: a field is quoted (quotes doubled)
// when it holds a comma, a quote or a line break, starts with a byte order mark, or is the only
// field of the record and empty (which would otherwise be an empty line).
std::string FormatCsvRecord(const std::vector<std::string>& fields);

}  // namespace woc
