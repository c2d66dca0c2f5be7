#include "woc/toolkit/dataset/manifest.h"

#include <gtest/gtest.h>

#include "test_support.h"
#include "woc/runtime/base/error.h"

namespace woc {
namespace {

// Expects ParseManifestRecord to refuse `line`, naming the file, the line and `expected`.
void ExpectRefused(const std::string& line, const std::string& expected) {
  try {
    ParseManifestRecord(line, "m.jsonl", 7);
    ADD_FAILURE() << "accepted: " << line;
  } catch (const InputError& error) {
    const std::string what = error.what();
    EXPECT_EQ(what.rfind("m.jsonl:7: ", 0), 0u) << what;
    EXPECT_NE(what.find(expected), std::string::npos) << "for " << line << "\ngot: " << what;
  }
}

TEST(ManifestTest, ParsesAFullRecord) {
  const ManifestRecord record = ParseManifestRecord(
      R"({"id": "imagenet-n03384352_12", "class": "forklift", "source": "imagenet",
          "url": "http://example.org/a.jpg", "boxes": [[1, 2, 30, 40], [5, 5, 6, 6]],
          "split": "train", "sha256": ")" +
          std::string(64, 'a') +
          R"(", "license": "research", "attribution": "ImageNet"})",
      "m.jsonl", 3);
  EXPECT_EQ(record.id, "imagenet-n03384352_12");
  EXPECT_EQ(record.class_name, "forklift");
  EXPECT_EQ(record.source, ImageSource::kImageNet);
  ASSERT_EQ(record.boxes.size(), 2u);
  EXPECT_EQ(record.boxes[0], (PixelBox{1, 2, 30, 40}));
  EXPECT_EQ(record.split, "train");
  EXPECT_EQ(record.line, 3);
  EXPECT_FALSE(record.rejected);
}

TEST(ManifestTest, WebSourceParsesAndRoundTrips) {
  const ManifestRecord record = ParseManifestRecord(
      R"({"id": "fk-ABC-forklift", "class": "forklift", "source": "web",
          "url": "https://raw.githubusercontent.com/o/r/0123abc/images/a.jpg",
          "boxes": [[0, 10, 416, 300]], "split": "test", "license": "CC BY 4.0",
          "attribution": "o/r at 0123abc, images/a.jpg"})",
      "m.jsonl", 2);
  EXPECT_EQ(record.source, ImageSource::kWeb);
  EXPECT_EQ(ToString(record.source), "web");
  const ManifestRecord copy = ParseManifestRecord(FormatManifestRecord(record), "x", 1);
  EXPECT_EQ(copy.source, ImageSource::kWeb);
  EXPECT_EQ(copy.url, record.url);
  EXPECT_EQ(copy.boxes, record.boxes);
  EXPECT_NE(FormatManifestRecord(record).find(R"("source":"web")"), std::string::npos);
}

TEST(ManifestTest, EverySourceNameConvertsBothWays) {
  for (const ImageSource source : {ImageSource::kImageNet, ImageSource::kInria, ImageSource::kBing,
                                   ImageSource::kLocal, ImageSource::kWeb}) {
    EXPECT_EQ(ParseImageSource(ToString(source)), source) << ToString(source);
  }
  try {
    ParseImageSource("Web");
    FAIL() << "'Web' accepted";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("imagenet, inria, bing, local or web"),
              std::string::npos)
        << error.what();
  }
}

TEST(ManifestTest, FormatThenParseGivesTheSameRecord) {
  ManifestRecord record;
  record.id = "local-a_1";
  record.class_name = "pallet";
  record.source = ImageSource::kLocal;
  record.archive = "/data/pallets.tar";
  record.member = "x/y.png";
  record.boxes = {{0, 0, 10, 20}};
  record.rejected = true;
  record.reject_reason = "blurry";
  const ManifestRecord copy = ParseManifestRecord(FormatManifestRecord(record), "x", 1);
  EXPECT_EQ(copy.id, record.id);
  EXPECT_EQ(copy.archive, record.archive);
  EXPECT_EQ(copy.member, record.member);
  EXPECT_EQ(copy.boxes, record.boxes);
  EXPECT_TRUE(copy.rejected);
  EXPECT_EQ(copy.reject_reason, "blurry");
}

