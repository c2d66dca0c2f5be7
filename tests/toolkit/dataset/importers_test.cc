#include "woc/toolkit/dataset/importers.h"

#include <gtest/gtest.h>

#include <cstdlib>

#include "error_message.h"
#include "tar_writer.h"
#include "test_support.h"
#include "woc/runtime/base/error.h"

namespace woc {
namespace {

constexpr char kVoc[] = R"(<annotation>
  <folder>n03384352</folder><filename>n03384352_1</filename>
  <size><width>500</width><height>375</height><depth>3</depth></size>
  <object><name>n03384352</name><bndbox><xmin>11</xmin><ymin>21</ymin><xmax>300</xmax><ymax>400</ymax></bndbox></object>
  <object><name>n03384352</name><bndbox><xmin>1</xmin><ymin>1</ymin><xmax>50</xmax><ymax>60</ymax></bndbox></object>
</annotation>)";

constexpr char kInria[] = R"(# PASCAL Annotation Version 1.00

Image filename : "Train/pos/person_1.png"
Image size (X x Y x C) : 200 x 300 x 3
Database : "The INRIA Rhone-Alpes annotated person database"
Objects with ground truth : 2 { "PASperson" "PASperson" }
# Top left pixel co-ordinates : (0, 0)
Original label for object 1 "PASperson" : "UprightPerson"
Center point on object 1 "PASperson" (X, Y) : (50, 40)
Bounding box for object 1 "PASperson" (Xmin, Ymin) - (Xmax, Ymax) : (10, 20) - (99, 299)
Bounding box for object 2 "PASperson" (Xmin, Ymin) - (Xmax, Ymax) : (120, 30) - (250, 200)
)";

bool Skipped(const ImportResult& result, const std::string& where_part,
             const std::string& reason_part) {
  for (const ImportSkip& skip : result.skipped) {
    if (skip.where.find(where_part) != std::string::npos &&
        skip.reason.find(reason_part) != std::string::npos) {
      return true;
    }
  }
  return false;
}

std::string SkipList(const ImportResult& result) {
  std::string text;
  for (const ImportSkip& skip : result.skipped) text += skip.where + ": " + skip.reason + "\n";
  return text;
}

TEST(VocTest, ConvertsOneBasedInclusiveCornersAndClips) {
  const VocAnnotation annotation = ParseVocAnnotation(kVoc, "a.xml");
  EXPECT_EQ(annotation.filename, "n03384352_1");
  EXPECT_EQ(annotation.width, 500);
  ASSERT_EQ(annotation.objects.size(), 2u);
  EXPECT_EQ(annotation.objects[0].name, "n03384352");
  EXPECT_EQ(annotation.objects[0].box, (PixelBox{10, 20, 300, 375}));  // ymax clipped to 375.
  EXPECT_EQ(annotation.objects[1].box, (PixelBox{0, 0, 50, 60}));
}

TEST(VocTest, RefusesBrokenDocumentsNamingTheElement) {
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"<annotation><object>", "not valid XML"},
      {"<other/>", "<annotation>"},
      {"<annotation><object><name>x</name></object></annotation>", "object[0]: expected a <bndbox>"},
      {"<annotation><object><bndbox><xmin>a</xmin><ymin>1</ymin><xmax>2</xmax><ymax>2</ymax>"
       "</bndbox></object></annotation>",
       "object[0]/bndbox/xmin"},
      {"<annotation><object><bndbox><xmin>9</xmin><ymin>1</ymin><xmax>3</xmax><ymax>5</ymax>"
       "</bndbox></object></annotation>",
       "empty box"},
      {"<annotation><size><width>x</width></size></annotation>", "size/width"},
  };
  for (const auto& [xml, expected] : cases) {
    try {
      ParseVocAnnotation(xml, "bad.xml");
      ADD_FAILURE() << "accepted " << xml;
    } catch (const InputError& error) {
      EXPECT_NE(std::string(error.what()).find("bad.xml"), std::string::npos) << error.what();
      EXPECT_NE(std::string(error.what()).find(expected), std::string::npos) << error.what();
    }
  }
}

