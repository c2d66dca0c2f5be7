#include "woc/runtime/base/sha256.h"

#include <gtest/gtest.h>

#include <random>

#include "test_support.h"
#include "woc/runtime/base/error.h"

namespace woc {
namespace {

// Test vectors from FIPS 180-4's examples and NIST's SHA-256 sample set.
TEST(Sha256Test, KnownVectors) {
  EXPECT_EQ(Sha256Hex(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(Sha256Hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(Sha256Hex("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"),
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
  EXPECT_EQ(Sha256Hex(std::string(1000000, 'a')),
            "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
}

TEST(Sha256Test, IncrementalEqualsOneShotForAnySplit) {
  std::mt19937 random(7);
  std::string data(300, '\0');
  for (char& c : data) c = static_cast<char>(random());
  const std::string expected = Sha256Hex(data);
  for (size_t split = 0; split <= data.size(); split += 13) {
    Sha256 hash;
    hash.Update(std::string_view(data).substr(0, split));
    hash.Update(std::string_view(data).substr(split));
    EXPECT_EQ(hash.HexDigest(), expected) << "split at " << split;
  }
}

TEST(Sha256Test, FileHashMatchesAndMissingFileIsNamed) {
  testing::TemporaryDirectory dir;
  testing::WriteTextFile(dir / "a.bin", "abc");
  EXPECT_EQ(Sha256OfFile(dir / "a.bin"), Sha256Hex("abc"));
  try {
    Sha256OfFile(dir / "missing.bin");
    FAIL() << "no error";
  } catch (const IoError& error) {
    EXPECT_NE(std::string(error.what()).find("missing.bin"), std::string::npos);
  }
}

TEST(Sha256Test, RecognisesHexDigests) {
  EXPECT_TRUE(IsSha256Hex(Sha256Hex("x")));
  EXPECT_FALSE(IsSha256Hex("abc"));
  EXPECT_FALSE(IsSha256Hex(std::string(64, 'g')));
}

}  // namespace
}  // namespace woc
