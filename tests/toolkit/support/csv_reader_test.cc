// The CSV reader: quoted fields with commas, quotes and line breaks, CRLF, the byte order mark,
// and every refusal with the file and line it names; FormatCsvRecord writes what it reads back.
#include "woc/toolkit/support/csv_reader.h"

#include <gtest/gtest.h>
#include <random>

#include "error_message.h"
#include "test_support.h"

#include "woc/runtime/base/error.h"

namespace woc {
namespace {

using Fields = std::vector<std::string>;
using namespace std::string_literals;

TEST(CsvReaderTest, ReadsQuotedFieldsWithCommasQuotesAndLineBreaks) {
  const CsvTable table = ParseCsv(
      "path,photo,box_in_photo,note\n"
      "crops/a.png,fk:1,\"28,0,416,381\",plain\n"
      "crops/b.png,fk:2,\"0,0,1,1\",\"say \"\"hi\"\"\"\n"
      "crops/c.png,,\"two\nlines\",\n"
      "crops/d.png,fk:3, spaced ,\"\"\n",
      "crops.csv");
  EXPECT_EQ(table.header, (Fields{"path", "photo", "box_in_photo", "note"}));
  EXPECT_EQ(table.header_line, 1);
  ASSERT_EQ(table.rows.size(), 4u);
  EXPECT_EQ(table.rows[0].fields, (Fields{"crops/a.png", "fk:1", "28,0,416,381", "plain"}));
  EXPECT_EQ(table.rows[0].line, 2);
  EXPECT_EQ(table.rows[1].fields[3], "say \"hi\"");
  EXPECT_EQ(table.rows[2].fields, (Fields{"crops/c.png", "", "two\nlines", ""}));
  EXPECT_EQ(table.rows[2].line, 4);
  // The line break inside the quotes moves the next record one line down.
  EXPECT_EQ(table.rows[3].line, 6);
  EXPECT_EQ(table.rows[3].fields[2], " spaced ");
  EXPECT_EQ(table.rows[3].fields[3], "");
  EXPECT_EQ(table.Column("photo"), 1);
  EXPECT_EQ(table.Column("Photo"), -1);
  EXPECT_EQ(table.DescribeColumns(), "path, photo, box_in_photo, note");
}

TEST(CsvReaderTest, ReadsCrlfTheByteOrderMarkAndSkipsEmptyLines) {
  const CsvTable table =
      ParseCsv("\xEF\xBB\xBFpath,group\r\n\r\na.png,\"x\r\ny\"\r\nb.png,g2\r\n\nc.png,g3", "w.csv");
  EXPECT_EQ(table.header, (Fields{"path", "group"}));
  ASSERT_EQ(table.rows.size(), 3u);
  EXPECT_EQ(table.rows[0].fields, (Fields{"a.png", "x\r\ny"}));
  EXPECT_EQ(table.rows[0].line, 3);
  EXPECT_EQ(table.rows[1].fields, (Fields{"b.png", "g2"}));
  EXPECT_EQ(table.rows[1].line, 5);
  EXPECT_EQ(table.rows[2].fields, (Fields{"c.png", "g3"}));  // No line break at the end.
  EXPECT_EQ(table.rows[2].line, 7);
  // A trailing comma opens an empty last field; a CR cut off from its LF ends the record.
  EXPECT_EQ(ParseCsv("a,b\n1,", "t.csv").rows[0].fields, (Fields{"1", ""}));
  EXPECT_EQ(ParseCsv("a,b\n1,2\r", "t.csv").rows[0].fields, (Fields{"1", "2"}));
  // A header alone is a table without rows.
  EXPECT_TRUE(ParseCsv("path,group\n", "t.csv").rows.empty());
}

struct BadCsv {
  std::string text;
  std::string location;  // "file:line", with the record when there is one.
  std::string expected;
};

TEST(CsvReaderTest, RefusesMalformedTextNamingTheFileAndLine) {
  const std::vector<BadCsv> bad = {
      {"", "g.csv", "a header row naming the columns, found an empty file"},
      {"\n\r\n", "g.csv", "found an empty file"},
      {"path,group,path\n", "g.csv:1", "'path' in columns 1 and 3"},
      {"path,group\na.png,g1\nb.png\n",
       "g.csv:3",
       "2 fields, as the header on line 1 has, found 1"},
      {"path,group\na.png,g1,extra\n", "g.csv:2", "found 3"},
      {"path,group\na.png,\"g1\n\nb.png,g2\n",
       "g.csv:2: field 2",
       "a closing quote for the field opened on this line, found the end of the file"},
      {"path,group\na.png,\"g1\"x\n",
       "g.csv:2: field 2",
       "a comma or the end of the record after a closing quote, found 'x'"},
      {"path,group\na.png,\"g1\"\x01\n", "g.csv:2: field 2", "found byte 0x01"},
      {"path,group\na\"b.png,g1\n", "g.csv:2: field 1", "a quote at byte 2"},
  };
  for (const BadCsv& entry : bad) {
    const std::string message = testing::ErrorMessage([&] { ParseCsv(entry.text, "g.csv"); });
    EXPECT_EQ(message.rfind(entry.location + ": ", 0), 0u) << message;
    EXPECT_NE(message.find(entry.expected), std::string::npos) << message;
    EXPECT_THROW(ParseCsv(entry.text, "g.csv"), InputError);
  }
  testing::TemporaryDirectory dir;
  EXPECT_THROW(ReadCsvFile(dir / "missing.csv"), IoError);
  EXPECT_NE(testing::ErrorMessage([&] { ReadCsvFile(dir / "missing.csv"); })
                .find((dir / "missing.csv").string()),
            std::string::npos);
}

// Hostile files: bytes are data (NUL, invalid UTF-8), long fields and many rows parse as any
// other, and a file over the limit is refused by its size before it is read.
TEST(CsvReaderTest, TakesHostileBytesAsDataAndRefusesHugeFilesByTheirSize) {
  const CsvTable odd = ParseCsv("p\0q,\xFF\xC3(\n\0,\"\xE9\0\"\n"s, "odd.csv");
  EXPECT_EQ(odd.header, (Fields{"p\0q"s, "\xFF\xC3("}));
  ASSERT_EQ(odd.rows.size(), 1u);
  EXPECT_EQ(odd.rows[0].fields, (Fields{"\0"s, "\xE9\0"s}));
  // A NUL right after a closing quote is refused like any other stray byte.
  EXPECT_NE(testing::ErrorMessage([] { ParseCsv("h\n\"a\"\0\n"s, "n.csv"); })
                .find("n.csv:2: field 1: expected a comma or the end of the record after a "
                      "closing quote, found byte 0x00"),
            std::string::npos);

  const std::string long_field(4 << 20, 'x');
  const CsvTable wide = ParseCsv("path,group\n" + long_field + ",\"" + long_field + "\"\n", "w.csv");
  ASSERT_EQ(wide.rows.size(), 1u);
  EXPECT_EQ(wide.rows[0].fields[0].size(), long_field.size());
  EXPECT_EQ(wide.rows[0].fields[1].size(), long_field.size());
  // An unclosed quote at the start of a long file is named by the line it opens on.
  EXPECT_NE(testing::ErrorMessage([&] { ParseCsv("h\n\"" + long_field, "u.csv"); })
                .find("u.csv:2: field 1: expected a closing quote"),
            std::string::npos);

  std::string many = "path,group\n";
  constexpr int kRows = 200000;
  for (int i = 0; i < kRows; ++i) many += "a,b\n";
  const CsvTable tall = ParseCsv(many, "t.csv");
  EXPECT_EQ(tall.rows.size(), static_cast<size_t>(kRows));
  EXPECT_EQ(tall.rows.back().line, kRows + 1);
  EXPECT_NE(testing::ErrorMessage([&] { ParseCsv(many + "a\n", "t.csv"); })
                .find("t.csv:" + std::to_string(kRows + 2) + ": expected 2 fields"),
            std::string::npos);

  testing::TemporaryDirectory dir;
  const std::filesystem::path big = dir / "big.csv";
  testing::WriteTextFile(big, many);
  EXPECT_EQ(ReadCsvFile(big).rows.size(), static_cast<size_t>(kRows));
  const std::string message = testing::ErrorMessage([&] { ReadCsvFile(big, 1000); });
  EXPECT_EQ(message.rfind(big.string() + ": ", 0), 0u) << message;
  EXPECT_NE(message.find("a file of at most 1000 bytes, found " +
                         std::to_string(many.size()) + " bytes"),
            std::string::npos)
      << message;
  EXPECT_THROW(ReadCsvFile(big, 1000), InputError);
  EXPECT_GE(kMaxCsvFileBytes, int64_t{1} << 20);  // Room for ../shared/realdata/crops.csv.
}

TEST(CsvReaderTest, WhatFormatCsvRecordWritesReadsBackTheSame) {
  const std::vector<Fields> records = {
      {"path", "group", "note"},
      {"plain", "", "with,comma"},
      {"\"quoted\"", "two\nlines", "cr\ronly"},
      {"\xEF\xBB\xBF"
       "bom",
       " space ",
       "end\r\n"},
  };
  std::string text;
  for (const Fields& record : records) text += FormatCsvRecord(record);
  const CsvTable table = ParseCsv(text, "round.csv");
  EXPECT_EQ(table.header, records[0]);
  ASSERT_EQ(table.rows.size(), records.size() - 1);
  for (size_t i = 1; i < records.size(); ++i) EXPECT_EQ(table.rows[i - 1].fields, records[i]);
  // A record of one empty field would be an empty line, which the reader skips.
  EXPECT_EQ(FormatCsvRecord({""}), "\"\"\n");
  EXPECT_EQ(ParseCsv("h\n" + FormatCsvRecord({""}), "one.csv").rows.at(0).fields, Fields{""});
  // A leading byte order mark in the first field is data, not the file's mark.
  EXPECT_EQ(ParseCsv(FormatCsvRecord({"\xEF\xBB\xBFh"}), "bom.csv").header,
            Fields{"\xEF\xBB\xBFh"});
}

// Random tables of awkward fields survive a write and a read unchanged.
TEST(CsvReaderTest, RandomTablesRoundTrip) {
  std::mt19937 random(7);
  const std::string alphabet = "ab,\"\r\n \t\xEF\xBB\xBF";
  for (int iteration = 0; iteration < 300; ++iteration) {
    const size_t columns = 1 + random() % 4;
    std::vector<Fields> records(1 + random() % 5, Fields(columns));
    for (Fields& record : records) {
      for (std::string& field : record) {
        field.resize(random() % 6);
        for (char& c : field) c = alphabet[random() % alphabet.size()];
      }
    }
    // Header names must differ: each ends in its column number.
    for (size_t c = 0; c < columns; ++c) records[0][c] += std::to_string(c);
    std::string text;
    for (const Fields& record : records) text += FormatCsvRecord(record);
    const CsvTable table = ParseCsv(text, "random.csv");
    ASSERT_EQ(table.rows.size() + 1, records.size()) << text;
    EXPECT_EQ(table.header, records[0]) << text;
    for (size_t i = 1; i < records.size(); ++i) {
      EXPECT_EQ(table.rows[i - 1].fields, records[i]) << text;
    }
  }
}

}  // namespace
}  // namespace woc