TEST(InriaTest, ParsesBoxesAsInclusiveCorners) {
  const InriaAnnotation annotation = ParseInriaAnnotation(kInria, "a.txt");
  EXPECT_EQ(annotation.image_filename, "Train/pos/person_1.png");
  EXPECT_EQ(annotation.width, 200);
  ASSERT_EQ(annotation.boxes.size(), 2u);
  EXPECT_EQ(annotation.boxes[0], (PixelBox{10, 20, 100, 300}));
  EXPECT_EQ(annotation.boxes[1], (PixelBox{120, 30, 200, 201}));  // Clipped to the width.
}

TEST(InriaTest, RefusesBrokenFilesWithLineNumbers) {
  std::string broken = kInria;
  broken.replace(broken.find("(10, 20) - (99, 299)"), 20, "(10, 20) - (99)");
  try {
    ParseInriaAnnotation(broken, "b.txt");
    FAIL() << "accepted";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("b.txt:10"), std::string::npos) << error.what();
  }
  EXPECT_THROW(ParseInriaAnnotation("Image filename : \"a.png\"\n", "c.txt"), InputError);
  std::string bad_size = kInria;
  bad_size.replace(bad_size.find("200 x 300 x 3"), 13, "200 by 300");
  try {
    ParseInriaAnnotation(bad_size, "d.txt");
    FAIL() << "accepted";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("d.txt:4"), std::string::npos) << error.what();
  }
}

TEST(BingTest, KeepsUsableResultsAndReportsTheRest) {
  const std::string response = R"({"_type": "Images", "value": [
    {"contentUrl": "https://img.example/a.jpg", "hostPageUrl": "https://page.example/a",
     "encodingFormat": "jpeg", "width": 640, "height": 480, "imageId": "ABC123", "name": "forklift"},
    {"hostPageUrl": "https://page.example/b"},
    {"contentUrl": "data:image/png;base64,xx"},
    7
  ]})";
  std::vector<ImportSkip> skipped;
  const auto images = ParseBingResponse(response, "bing.json", &skipped);
  ASSERT_EQ(images.size(), 1u);
  EXPECT_EQ(images[0].image_id, "ABC123");
  EXPECT_EQ(images[0].width, 640);
  ASSERT_EQ(skipped.size(), 3u);
  EXPECT_EQ(skipped[0].where, "bing.json: value[1]");
  EXPECT_EQ(skipped[0].reason, "no contentUrl");
  EXPECT_NE(skipped[1].reason.find("not http"), std::string::npos);
  EXPECT_THROW(ParseBingResponse("{\"value\": 3}", "x.json", nullptr), InputError);
  EXPECT_THROW(ParseBingResponse("{", "x.json", nullptr), InputError);
  // Regression: nlohmann throws out_of_range (not parse_error) for a number beyond double.
  EXPECT_THROW(ParseBingResponse(R"({"value": [{"width": 1e999}]})", "x.json", nullptr),
               InputError);
}

TEST(ImportImageNetTest, UrlListWithBoxesAndSkips) {
  testing::TemporaryDirectory dir;
  testing::WriteTextFile(dir / "urls.txt",
                         "n03384352_1\thttp://a.example/1.jpg\n"
                         "n03384352_2\thttp://a.example/2.jpg\n"
                         "no-tab-here\n"
                         "garbage_3\thttp://a.example/3.jpg\n"
                         "n03384352_4\tftp://a.example/4.jpg\n"
                         "n03384352_1\thttp://a.example/1-again.jpg\n"
                         "n99999999_5\thttp://other.example/5.jpg\n"
                         "n03384352_6\thttp://a.example/6.jpg\n");
  testing::WriteTextFile(dir / "boxes/n03384352/n03384352_1.xml", kVoc);
  testing::WriteTextFile(dir / "boxes/n03384352_6.xml", "<annotation><object>");
  ImageNetImportOptions options;
  options.wnids = {"n03384352"};
  options.boxes_dir = dir / "boxes";
  const ImportResult result = ImportImageNetUrls(dir / "urls.txt", options);
  ASSERT_EQ(result.records.size(), 2u) << SkipList(result);
  EXPECT_EQ(result.records[0].id, "imagenet-n03384352_1");
  EXPECT_EQ(result.records[0].boxes.size(), 2u);
  EXPECT_TRUE(result.records[1].boxes.empty());
  EXPECT_EQ(result.records[0].source, ImageSource::kImageNet);
  EXPECT_FALSE(result.records[0].license.empty());
  EXPECT_TRUE(Skipped(result, "urls.txt:3", "WNID_N")) << SkipList(result);
  EXPECT_TRUE(Skipped(result, "urls.txt:4", "not an ImageNet image name")) << SkipList(result);
  EXPECT_TRUE(Skipped(result, "urls.txt:5", "not an http(s) URL")) << SkipList(result);
  EXPECT_TRUE(Skipped(result, "urls.txt:6", "listed again")) << SkipList(result);
  EXPECT_TRUE(Skipped(result, "n03384352_6.xml", "not valid XML")) << SkipList(result);

  options.boxes_only = true;
  EXPECT_EQ(ImportImageNetUrls(dir / "urls.txt", options).records.size(), 1u);
}

