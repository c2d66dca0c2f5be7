#include "woc/toolkit/support/csv_reader.h"

#include <cstdio>
#include <unordered_map>
#include <utility>

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/file_reading.h"

namespace woc {
namespace {

constexpr std::string_view kByteOrderMark = "\xEF\xBB\xBF";

// A byte as a message shows it: printable ASCII in quotes, anything else in hex.
std::string DescribeByte(char c) {
  const auto byte = static_cast<unsigned char>(c);
  if (byte >= 0x20 && byte < 0x7f) return std::string("'") + c + "'";
  char text[16];
  std::snprintf(text, sizeof(text), "byte 0x%02X", byte);
  return text;
}

class CsvParser {
 public:
  CsvParser(std::string_view text, const std::string& source) : text_(text), source_(source) {
    if (text_.substr(0, kByteOrderMark.size()) == kByteOrderMark) pos_ = kByteOrderMark.size();
  }

  // The next record; false at the end of the text.
  bool Next(CsvRow& row) {
    while (pos_ < text_.size() && AtLineBreak()) SkipLineBreak();
    if (pos_ >= text_.size()) return false;
    row.line = line_;
    row.fields.clear();
    while (true) {
      row.fields.push_back(Field(row.fields.size() + 1));
      if (pos_ >= text_.size()) return true;
      if (text_[pos_] != ',') {
        SkipLineBreak();
        return true;
      }
      ++pos_;
      // A comma at the very end of the text still opens one more (empty) field.
      if (pos_ >= text_.size()) {
        row.fields.emplace_back();
        return true;
      }
    }
  }

 private:
  // A lone CR counts as a line break only at the very end of the text, where a file cut after
  // the CR of a CRLF leaves it.
  bool AtLineBreak() const {
    if (text_[pos_] == '\n') return true;
    return text_[pos_] == '\r' && (pos_ + 1 == text_.size() || text_[pos_ + 1] == '\n');
  }

  void SkipLineBreak() {
    if (text_[pos_] == '\r') ++pos_;
    if (pos_ < text_.size() && text_[pos_] == '\n') ++pos_;
    ++line_;
  }

  ErrorContext Here(size_t field) const {
    return {source_, line_, "field " + std::to_string(field)};
  }

  std::string Field(size_t field) {
    if (text_[pos_] == '"') return Quoted(field);
    const size_t start = pos_;
    while (pos_ < text_.size() && text_[pos_] != ',' && !AtLineBreak()) {
      if (text_[pos_] == '"') {
        throw InputError(ExpectedFound("no quote in an unquoted field (quote the whole field and "
                                       "double the quotes inside)",
                                       "a quote at byte " + std::to_string(pos_ - start + 1)),
                         Here(field));
      }
      ++pos_;
    }
    return std::string(text_.substr(start, pos_ - start));
  }

  std::string Quoted(size_t field) {
    const ErrorContext opened = Here(field);
    ++pos_;
    std::string value;
    while (true) {
      if (pos_ >= text_.size()) {
        throw InputError(ExpectedFound("a closing quote for the field opened on this line",
                                       "the end of the file"),
                         opened);
      }
      const char c = text_[pos_++];
      if (c == '"') {
        if (pos_ < text_.size() && text_[pos_] == '"') {
          value += '"';
          ++pos_;
          continue;
        }
        break;
      }
      if (c == '\n') ++line_;
      value += c;
    }
    if (pos_ < text_.size() && text_[pos_] != ',' && !AtLineBreak()) {
      throw InputError(ExpectedFound("a comma or the end of the record after a closing quote",
                                     DescribeByte(text_[pos_])),
                       Here(field));
    }
    return value;
  }

  std::string_view text_;
  const std::string& source_;
  size_t pos_ = 0;
  int64_t line_ = 1;
};

void CheckHeader(const CsvTable& table, const std::string& source) {
  std::unordered_map<std::string, size_t> seen;
  for (size_t i = 0; i < table.header.size(); ++i) {
    const auto [it, inserted] = seen.emplace(table.header[i], i + 1);
    if (!inserted) {
      throw InputError(
          ExpectedFound("each column name once in the header",
                        "'" + table.header[i] + "' in columns " + std::to_string(it->second) +
                            " and " + std::to_string(i + 1)),
          {source, table.header_line});
    }
  }
}

}  // namespace

int CsvTable::Column(std::string_view name) const {
  for (size_t i = 0; i < header.size(); ++i) {
    if (header[i] == name) return static_cast<int>(i);
  }
  return -1;
}

std::string CsvTable::DescribeColumns() const {
  std::string list;
  for (const std::string& name : header) list += (list.empty() ? "" : ", ") + name;
  return list;
}

CsvTable ParseCsv(std::string_view text, const std::string& source) {
  CsvParser parser(text, source);
  CsvTable table;
  CsvRow record;
  if (!parser.Next(record)) {
    throw InputError(ExpectedFound("a header row naming the columns", "an empty file"), {source});
  }
  table.header = std::move(record.fields);
  table.header_line = record.line;
  CheckHeader(table, source);
  while (parser.Next(record)) {
    if (record.fields.size() != table.header.size()) {
      throw InputError(
          ExpectedFound(std::to_string(table.header.size()) + " fields, as the header on line " +
                            std::to_string(table.header_line) + " has",
                        std::to_string(record.fields.size())),
          {source, record.line});
    }
    table.rows.push_back(std::move(record));  // Next() clears the fields it refills.
  }
  return table;
}

CsvTable ReadCsvFile(const std::filesystem::path& path, int64_t max_bytes) {
  return ParseCsv(ReadFile(path, max_bytes), path.string());
}

std::string FormatCsvRecord(const std::vector<std::string>& fields) {
  std::string line;
  for (size_t i = 0; i < fields.size(); ++i) {
    const std::string& field = fields[i];
    const bool quote = field.find_first_of(",\"\r\n") != std::string::npos ||
                       field.compare(0, kByteOrderMark.size(), kByteOrderMark) == 0 ||
                       (fields.size() == 1 && field.empty());
    if (i > 0) line += ',';
    if (!quote) {
      line += field;
      continue;
    }
    line += '"';
    for (const char c : field) line += c == '"' ? std::string("\"\"") : std::string(1, c);
    line += '"';
  }
  return line + "\n";
}

}  // namespace woc