TEST(ManifestTest, RefusesBadRecordsWithLineAndReason) {
  const std::string base = R"("class": "human", "source": "inria", "path": "a.png")";
  ExpectRefused("{", "not valid JSON");
  // Regression: nlohmann throws out_of_range (not parse_error) for a number beyond double.
  ExpectRefused(R"({"id": "a", )" + base + R"(, "boxes": [[1e999, 2, 3, 4]]})", "not valid JSON");
  ExpectRefused("[1]", "expected a JSON object");
  ExpectRefused(R"({"id": "a", )" + base + R"(, "colour": 1})", "unknown key 'colour'");
  ExpectRefused(R"({"id": "../../etc/passwd", )" + base + "}", "'id'");
  ExpectRefused(R"({"id": "/abs", )" + base + "}", "'id'");
  ExpectRefused(R"({"id": ".hidden", )" + base + "}", "'id'");
  ExpectRefused(R"({"id": 5, )" + base + "}", "expected a string");
  ExpectRefused(R"({"id": "a", "source": "inria", "path": "a.png"})", "'class'");
  ExpectRefused(R"({"id": "a", "class": "../x", "source": "inria", "path": "a.png"})", "'class'");
  ExpectRefused(R"({"id": "a", "class": "human", "source": "flickr", "path": "a.png"})",
                "imagenet, inria, bing, local or web");
  ExpectRefused(R"({"id": "a", "class": "human", "source": "inria"})", "exactly one of");
  ExpectRefused(R"({"id": "a", "class": "human", "source": "bing", "url": "http://x/a.jpg",
                    "path": "a.png"})",
                "exactly one of");
  ExpectRefused(R"({"id": "a", "class": "human", "source": "bing", "url": "ftp://x/a.jpg"})",
                "http, https or file URL");
  ExpectRefused(R"J({"id": "a", "class": "human", "source": "bing", "url": "javascript:alert(1)"})J",
                "http, https or file URL");
  ExpectRefused(R"({"id": "a", "class": "h", "source": "local", "archive": "a.tar"})",
                "needs a 'member'");
  ExpectRefused(R"({"id": "a", )" + base + R"(, "boxes": [[5, 5, 5, 9]]})", "x_min < x_max");
  ExpectRefused(R"({"id": "a", )" + base + R"(, "boxes": [[1, 2, 3]]})", "boxes[0]");
  ExpectRefused(R"({"id": "a", )" + base + R"(, "boxes": [[-1, 2, 3, 4]]})", "0..1000000");
  ExpectRefused(R"({"id": "a", )" + base + R"(, "boxes": [[1.5, 2, 3, 4]]})", "integer");
  ExpectRefused(R"({"id": "a", )" + base + R"(, "split": "dev"})", "train, test or validation");
  ExpectRefused(R"({"id": "a", )" + base + R"(, "sha256": "abc"})", "64 hex digits");
  ExpectRefused(R"({"id": "a", )" + base + R"(, "rejected": "yes"})", "true or false");
  ExpectRefused(R"({"id": "a", )" + base + R"(, "reject_reason": "x"})", "'rejected' is not");
}

TEST(ManifestTest, ReadsFilesSkippingCommentsAndRefusesRepeatedIds) {
  testing::TemporaryDirectory dir;
  const auto path = dir / "m.jsonl";
  testing::WriteTextFile(path,
                         "# pallets\n"
                         "\n"
                         R"({"id": "a", "class": "pallet", "source": "local", "path": "a.png"})"
                         "\r\n"
                         R"({"id": "b", "class": "pallet", "source": "local", "path": "b.png", "rejected": true})"
                         "\n");
  const Manifest manifest = ReadManifest(path);
  ASSERT_EQ(manifest.records.size(), 2u);
  EXPECT_EQ(manifest.records[1].line, 4);
  const ManifestCheckSummary summary = SummarizeManifest(manifest);
  EXPECT_EQ(summary.records, 2u);
  EXPECT_EQ(summary.rejected, 1u);
  EXPECT_EQ(summary.without_license, 2u);

  testing::WriteTextFile(path,
                         R"({"id": "a", "class": "pallet", "source": "local", "path": "a.png"})"
                         "\n"
                         R"({"id": "a", "class": "pallet", "source": "local", "path": "c.png"})"
                         "\n");
  try {
    ReadManifest(path);
    FAIL() << "repeated id accepted";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("m.jsonl:2"), std::string::npos) << error.what();
    EXPECT_NE(std::string(error.what()).find("first on line 1"), std::string::npos);
  }
  EXPECT_THROW(ReadManifest(dir / "missing.jsonl"), IoError);
}

TEST(ManifestTest, WriteThenReadRoundTrips) {
  testing::TemporaryDirectory dir;
  std::vector<ManifestRecord> records(3);
  for (int i = 0; i < 3; ++i) {
    records[i].id = "r" + std::to_string(i);
    records[i].class_name = "human";
    records[i].source = ImageSource::kBing;
    records[i].url = "https://example.org/" + std::to_string(i) + ".jpg";
  }
  WriteManifest(dir / "out.jsonl", records);
  const Manifest manifest = ReadManifest(dir / "out.jsonl");
  ASSERT_EQ(manifest.records.size(), 3u);
  EXPECT_EQ(manifest.records[2].url, "https://example.org/2.jpg");
}

TEST(ManifestTest, ValidIdsAreSafeFileNames) {
  EXPECT_TRUE(IsSafeName("imagenet-n03384352_1"));
  EXPECT_FALSE(IsSafeName(""));
  EXPECT_FALSE(IsSafeName(".."));
  EXPECT_FALSE(IsSafeName("a/b"));
  EXPECT_FALSE(IsSafeName("a\\b"));
  EXPECT_FALSE(IsSafeName(std::string(129, 'a')));
}

}  // namespace
}  // namespace woc