TEST(ImportImageNetTest, LocalFolderAndTar) {
  testing::TemporaryDirectory dir;
  testing::WriteTextFile(dir / "synset/n03384352_10.JPEG", "x");
  testing::WriteTextFile(dir / "synset/n03384352_11.JPEG", "x");
  testing::WriteTextFile(dir / "synset/readme.txt", "x");
  ImageNetImportOptions options;
  ImportResult result = ImportImageNetLocal(dir / "synset", options);
  ASSERT_EQ(result.records.size(), 2u);
  EXPECT_FALSE(result.records[0].path.empty());
  EXPECT_TRUE(Skipped(result, "readme.txt", "not an image"));

  const std::string command = "tar -cf '" + (dir / "synset.tar").string() + "' -C '" +
                              (dir / "synset").string() + "' n03384352_10.JPEG n03384352_11.JPEG";
  ASSERT_EQ(std::system(command.c_str()), 0);
  result = ImportImageNetLocal(dir / "synset.tar", options);
  ASSERT_EQ(result.records.size(), 2u);
  EXPECT_EQ(result.records[1].member, "n03384352_11.JPEG");
  EXPECT_FALSE(result.records[1].archive.empty());
}

// The tar is read by TarIndex's rules (tar_reader_test checks them in full): type '7' is a file,
// "./" is removed, a name occurs once, and an archive without end blocks is complete.
TEST(ImportImageNetTest, TarMembersFollowTheTarReaderRules) {
  testing::TemporaryDirectory dir;
  testing::WriteTextFile(dir / "synset.tar",
                         testing::TarMemberBytes("./n03384352_1.JPEG", "a") +
                             testing::TarMemberBytes("n03384352_2.JPEG", "b", '7') +
                             testing::TarMemberBytes("n03384352_3.JPEG", "", '2') +
                             testing::TarMemberBytes("n03384352_1.JPEG", "c"));
  const ImportResult result = ImportImageNetLocal(dir / "synset.tar", ImageNetImportOptions{});
  ASSERT_EQ(result.records.size(), 2u) << SkipList(result);
  EXPECT_EQ(result.records[0].member, "n03384352_2.JPEG");
  EXPECT_EQ(result.records[1].member, "n03384352_1.JPEG");
  EXPECT_EQ(result.records[1].id, "imagenet-n03384352_1");

  testing::WriteTextFile(dir / "not.tar", std::string(1024, 'x'));
  const std::string message =
      testing::ErrorMessage([&] { ImportImageNetLocal(dir / "not.tar", ImageNetImportOptions{}); });
  EXPECT_EQ(message.rfind((dir / "not.tar").string() + ": byte 0: not a tar archive", 0), 0u)
      << message;
}

TEST(ImportInriaTest, ReadsTheDatasetLayout) {
  testing::TemporaryDirectory dir;
  testing::WriteTextFile(dir / "Train/annotations/person_1.txt", kInria);
  testing::WriteTextFile(dir / "Train/pos/person_1.png", "png");
  std::string missing = kInria;
  missing.replace(missing.find("person_1.png"), 12, "person_9.png");
  testing::WriteTextFile(dir / "Train/annotations/person_9.txt", missing);
  testing::WriteTextFile(dir / "Train/annotations/broken.txt", "nothing useful");
  InriaImportOptions options;
  const ImportResult result = ImportInria(dir.path(), options);
  ASSERT_EQ(result.records.size(), 1u) << SkipList(result);
  EXPECT_EQ(result.records[0].class_name, "human");
  EXPECT_EQ(result.records[0].source, ImageSource::kInria);
  EXPECT_EQ(result.records[0].boxes.size(), 2u);
  EXPECT_TRUE(IsSafeName(result.records[0].id));
  EXPECT_TRUE(Skipped(result, "person_9.txt", "image not found")) << SkipList(result);
  EXPECT_TRUE(Skipped(result, "broken.txt", "PASCAL Annotation")) << SkipList(result);
  EXPECT_TRUE(Skipped(result, "Test", "no annotations folder")) << SkipList(result);
  EXPECT_THROW(ImportInria(dir / "Train/pos", options), InputError);
}

