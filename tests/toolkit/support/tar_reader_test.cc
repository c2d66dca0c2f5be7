// The one tar reader's rules (woc/toolkit/support/tar_reader.h) on archives written byte by byte: member
// types, names, GNU extensions, duplicates, the end of the archive, and the errors for broken,
// truncated and lying archives, which name the archive and the byte offset.
#include "woc/toolkit/support/tar_reader.h"

#include <cstdlib>
#include <gtest/gtest.h>

#include "error_message.h"
#include "tar_writer.h"
#include "test_support.h"

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/file_reading.h"

namespace woc {
namespace {

namespace fs = std::filesystem;
using testing::ErrorMessage;
using testing::TarEndBlocks;
using testing::TarHeader;
using testing::TarMemberBytes;
using testing::TarSizeField;
using testing::TemporaryDirectory;

std::vector<std::string> MemberNames(const TarIndex& index) {
  std::vector<std::string> names;
  for (const TarMember& member : index.members()) names.push_back(member.name);
  return names;
}

// The message of constructing a TarIndex on `bytes` written as `name` in `dir`.
std::string IndexError(const TemporaryDirectory& dir,
                       const std::string& name,
                       const std::string& bytes) {
  testing::WriteTextFile(dir / name, bytes);
  return ErrorMessage([&] { TarIndex index(dir / name); });
}

// Expects `message` to start with the archive's path and the byte offset and to contain `part`.
void ExpectNamed(const std::string& message,
                 const fs::path& archive,
                 uint64_t byte,
                 const std::string& part) {
  const std::string location = archive.string() + ": byte " + std::to_string(byte) + ": ";
  EXPECT_EQ(message.rfind(location, 0), 0u) << message;
  EXPECT_NE(message.find(part), std::string::npos) << message;
}

TEST(TarIndexTest, RegularFilesAreTypesZeroNulAndSeven) {
  TemporaryDirectory dir;
  testing::WriteTextFile(
      dir / "a.tar",
      TarMemberBytes("zero.jpg", "0") + TarMemberBytes("nul.jpg", "n", '\0') +
          TarMemberBytes("contiguous.jpg", "7", '7') + TarMemberBytes("dir", "", '5') +
          TarMemberBytes("old-dir/", "", '0') + TarMemberBytes("symlink.jpg", "", '2') +
          TarMemberBytes("hardlink.jpg", "", '1') + TarMemberBytes("fifo", "", '6') +
          TarMemberBytes("././@PaxHeader", "21 path=pax-name.jpg\n", 'x') +
          TarMemberBytes("ustar-name.jpg", "u") + TarEndBlocks());
  const TarIndex index(dir / "a.tar");
  EXPECT_EQ(MemberNames(index),
            (std::vector<std::string>{"zero.jpg", "nul.jpg", "contiguous.jpg", "ustar-name.jpg"}))
      << "directories (also old ones, type '0' ending in '/'), links and FIFOs are not files; "
         "a pax record is skipped";
  EXPECT_EQ(index.Read(*index.Find("contiguous.jpg"), 10), "7");
  EXPECT_FALSE(index.Find("symlink.jpg").has_value());
  EXPECT_FALSE(index.Find("hardlink.jpg").has_value());
  EXPECT_FALSE(index.Find("pax-name.jpg").has_value());
}

TEST(TarIndexTest, RemovesALeadingDotSlash) {
  TemporaryDirectory dir;
  testing::WriteTextFile(dir / "a.tar",
                         TarMemberBytes("./a.jpg", "a") + TarMemberBytes("././sub/b.jpg", "b") +
                             TarMemberBytes("./", "", '5') + TarEndBlocks());
  const TarIndex index(dir / "a.tar");
  EXPECT_EQ(MemberNames(index), (std::vector<std::string>{"a.jpg", "sub/b.jpg"}));
  ASSERT_TRUE(index.Find("./a.jpg").has_value());
  EXPECT_EQ(index.Read(*index.Find("a.jpg"), 10), "a");
}

TEST(TarIndexTest, ReadsGnuLongNamesAndBase256Sizes) {
  TemporaryDirectory dir;
  const std::string long_name = "deep/" + std::string(300, 'n') + ".jpg";
  const std::string data(700, 'b');
  testing::WriteTextFile(dir / "a.tar",
                         TarMemberBytes(long_name, "long") +
                             TarMemberBytes("big.jpg", data, '0', TarSizeField::kBase256) +
                             TarMemberBytes("short.jpg", "s") + TarEndBlocks());
  const TarIndex index(dir / "a.tar");
  EXPECT_EQ(MemberNames(index), (std::vector<std::string>{long_name, "big.jpg", "short.jpg"}))
      << "the long name applies to the next member only";
  EXPECT_EQ(index.Read(*index.Find(long_name), 10), "long");
  EXPECT_EQ(index.Read(*index.Find("big.jpg"), 1000), data);
  EXPECT_EQ(index.Read(*index.Find("short.jpg"), 10), "s");
}

TEST(TarIndexTest, RefusesNamesLongerThanTheCap) {
  TemporaryDirectory dir;
  const std::string name(kMaxTarNameBytes + 1, 'n');
  const std::string message =
      IndexError(dir, "long.tar", TarMemberBytes("a.jpg", "a") + TarMemberBytes(name, "x"));
  ExpectNamed(message, dir / "long.tar", 512 + 512, "name too long");
  EXPECT_NE(message.find("at most 4096 bytes"), std::string::npos) << message;
  const std::string dangling =
      IndexError(dir, "dangling.tar", TarMemberBytes(std::string(200, 'n'), "").substr(0, 1024));
  ExpectNamed(dangling, dir / "dangling.tar", 0, "long name here is not followed by a member");
}

TEST(TarIndexTest, TheLastMemberOfANameWins) {
  TemporaryDirectory dir;
  testing::WriteTextFile(dir / "a.tar",
                         TarMemberBytes("x/one.jpg", "first") + TarMemberBytes("x/two.jpg", "two") +
                             TarMemberBytes("./x/one.jpg", "second") + TarEndBlocks());
  const TarIndex index(dir / "a.tar");
  EXPECT_EQ(index.size(), 2u);
  EXPECT_EQ(MemberNames(index), (std::vector<std::string>{"x/two.jpg", "x/one.jpg"}))
      << "a name is listed once, where its winning member is";
  EXPECT_EQ(index.Read(*index.Find("x/one.jpg"), 100), "second");
}

TEST(TarIndexTest, ReadsMembersUpToACap) {
  TemporaryDirectory dir;
  testing::WriteTar(dir / "a.tar", {{"a.jpg", std::string(700, 'a')}});
  const TarIndex index(dir / "a.tar");
  const TarMember member = *index.Find("a.jpg");
  EXPECT_EQ(member.offset, 512u);
  EXPECT_EQ(member.size, 700u);
  const std::string message = ErrorMessage([&] { index.Read(member, 100); });
  EXPECT_NE(message.find("member \"a.jpg\": expected at most 100 bytes, found 700"),
            std::string::npos)
      << message;
  EXPECT_FALSE(index.Find("b.jpg").has_value());
}

TEST(TarIndexTest, EndsWithOrWithoutEndBlocks) {
  TemporaryDirectory dir;
  const std::string members = TarMemberBytes("a.jpg", "a") + TarMemberBytes("b.jpg", "b");
  testing::WriteTextFile(dir / "none.tar", members);
  EXPECT_EQ(MemberNames(TarIndex(dir / "none.tar")), (std::vector<std::string>{"a.jpg", "b.jpg"}))
      << "an archive that ends at a header boundary is complete";
  testing::WriteTextFile(dir / "lone.tar", members + std::string(512, '\0'));
  EXPECT_EQ(TarIndex(dir / "lone.tar").size(), 2u) << "one zero block ends the archive";
  testing::WriteTextFile(dir / "after.tar", members + TarEndBlocks() + "not read");
  EXPECT_EQ(TarIndex(dir / "after.tar").size(), 2u) << "nothing after the end is read";
  testing::WriteTextFile(dir / "empty.tar", TarEndBlocks());
  EXPECT_EQ(TarIndex(dir / "empty.tar").size(), 0u) << "an archive of no members, as tar writes it";
}

TEST(TarIndexTest, TruncatedArchivesNameTheArchiveAndTheOffset) {
  TemporaryDirectory dir;
  // "a.jpg": header at 0, data at 512; "b.jpg": header at 1024, 700 bytes of data at 1536.
  const std::string bytes = TarMemberBytes("a.jpg", "a") +
                            TarMemberBytes("b.jpg", std::string(700, 'b')) + TarEndBlocks();
  ExpectNamed(IndexError(dir, "header.tar", bytes.substr(0, 1100)),
              dir / "header.tar",
              1024,
              "truncated tar archive: expected a 512-byte header, found 76 bytes");
  ExpectNamed(IndexError(dir, "data.tar", bytes.substr(0, 1536 + 300)),
              dir / "data.tar",
              1024,
              "truncated tar archive: member \"b.jpg\" needs 700 bytes");
  ExpectNamed(IndexError(dir, "padding.tar", bytes.substr(0, 1536 + 700)),
              dir / "padding.tar",
              1024,
              "the file has 700 after its header");
}

TEST(TarIndexTest, ABadChecksumIsNotATarArchiveFirstAndCorruptLater) {
  TemporaryDirectory dir;
  std::string bytes = TarMemberBytes("a.jpg", "a") + TarMemberBytes("b.jpg", "b") + TarEndBlocks();
  std::string first = bytes;
  first[10] = 'Z';
  ExpectNamed(IndexError(dir, "first.tar", first),
              dir / "first.tar",
              0,
              "not a tar archive: the header checksum does not match");
  std::string later = bytes;
  later[1024 + 10] = 'Z';
  ExpectNamed(IndexError(dir, "later.tar", later),
              dir / "later.tar",
              1024,
              "corrupt tar archive: the header checksum does not match");
  ExpectNamed(IndexError(dir, "text.tar", "not a tar archive at all"),
              dir / "text.tar",
              0,
              "not a tar archive: expected a 512-byte header, found 24 bytes");
  ExpectNamed(
      IndexError(dir, "x.tar", std::string(1024, 'x')), dir / "x.tar", 0, "not a tar archive");
  EXPECT_EQ(IndexError(dir, "empty.tar", ""),
            (dir / "empty.tar").string() + ": not a tar archive: the file is empty");
  EXPECT_THROW(TarIndex(dir / "none.tar"), IoError);
}

TEST(TarIndexTest, AcceptsTheSignedChecksumOfOldTars) {
  TemporaryDirectory dir;
  std::string header = TarHeader("caf\xc3\xa9.jpg", 1);
  testing::SetTarChecksum(&header, /*signed_sum=*/true);
  testing::WriteTextFile(dir / "a.tar", header + "x" + testing::TarPadding(1) + TarEndBlocks());
  EXPECT_EQ(MemberNames(TarIndex(dir / "a.tar")), (std::vector<std::string>{"caf\xc3\xa9.jpg"}));
}

// A std::bad_alloc or std::length_error from a size trusted too early would escape ErrorMessage
// and fail the test; so would a read past the end.
TEST(TarIndexTest, RefusesSizesLargerThanTheFileBeforeReading) {
  TemporaryDirectory dir;
  const std::string first = TarMemberBytes("a.jpg", "a");
  const std::string octal = first + TarHeader("b.jpg", 077777777777) + "short" + TarEndBlocks();
  ExpectNamed(IndexError(dir, "octal.tar", octal),
              dir / "octal.tar",
              1024,
              "member \"b.jpg\" needs 8589934591 bytes");
  const std::string huge =
      first + TarHeader("b.jpg", uint64_t{1} << 62, '0', TarSizeField::kBase256) + TarEndBlocks();
  ExpectNamed(IndexError(dir, "huge.tar", huge),
              dir / "huge.tar",
              1024,
              "needs 4611686018427387904 bytes of data (padded to 512), the file has 1024");
  const std::string long_name =
      first + TarHeader("././@LongLink", uint64_t{1} << 40, 'L', TarSizeField::kBase256) +
      TarEndBlocks();
  ExpectNamed(IndexError(dir, "long.tar", long_name), dir / "long.tar", 1024, "truncated");

  std::string negative = TarHeader("b.jpg", 1, '0', TarSizeField::kBase256);
  negative[124] = static_cast<char>(0xFF);
  testing::SetTarChecksum(&negative);
  ExpectNamed(IndexError(dir, "negative.tar", first + negative + TarEndBlocks()),
              dir / "negative.tar",
              1024,
              "neither octal nor base-256");
  std::string garbled = TarHeader("b.jpg", 1);
  garbled[126] = '9';
  testing::SetTarChecksum(&garbled);
  ExpectNamed(IndexError(dir, "garbled.tar", first + garbled + TarEndBlocks()),
              dir / "garbled.tar",
              1024,
              "neither octal nor base-256");
}

// What GNU tar itself writes: a directory entry, and a ustar prefix or a GNU long name for a
// path longer than 100 bytes.
TEST(TarIndexTest, ReadsWhatTarWrites) {
  TemporaryDirectory dir;
  const std::string long_name(150, 'n');
  testing::WriteTextFile(dir / "src" / "a.png", "aaaa");
  testing::WriteTextFile(dir / "src" / "sub" / (long_name + ".png"), std::string(700, 'b'));
  const std::string command =
      "tar -cf '" + (dir / "a.tar").string() + "' -C '" + (dir / "src").string() + "' a.png sub";
  ASSERT_EQ(std::system(command.c_str()), 0);
  const TarIndex index(dir / "a.tar");
  EXPECT_EQ(MemberNames(index), (std::vector<std::string>{"a.png", "sub/" + long_name + ".png"}));
  EXPECT_EQ(index.Read(*index.Find("sub/" + long_name + ".png"), 1000), std::string(700, 'b'));
  const std::string bytes = ReadFile(dir / "a.tar");
  EXPECT_NE(IndexError(dir, "cut.tar", bytes.substr(0, 1100)).find("truncated"), std::string::npos);
}

}  // namespace
}  // namespace woc
