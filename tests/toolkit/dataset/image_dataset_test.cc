// Reading datasets: the two folder forms, the index.jsonl, and every refused input. Includes a
// fuzz-style test of the index parser: random and mutated lines must end in a clean InputError.
#include "woc/toolkit/dataset/image_dataset.h"

#include <gtest/gtest.h>
#include <map>
#include <random>
#include <set>

#include "error_message.h"
#include "fake_feature_extractor.h"
#include "test_support.h"

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/sha256.h"

namespace woc {
namespace {

namespace fs = std::filesystem;
using testing::TemporaryDirectory;
using testing::WriteTextFile;

TEST(ImageDatasetTest, ReadsClassFoldersSortedWithIdsFromPaths) {
  TemporaryDirectory dir;
  testing::WriteRandomPng(dir / "pallet/b.png", 1);
  testing::WriteRandomPng(dir / "pallet/a.PNG", 2);
  testing::WriteRandomPng(dir / "forklift/z.png", 3);
  WriteTextFile(dir / "forklift/notes.txt", "not an image");
  WriteTextFile(dir / "forklift/.hidden.png", "hidden");
  const ImageDataset dataset = ReadImageDataset(dir.path());
  EXPECT_EQ(dataset.layout, DatasetLayout::kClassFolders);
  ASSERT_EQ(dataset.class_names, (std::vector<std::string>{"forklift", "pallet"}));
  ASSERT_EQ(dataset.images.size(), 3u);
  EXPECT_EQ(dataset.images[0].id, "forklift/z.png");
  EXPECT_EQ(dataset.images[0].label, 0);
  EXPECT_EQ(dataset.images[1].id, "pallet/a.PNG");
  EXPECT_EQ(dataset.images[2].id, "pallet/b.png");
  EXPECT_EQ(dataset.images[2].label, 1);
  EXPECT_EQ(dataset.images[2].split, "");
  EXPECT_EQ(dataset.images[2].relative_path, "pallet/b.png");
  EXPECT_TRUE(dataset.images[2].path.is_absolute());
  EXPECT_TRUE(fs::exists(dataset.images[2].path));
  EXPECT_TRUE(dataset.images[2].sha256.empty());
}

TEST(ImageDatasetTest, ReadsSplitFoldersAndHonoursClassOrder) {
  TemporaryDirectory dir;
  testing::WriteRandomPng(dir / "train/human/1.png", 1);
  testing::WriteRandomPng(dir / "train/pallet/2.jpg", 2);
  testing::WriteRandomPng(dir / "test/human/3.png", 3);
  ImageDatasetOptions options;
  options.class_names = {"pallet", "human", "forklift"};
  const ImageDataset dataset = ReadImageDataset(dir.path(), options);
  EXPECT_EQ(dataset.layout, DatasetLayout::kSplitClassFolders);
  EXPECT_EQ(dataset.class_names, options.class_names);
  ASSERT_EQ(dataset.images.size(), 3u);
  EXPECT_EQ(dataset.images[0].id, "test/human/3.png");
  EXPECT_EQ(dataset.images[0].split, "test");
  EXPECT_EQ(dataset.images[0].label, 1);
  EXPECT_EQ(dataset.images[2].class_name, "pallet");
  EXPECT_EQ(dataset.images[2].label, 0);

  options.class_names = {"forklift", "human"};
  const std::string message = testing::ErrorMessage([&] { ReadImageDataset(dir.path(), options); });
  EXPECT_NE(message.find("'pallet'"), std::string::npos) << message;
  EXPECT_NE(message.find("train/pallet/2.jpg"), std::string::npos) << message;
}

TEST(ImageDatasetTest, RefusesEmptyMixedAndMissingDatasets) {
  TemporaryDirectory dir;
  EXPECT_THROW(ReadImageDataset(dir / "missing"), IoError);
  std::string message = testing::ErrorMessage([&] { ReadImageDataset(dir / "missing"); });
  EXPECT_NE(message.find("missing"), std::string::npos) << message;

  fs::create_directories(dir / "empty/forklift");
  EXPECT_THROW(ReadImageDataset(dir / "empty"), InputError);
  message = testing::ErrorMessage([&] { ReadImageDataset(dir / "empty"); });
  EXPECT_NE(message.find("at least one image"), std::string::npos) << message;

  testing::WriteRandomPng(dir / "flat/a.png", 1);
  message = testing::ErrorMessage([&] { ReadImageDataset(dir / "flat"); });
  EXPECT_NE(message.find("flat"), std::string::npos) << message;
  EXPECT_NE(message.find("no sub-folders"), std::string::npos) << message;

  testing::WriteRandomPng(dir / "mixed/pallet/a.png", 1);
  testing::WriteRandomPng(dir / "mixed/train/human/b.png", 2);
  EXPECT_THROW(ReadImageDataset(dir / "mixed"), InputError);
  message = testing::ErrorMessage([&] { ReadImageDataset(dir / "mixed"); });
  EXPECT_NE(message.find("'pallet' holds images"), std::string::npos) << message;

  ImageDatasetOptions bad;
  bad.class_names = {"a", "a"};
  EXPECT_THROW(bad.Check(), UsageError);
  bad.class_names = {};
  bad.extensions = {"png"};
  EXPECT_THROW(bad.Check(), UsageError);
  EXPECT_THROW(DatasetLayoutFromString("folders"), UsageError);
  for (DatasetLayout layout : {DatasetLayout::kAuto,
                               DatasetLayout::kIndex,
                               DatasetLayout::kClassFolders,
                               DatasetLayout::kSplitClassFolders}) {
    EXPECT_EQ(DatasetLayoutFromString(ToString(layout)), layout);
  }
}

TEST(ImageDatasetTest, ReadsTheIndex) {
  TemporaryDirectory dir;
  const std::string sha_a(64, 'a');
  const std::string sha_b = Sha256Hex("b");
  WriteTextFile(dir / "index.jsonl",
                "{\"id\": \"img-2\", \"class\": \"human\", \"split\": \"test\", \"path\": "
                "\"images/b.png\", \"sha256\": \"" +
                    sha_b +
                    "\", \"source\": \"inria\"}\n"
                    "\n"
                    "{\"id\": \"img-1\", \"class\": \"forklift\", \"split\": \"train\", \"path\": "
                    "\"images/./a.png\", \"sha256\": \"" +
                    std::string(64, 'A') + "\"}\r\n");
  const ImageDataset dataset = ReadImageDataset(dir.path());
  EXPECT_EQ(dataset.layout, DatasetLayout::kIndex);
  EXPECT_EQ(dataset.class_names, (std::vector<std::string>{"forklift", "human"}));
  ASSERT_EQ(dataset.images.size(), 2u);
  EXPECT_EQ(dataset.images[0].id, "img-1");
  EXPECT_EQ(dataset.images[0].relative_path, "images/a.png");
  EXPECT_EQ(dataset.images[0].sha256, sha_a);
  EXPECT_EQ(dataset.images[0].path, dataset.root / "images/a.png");
  EXPECT_EQ(dataset.images[1].split, "test");
  EXPECT_EQ(dataset.images[1].label, 1);
  EXPECT_EQ(dataset.images[1].sha256, sha_b);
}

TEST(ImageDatasetTest, ReadsTheIndexGroupAndRefusesOtherTypes) {
  TemporaryDirectory dir;
  const std::string sha = Sha256Hex("x");
  auto record = [&](const std::string& id, const std::string& group_field) {
    return "{\"id\":\"" + id + "\",\"class\":\"pallet\",\"split\":\"train\",\"path\":\"" + id +
           ".png\",\"sha256\":\"" + sha + "\"" + group_field + "}\n";
  };
  WriteTextFile(dir / "index.jsonl",
                record("a", ",\"group\":\"photo-1\"") + record("b", ",\"group\":\"photo-1\"") +
                    record("c", "") + record("d", ",\"group\":\"\""));
  const ImageDataset dataset = ReadImageDataset(dir.path());
  ASSERT_EQ(dataset.images.size(), 4u);
  EXPECT_EQ(dataset.images[0].group, "photo-1");
  EXPECT_EQ(dataset.images[1].group, "photo-1");
  EXPECT_EQ(dataset.images[2].group, "");
  EXPECT_EQ(dataset.images[3].group, "");
  EXPECT_TRUE(dataset.groups_file.path.empty());

  for (const std::string& bad : {std::string("7"), std::string("null"), std::string("[\"p\"]")}) {
    const std::string text = record("a", "") + record("b", ",\"group\":" + bad);
    const std::string message =
        testing::ErrorMessage([&] { ParseDatasetIndex(text, "data/index.jsonl"); });
    EXPECT_NE(message.find("data/index.jsonl:2: id 'b': expected a string for \"group\""),
              std::string::npos)
        << message;
    EXPECT_THROW(ParseDatasetIndex(text, "data/index.jsonl"), InputError);
  }
}

// ROOT/SPLIT/CLASS/*.png as in ../shared/realdata/crops, for the groups-file tests.
void MakeCropFolders(const fs::path& root) {
  testing::WriteRandomPng(root / "train/forklift/a.png", 1);
  testing::WriteRandomPng(root / "train/forklift/b.png", 2);
  testing::WriteRandomPng(root / "train/human/c.png", 3);
  testing::WriteRandomPng(root / "test/pallet/d.png", 4);
  testing::WriteRandomPng(root / "train/pallet/e.png", 5);
}

TEST(ImageDatasetTest, GroupsFileGivesFolderImagesTheirPhoto) {
  TemporaryDirectory dir;
  MakeCropFolders(dir / "crops");
  // Paths relative to the CSV's folder, as in ../shared/realdata/crops.csv; a path may be
  // written unnormalised, listed twice with the same group, or name no image of the dataset.
  WriteTextFile(dir / "crops.csv",
                "path,split,photo,box_in_photo\r\n"
                "crops/train/forklift/a.png,train,fk:1,\"28,0,416,381\"\r\n"
                "crops/train/./forklift/b.png,train,fk:1,\"0,0,5,5\"\r\n"
                "crops/train/human/c.png,train,fk:2,\"1,1,2,2\"\r\n"
                "crops/test/pallet/d.png,test,,\"1,1,2,2\"\r\n"
                "crops/test/pallet/gone.png,test,fk:9,\"1,1,2,2\"\r\n"
                "crops/train/forklift/a.png,train,fk:1,\"28,0,416,381\"\r\n");
  ImageDatasetOptions options;
  options.groups_file = dir / "crops.csv";
  const ImageDataset dataset = ReadImageDataset(dir / "crops", options);
  std::map<std::string, std::string> groups;
  for (const DatasetImage& image : dataset.images) groups[image.id] = image.group;
  EXPECT_EQ(groups,
            (std::map<std::string, std::string>{{"test/pallet/d.png", ""},
                                                {"train/forklift/a.png", "fk:1"},
                                                {"train/forklift/b.png", "fk:1"},
                                                {"train/human/c.png", "fk:2"},
                                                {"train/pallet/e.png", ""}}));
  const DatasetGroupsFile& file = dataset.groups_file;
  EXPECT_EQ(file.path, dir / "crops.csv");
  EXPECT_EQ(file.column, "photo");
  EXPECT_EQ(file.rows, 6u);
  EXPECT_EQ(file.paths_not_in_dataset, 1u);  // gone.png
  EXPECT_EQ(file.images_listed, 4u);
  EXPECT_EQ(file.images_unlisted, 1u);  // e.png

  // A "group" column wins over "photo".
  WriteTextFile(dir / "both.csv", "photo,path,group\nfk:1,crops/train/human/c.png,person-7\n");
  options.groups_file = dir / "both.csv";
  const ImageDataset both = ReadImageDataset(dir / "crops", options);
  EXPECT_EQ(both.groups_file.column, "group");
  ASSERT_EQ(both.images[3].id, "train/human/c.png");
  EXPECT_EQ(both.images[3].group, "person-7");
  EXPECT_EQ(both.groups_file.images_unlisted, 4u);
}

// Path cells are only matched against the dataset's images: one that leaves the CSV's folder,
// is absolute, or holds a NUL or invalid UTF-8 matches nothing and is counted, never opened.
TEST(ImageDatasetTest, GroupsFilePathsOutsideTheDatasetOnlyFailToMatch) {
  TemporaryDirectory dir;
  MakeCropFolders(dir / "set/crops");
  WriteTextFile(dir / "outside.png", "not an image");
  WriteTextFile(dir / "set/groups.csv",
                "path,group\n"
                "../outside.png,g1\n"
                "crops/../../outside.png,g1\n"
                "/etc/passwd,g3\n"
                "crops/train/human/c" + std::string(1, '\0') + ".png,g4\n"
                "crops/train/human/\xFF.png,g5\n"
                "crops/train/human/c.png,g6\n");
  ImageDatasetOptions options;
  options.groups_file = dir / "set/groups.csv";
  const ImageDataset dataset = ReadImageDataset(dir / "set/crops", options);
  const DatasetGroupsFile& file = dataset.groups_file;
  EXPECT_EQ(file.rows, 6u);
  EXPECT_EQ(file.paths_not_in_dataset, 4u);  // The two outside.png rows are one path.
  EXPECT_EQ(file.images_listed, 1u);
  ASSERT_EQ(dataset.images.size(), 5u);
  for (const DatasetImage& image : dataset.images) {
    EXPECT_EQ(image.group, image.id == "train/human/c.png" ? "g6" : "") << image.id;
    EXPECT_EQ(image.path.parent_path().parent_path().parent_path(), dir / "set/crops");
  }
}

TEST(ImageDatasetTest, FlipAugmentationAddsAMirrorTwinInTheOriginalsGroup) {
  TemporaryDirectory dir;
  MakeCropFolders(dir / "crops");
  WriteTextFile(dir / "crops.csv",
                "path,photo\ncrops/train/forklift/a.png,fk:1\ncrops/train/forklift/b.png,fk:1\n");
  ImageDatasetOptions options;
  options.groups_file = dir / "crops.csv";
  const ImageDataset plain = ReadImageDataset(dir / "crops", options);
  options.augmentation = Augmentation::kFlip;
  const ImageDataset dataset = ReadImageDataset(dir / "crops", options);
  ASSERT_EQ(dataset.images.size(), 2 * plain.images.size());
  for (size_t i = 0; i < plain.images.size(); ++i) {
    const DatasetImage& original = dataset.images[2 * i];
    const DatasetImage& twin = dataset.images[2 * i + 1];
    EXPECT_EQ(original.id, plain.images[i].id);
    EXPECT_EQ(original.augmentation, "");
    EXPECT_EQ(original.group, plain.images[i].group);
    EXPECT_EQ(twin.id, original.id + "#flip");
    EXPECT_EQ(twin.augmentation, "flip");
    EXPECT_EQ(twin.path, original.path);
    EXPECT_EQ(twin.relative_path, original.relative_path);
    EXPECT_EQ(twin.class_name, original.class_name);
    EXPECT_EQ(twin.label, original.label);
    EXPECT_EQ(twin.split, original.split);
    EXPECT_EQ(twin.sha256, original.sha256);
    // The groups file's photo; an image without one has none, and so has its twin (training
    // ties a twin to its original's fold by id, groups or not: svm_training.h).
    EXPECT_EQ(twin.group, original.group) << twin.id;
    EXPECT_EQ(OriginalImageId(twin.id, twin.augmentation), original.id);
  }
  ASSERT_EQ(dataset.images[3].id, "train/forklift/a.png#flip");
  EXPECT_EQ(dataset.images[3].group, "fk:1");
  ASSERT_EQ(dataset.images[1].id, "test/pallet/d.png#flip");
  EXPECT_EQ(dataset.images[1].group, "");

  // The index form, and ids whose twins do not sort right after them.
  const std::string sha = Sha256Hex("x");
  auto record = [&](const std::string& id, const std::string& group) {
    return "{\"id\":\"" + id + "\",\"class\":\"pallet\",\"split\":\"train\",\"path\":\"" + id +
           ".png\",\"sha256\":\"" + sha + "\",\"group\":\"" + group + "\"}\n";
  };
  WriteTextFile(dir / "index/index.jsonl", record("a", "p") + record("a!b", ""));
  ImageDatasetOptions flip;
  flip.augmentation = Augmentation::kFlip;
  std::vector<std::pair<std::string, std::string>> ids;
  for (const DatasetImage& image : ReadImageDataset(dir / "index", flip).images) {
    ids.emplace_back(image.id, image.group);
  }
  EXPECT_EQ(ids,
            (std::vector<std::pair<std::string, std::string>>{
                {"a", "p"}, {"a!b", ""}, {"a!b#flip", ""}, {"a#flip", "p"}}));

  // An image whose id is another's twin's is refused, naming both.
  WriteTextFile(dir / "index/index.jsonl", record("a", "") + record("a#flip", ""));
  EXPECT_EQ(ReadImageDataset(dir / "index").images.size(), 2u);
  const std::string message =
      testing::ErrorMessage([&] { ReadImageDataset(dir / "index", flip); });
  EXPECT_NE(message.find("image 'a#flip': expected no image id ending in \"#flip\" (the ids of "
                         "the mirror images of --augment flip), found image 'a#flip' beside "
                         "image 'a'"),
            std::string::npos)
      << message;
  EXPECT_NE(message.find("index.jsonl"), std::string::npos) << message;
}

TEST(ImageDatasetTest, AugmentationNamesAndIdsGoBothWays) {
  EXPECT_EQ(ToString(Augmentation::kNone), "none");
  EXPECT_EQ(ToString(Augmentation::kFlip), "flip");
  EXPECT_EQ(AugmentationFromString("flip"), Augmentation::kFlip);
  EXPECT_EQ(AugmentationFromString("none"), Augmentation::kNone);
  const std::string message = testing::ErrorMessage([] { AugmentationFromString("mirror"); });
  EXPECT_NE(message.find("expected an augmentation (none, flip), found 'mirror'"),
            std::string::npos)
      << message;
  EXPECT_THROW(AugmentationFromString("mirror"), UsageError);
  EXPECT_EQ(AugmentedImageId("a/b.png", Augmentation::kFlip), "a/b.png#flip");
  EXPECT_EQ(AugmentedImageId("a/b.png", Augmentation::kNone), "a/b.png");
  EXPECT_EQ(OriginalImageId("a/b.png#flip", "flip"), "a/b.png");
  EXPECT_EQ(OriginalImageId("a/b.png", ""), "a/b.png");
  EXPECT_EQ(OriginalImageId("a/b.png", "flip"), "");
  EXPECT_EQ(OriginalImageId("#flip", "flip"), "");
}

TEST(ImageDatasetTest, RefusesBadGroupsFilesNamingTheFileAndLine) {
  TemporaryDirectory dir;
  MakeCropFolders(dir / "crops");
  const std::string csv = (dir / "groups.csv").string();
  auto refusal = [&](const std::string& text) {
    WriteTextFile(csv, text);
    ImageDatasetOptions options;
    options.groups_file = csv;
    return testing::ErrorMessage([&] { ReadImageDataset(dir / "crops", options); });
  };
  const std::vector<std::pair<std::string, std::string>> bad = {
      {"file,photo\ncrops/train/human/c.png,p\n",
       csv + ":1: expected a header with the columns \"path\" and \"group\" (or \"photo\"), "
             "found the columns file, photo"},
      {"path,split\ncrops/train/human/c.png,train\n", "found the columns path, split"},
      {"path,photo\ncrops/train/human/c.png,p1\ncrops/train/forklift/a.png\n",
       csv + ":3: expected 2 fields, as the header on line 1 has, found 1"},
      {"path,photo\ncrops/train/human/c.png,p1\ncrops/train/./human/c.png,p2\n",
       csv + ":3: path 'crops/train/./human/c.png': expected one group per image, found 'p2' "
             "here and 'p1' on line 2"},
      {"path,photo\n,p1\n", csv + ":2: expected an image path in column \"path\""},
      {"path,photo\n\"crops/a.png,p1\n", csv + ":2: field 1: expected a closing quote"},
  };
  for (const auto& [text, expected] : bad) {
    const std::string message = refusal(text);
    EXPECT_NE(message.find(expected), std::string::npos) << message;
  }
  ImageDatasetOptions missing;
  missing.groups_file = dir / "missing.csv";
  EXPECT_THROW(ReadImageDataset(dir / "crops", missing), IoError);

  // A groups file may not contradict the index's own group for an image.
  const std::string sha = Sha256Hex("x");
  const std::string record = "{\"id\":\"a\",\"class\":\"pallet\",\"split\":\"train\","
                             "\"path\":\"a.png\",\"sha256\":\"" + sha + "\",\"group\":\"g1\"}\n";
  WriteTextFile(dir / "indexed/index.jsonl", record);
  WriteTextFile(dir / "indexed/agree.csv", "path,group\na.png,g1\n");
  ImageDatasetOptions options;
  options.groups_file = dir / "indexed/agree.csv";
  EXPECT_EQ(ReadImageDataset(dir / "indexed", options).images[0].group, "g1");
  WriteTextFile(dir / "indexed/other.csv", "path,group\na.png,g2\n");
  options.groups_file = dir / "indexed/other.csv";
  const std::string message =
      testing::ErrorMessage([&] { ReadImageDataset(dir / "indexed", options); });
  EXPECT_NE(message.find("other.csv:2: expected the group the dataset index gives image 'a' "
                         "('g1'), found 'g2'"),
            std::string::npos)
      << message;
}

struct BadLine {
  std::string line;
  std::string expected_text;
};

TEST(ImageDatasetTest, RefusesBadIndexRecordsNamingTheLine) {
  const std::string sha = Sha256Hex("x");
  auto record = [&](const std::string& id, const std::string& path, const std::string& digest) {
    return "{\"id\":\"" + id + "\",\"class\":\"pallet\",\"split\":\"train\",\"path\":\"" + path +
           "\",\"sha256\":\"" + digest + "\"}";
  };
  const std::vector<BadLine> bad = {
      {"{not json", "not valid JSON: parse error at line 1, column 3"},
      {"[1, 2]", "found array"},
      {"{\"class\":\"pallet\",\"split\":\"\",\"path\":\"a.png\",\"sha256\":\"" + sha + "\"}",
       "field \"id\""},
      {"{\"id\":7,\"class\":\"pallet\",\"split\":\"\",\"path\":\"a.png\",\"sha256\":\"" + sha +
           "\"}",
       "a string for \"id\""},
      {"{\"id\":\"a\",\"class\":\"\",\"split\":\"\",\"path\":\"a.png\",\"sha256\":\"" + sha + "\"}",
       "non-empty \"class\""},
      {"{\"id\":\"a\",\"class\":\"pallet\",\"path\":\"a.png\",\"sha256\":\"" + sha + "\"}",
       "field \"split\""},
      {record("a", "../outside.png", sha), "'../outside.png'"},
      {record("a", "/etc/passwd", sha), "'/etc/passwd'"},
      {record("a", "a/../../b.png", sha), "a relative path inside"},
      {record("a", "a.png", "1234"), "64 hex digits"},
      {record("a", "a.png", std::string(63, 'a') + "g"), "64 hex digits"},
  };
  for (const BadLine& entry : bad) {
    const std::string text = record("first", "first.png", sha) + "\n" + entry.line + "\n";
    try {
      ParseDatasetIndex(text, "data/index.jsonl");
      ADD_FAILURE() << "accepted: " << entry.line;
    } catch (const InputError& error) {
      EXPECT_EQ(error.context().file, "data/index.jsonl");
      EXPECT_EQ(error.context().line, 2) << entry.line;
      const std::string message = error.what();
      EXPECT_NE(message.find("data/index.jsonl:2"), std::string::npos) << message;
      EXPECT_NE(message.find(entry.expected_text), std::string::npos) << message;
    }
  }
  const std::string duplicate_id =
      record("a", "a.png", sha) + "\n" + record("a", "b.png", sha) + "\n";
  std::string message = testing::ErrorMessage([&] { ParseDatasetIndex(duplicate_id, "i.jsonl"); });
  EXPECT_NE(message.find("i.jsonl:2"), std::string::npos) << message;
  EXPECT_NE(message.find("also on line 1"), std::string::npos) << message;
  const std::string duplicate_path =
      record("a", "x/a.png", sha) + "\n" + record("b", "x//a.png", sha) + "\n";
  message = testing::ErrorMessage([&] { ParseDatasetIndex(duplicate_path, "i.jsonl"); });
  EXPECT_NE(message.find("each path once"), std::string::npos) << message;

  TemporaryDirectory dir;
  WriteTextFile(dir / "index.jsonl", "\n\n");
  message = testing::ErrorMessage([&] { ReadImageDataset(dir.path()); });
  EXPECT_NE(message.find("index.jsonl"), std::string::npos) << message;
  EXPECT_NE(message.find("at least one image"), std::string::npos) << message;
}

// Random bytes and mutations of valid records: the parser either accepts a line or throws an
// InputError that names the file and a line that exists; nothing else escapes and nothing
// crashes.
TEST(ImageDatasetTest, IndexParserSurvivesRandomAndMutatedLines) {
  std::mt19937 random(20240611);
  const std::string valid =
      "{\"id\":\"img-1\",\"class\":\"human\",\"split\":\"train\","
      "\"path\":\"images/a.png\",\"sha256\":\"" +
      Sha256Hex("a") + "\",\"crop\":[1,2,3,4]}";
  const std::string alphabet = "{}[]\":,\\/.0123456789abcdefgnulltrue \t\x01\xff\xc3\xa9";
  size_t accepted = 0, refused = 0;
  for (int iteration = 0; iteration < 4000; ++iteration) {
    std::string line = valid;
    const int kind = iteration % 4;
    if (kind == 0) {
      line.assign(random() % 120, ' ');
      for (char& c : line) c = static_cast<char>(random() % 256);
    } else {
      const int mutations = 1 + static_cast<int>(random() % 4);
      for (int m = 0; m < mutations && !line.empty(); ++m) {
        const size_t at = random() % line.size();
        switch (random() % 4) {
          case 0:
            line[at] = alphabet[random() % alphabet.size()];
            break;
          case 1:
            line.erase(at, 1 + random() % 8);
            break;
          case 2:
            line.insert(at, 1, alphabet[random() % alphabet.size()]);
            break;
          default:
            line.insert(at, line.substr(random() % line.size(), 1 + random() % 12));
            break;
        }
      }
    }
    if (kind == 3) line = std::string(random() % 3000, '[') + line;  // Deep nesting.
    const std::string text = valid + "\n" + line + "\n";
    try {
      const auto records = ParseDatasetIndex(text, "fuzz.jsonl");
      ++accepted;
      for (const auto& record : records) {
        EXPECT_FALSE(record.id.empty());
        EXPECT_TRUE(IsSha256Hex(record.sha256));
        EXPECT_EQ(record.path.find(".."), std::string::npos);
      }
    } catch (const InputError& error) {
      ++refused;
      EXPECT_EQ(error.context().file, "fuzz.jsonl");
      EXPECT_GE(error.context().line, 1);
      EXPECT_LE(error.context().line, 3);
    }
  }
  // Both outcomes must have happened, or the generator is not testing anything.
  EXPECT_GT(accepted, 0u);
  EXPECT_GT(refused, 1000u);
}

TEST(ImageDatasetTest, ReadsTheRealCrops) {
  const auto real = testing::RealDataDir();
  if (!real) GTEST_SKIP() << testing::RealDataMissingMessage();
  const fs::path root = *real / "crops";
  const ImageDataset dataset = ReadImageDataset(root);
  EXPECT_EQ(dataset.layout, DatasetLayout::kSplitClassFolders);
  EXPECT_EQ(dataset.class_names, (std::vector<std::string>{"forklift", "human", "pallet"}));
  // Count the files independently.
  std::map<std::pair<std::string, std::string>, size_t> expected, found;
  size_t files = 0;
  for (const auto& entry : fs::recursive_directory_iterator(root)) {
    if (!entry.is_regular_file() || entry.path().extension() != ".png") continue;
    const fs::path relative = entry.path().lexically_relative(root);
    auto it = relative.begin();
    const std::string split = (it++)->string();
    expected[{split, it->string()}]++;
    ++files;
  }
  ASSERT_EQ(dataset.images.size(), files);
  std::set<std::string> ids;
  for (const DatasetImage& image : dataset.images) {
    found[{image.split, image.class_name}]++;
    ids.insert(image.id);
    EXPECT_EQ(dataset.class_names[static_cast<size_t>(image.label)], image.class_name);
  }
  EXPECT_EQ(found, expected);
  EXPECT_EQ(ids.size(), files);
  EXPECT_TRUE(std::is_sorted(dataset.images.begin(),
                             dataset.images.end(),
                             [](const auto& a, const auto& b) { return a.id < b.id; }));
}

// Every real crop gets its photo from ../shared/realdata/crops.csv.
TEST(ImageDatasetTest, RealCropsCsvGroupsEveryRealCrop) {
  const auto real = testing::RealDataDir();
  if (!real) GTEST_SKIP() << testing::RealDataMissingMessage();
  if (!fs::exists(*real / "crops.csv")) GTEST_SKIP() << "no crops.csv in " << real->string();
  ImageDatasetOptions options;
  options.groups_file = *real / "crops.csv";
  const ImageDataset dataset = ReadImageDataset(*real / "crops", options);
  EXPECT_EQ(dataset.groups_file.column, "photo");
  EXPECT_EQ(dataset.groups_file.images_unlisted, 0u);
  EXPECT_EQ(dataset.groups_file.images_listed, dataset.images.size());
  std::set<std::string> photos;
  for (const DatasetImage& image : dataset.images) {
    EXPECT_FALSE(image.group.empty()) << image.id;
    photos.insert(image.group);
  }
  // Several crops come from one photo, so there are fewer photos than crops.
  EXPECT_LT(photos.size(), dataset.images.size());
  EXPECT_GT(photos.size(), 1u);
}

}  // namespace
}  // namespace woc