TEST(ImportBingTest, RecordsFromSavedResponses) {
  testing::TemporaryDirectory dir;
  testing::WriteTextFile(dir / "r1.json",
                         R"({"value": [{"contentUrl": "https://i.example/a.jpg", "imageId": "X/1",
                             "hostPageUrl": "https://p.example/a"},
                            {"contentUrl": "https://i.example/a.jpg", "imageId": "X2"}]})");
  BingImportOptions options;
  options.class_name = "pallet";
  const ImportResult result = ImportBingResponses({dir / "r1.json"}, options);
  ASSERT_EQ(result.records.size(), 1u);
  EXPECT_EQ(result.records[0].id, "bing-X_1");
  EXPECT_EQ(result.records[0].attribution, "https://p.example/a");
  EXPECT_TRUE(Skipped(result, "r1.json", "listed again"));
  EXPECT_THROW(ImportBingResponses({dir / "r1.json"}, BingImportOptions{}), UsageError);
}

TEST(ImportPlainTest, UrlListAndFolder) {
  testing::TemporaryDirectory dir;
  testing::WriteTextFile(dir / "urls.txt",
                         "# queries: forklift warehouse\nhttps://a.example/1.jpg\n"
                         "not a url\nhttps://a.example/1.jpg\n");
  PlainImportOptions options;
  options.class_name = "forklift";
  options.source = ImageSource::kWeb;  // What `woc dataset import --from urls` gives them.
  ImportResult result = ImportUrlList(dir / "urls.txt", options);
  ASSERT_EQ(result.records.size(), 1u);
  EXPECT_EQ(result.records[0].source, ImageSource::kWeb);
  EXPECT_EQ(result.records[0].id.rfind("web-", 0), 0u) << result.records[0].id;
  EXPECT_TRUE(Skipped(result, "urls.txt:3", "not an http(s) URL"));
  EXPECT_TRUE(Skipped(result, "urls.txt:4", "listed again"));

  testing::WriteTextFile(dir / "photos/b.png", "x");
  testing::WriteTextFile(dir / "photos/sub dir/a b.JPG", "x");
  testing::WriteTextFile(dir / "photos/notes.md", "x");
  testing::WriteTextFile(dir / "photos/c\xff.png", "x");
  options.source = ImageSource::kLocal;
  result = ImportFolder(dir / "photos", options);
  ASSERT_EQ(result.records.size(), 2u);
  EXPECT_EQ(result.records[0].id, "local-b");
  EXPECT_EQ(result.records[1].id, "local-sub_dir_a_b");
  EXPECT_TRUE(Skipped(result, "notes.md", "not an image"));
  // A name that is not UTF-8 cannot go into a manifest (JSON) as it is: skipped, named with the
  // documented escape; the manifest of the rest can be written.
  EXPECT_TRUE(Skipped(result, "c\\xFF.png", "not valid UTF-8"));
  EXPECT_NO_THROW(WriteManifest(dir / "m.jsonl", result.records));
}

// A short, printable rendering: no control byte, no byte that is not UTF-8, no long run of text.
bool IsShortAndPrintable(const std::string& text, size_t max_size) {
  if (text.size() > max_size) return false;
  for (size_t i = 0; i < text.size(); ++i) {
    const auto byte = static_cast<unsigned char>(text[i]);
    if (byte < 0x20 || byte == 0x7F) return false;
    if (byte < 0x80) continue;
    // Only the replacement character U+FFFD (EF BF BD) stands for the bytes that were not UTF-8.
    if (text.compare(i, 3, "\xEF\xBF\xBD") != 0) return false;
    i += 2;
  }
  return true;
}

TEST(ImportMessagesTest, QuoteAShortPrintablePrefixOfBinaryInput) {
  testing::TemporaryDirectory dir;
  std::string binary = "\x89PNG\r\x1A\x01\x02\xff\xfe\x1b[31m";
  binary += std::string(5000, '\xC3');
  testing::WriteTextFile(dir / "urls.txt", binary + "\nhttps://a.example/1.jpg\n");
  PlainImportOptions options;
  options.class_name = "forklift";
  options.source = ImageSource::kWeb;
  ImportResult result = ImportUrlList(dir / "urls.txt", options);
  ASSERT_EQ(result.skipped.size(), 1u);
  EXPECT_TRUE(Skipped(result, "urls.txt:1", "not an http(s) URL")) << SkipList(result);
  EXPECT_TRUE(IsShortAndPrintable(result.skipped[0].reason, 120)) << result.skipped[0].reason;
  EXPECT_NE(result.skipped[0].reason.find("PNG"), std::string::npos) << result.skipped[0].reason;

  testing::WriteTextFile(dir / "imagenet.txt", binary + "\tftp://x\nn1_1\t" + binary + "\n");
  result = ImportImageNetUrls(dir / "imagenet.txt", ImageNetImportOptions{});
  ASSERT_EQ(result.skipped.size(), 2u) << SkipList(result);
  for (const ImportSkip& skip : result.skipped) {
    EXPECT_TRUE(IsShortAndPrintable(skip.reason, 120)) << skip.reason;
  }

  std::string inria = kInria;
  inria.replace(inria.find("200 x 300 x 3"), 13, binary);
  const std::string message = testing::ErrorMessage([&] { ParseInriaAnnotation(inria, "bin.txt"); });
  EXPECT_NE(message.find("bin.txt:4"), std::string::npos) << message;
  EXPECT_TRUE(IsShortAndPrintable(message, 200)) << message;
}

TEST(CheckImportOutputTest, RefusesToOverwriteAnInput) {
  testing::TemporaryDirectory dir;
  testing::WriteTextFile(dir / "urls.txt", "https://a.example/1.jpg\n");
  std::filesystem::create_symlink(dir / "urls.txt", dir / "link.txt");
  for (const std::filesystem::path& out :
       {dir / "urls.txt", dir / "sub/../urls.txt", dir / "./urls.txt", dir / "link.txt"}) {
    EXPECT_THROW(CheckImportOutput({dir / "other.txt", dir / "urls.txt"}, {}, out), UsageError)
        << out;
  }
  // Not written yet: the resolved names still tell.
  EXPECT_THROW(CheckImportOutput({dir / "later.jsonl"}, {}, dir / "x/../later.jsonl"), UsageError);
  const std::string message =
      testing::ErrorMessage([&] { CheckImportOutput({dir / "urls.txt"}, {}, dir / "urls.txt"); });
  EXPECT_NE(message.find("overwrite"), std::string::npos) << message;
  EXPECT_NO_THROW(CheckImportOutput({dir / "urls.txt"}, {}, dir / "m.jsonl"));

  // A folder may hold the manifest, but not in place of one of the images it lists.
  testing::WriteTextFile(dir / "photos/a.png", "x");
  PlainImportOptions options;
  options.class_name = "pallet";
  const ImportResult photos = ImportFolder(dir / "photos", options);
  EXPECT_NO_THROW(CheckImportOutput({dir / "photos"}, photos.records, dir / "photos/m.jsonl"));
  EXPECT_THROW(CheckImportOutput({dir / "photos"}, photos.records, dir / "photos/./a.png"),
               UsageError);
  ManifestRecord relative;
  relative.id = "r";
  relative.path = "a.png";  // Relative to the manifest's folder.
  EXPECT_THROW(CheckImportOutput({}, {relative}, dir / "photos/a.png"), UsageError);
}

TEST(SanitizeIdTest, AlwaysGivesValidUniqueIds) {
  EXPECT_EQ(SanitizeIdPart("a/b c"), "a_b_c");
  EXPECT_TRUE(IsSafeName(SanitizeIdPart("...")));
  EXPECT_TRUE(IsSafeName(SanitizeIdPart(std::string(300, '/'))));
  EXPECT_NE(SanitizeIdPart(std::string(100, 'a') + "1"), SanitizeIdPart(std::string(100, 'a') + "2"));
}

}  // namespace
}  // namespace woc
