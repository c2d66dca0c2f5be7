// woc dataset import / check through the real binary.
#include <fstream>
#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "test_support.h"

#include "woc/runtime/base/file_reading.h"
#include "woc/toolkit/dataset/manifest.h"

namespace woc {
namespace {

TEST(DatasetCommandTest, ImportFolderThenCheck) {
  testing::TemporaryDirectory dir;
  testing::WriteTextFile(dir / "photos/a.png", "x");
  testing::WriteTextFile(dir / "photos/b.jpg", "x");
  testing::WriteTextFile(dir / "photos/notes.txt", "x");
  const auto manifest = dir / "pallet.jsonl";
  auto result = testing::RunWoc({"dataset", "import", "--from", "folder", (dir / "photos").string(), "--class",
                     "pallet", "--license", "own photos", "--out", manifest.string()});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find("wrote 2 records"), std::string::npos) << result.out;
  EXPECT_NE(result.out.find("notes.txt: not an image"), std::string::npos) << result.out;
  const Manifest read = ReadManifest(manifest);
  ASSERT_EQ(read.records.size(), 2u);
  EXPECT_EQ(read.records[0].license, "own photos");

  result = testing::RunWoc({"dataset", "check", manifest.string()});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find("2 records"), std::string::npos) << result.out;
  EXPECT_NE(result.out.find("pallet=2"), std::string::npos) << result.out;
  EXPECT_NE(result.out.find("local=2"), std::string::npos) << result.out;
}

TEST(DatasetCommandTest, BadManifestFailsNamingFileAndLine) {
  testing::TemporaryDirectory dir;
  const auto manifest = dir / "bad.jsonl";
  testing::WriteTextFile(manifest,
                         R"({"id": "a", "class": "human", "source": "local", "path": "a.png"})"
                         "\n"
                         R"({"id": "../b", "class": "human", "source": "local", "path": "b.png"})"
                         "\n");
  const auto result = testing::RunWoc({"dataset", "check", manifest.string()});
  EXPECT_EQ(result.exit_code, 1);
  EXPECT_NE(result.err.find("bad.jsonl:2"), std::string::npos) << result.err;
}

TEST(DatasetCommandTest, ShippedManifestsCheck) {
  std::vector<std::string> args = {"dataset", "check"};
  for (const char* name : {"forklift", "pallet", "human"}) {
    args.push_back((testing::SourceDir() / "manifests" / (std::string(name) + ".jsonl")).string());
  }
  const auto result = testing::RunWoc(args);
  ASSERT_EQ(result.exit_code, 0) << result.err;
  for (size_t i = 2; i < args.size(); ++i) {
    const Manifest manifest = ReadManifest(args[i]);
    const std::string expected = args[i] + ": " + std::to_string(manifest.records.size()) +
                                 " records, 0 rejected, 0 without licence";
    EXPECT_NE(result.out.find(expected), std::string::npos) << expected << "\nin\n" << result.out;
    const std::string class_count = manifest.records.front().class_name + "=" +
                                    std::to_string(manifest.records.size());
    EXPECT_NE(result.out.find(class_count), std::string::npos) << class_count;
  }
}

TEST(DatasetCommandTest, ImportRefusesToOverwriteItsInput) {
  testing::TemporaryDirectory dir;
  const std::string urls = "https://a.example/x.jpg\n";
  testing::WriteTextFile(dir / "urls.txt", urls);
  for (const std::string& out : {(dir / "urls.txt").string(), (dir / "sub/../urls.txt").string()}) {
    const auto result = testing::RunWoc({"dataset", "import", "--from", "urls", (dir / "urls.txt").string(),
                             "--class", "pallet", "--out", out});
    EXPECT_EQ(result.exit_code, 2) << result.out << result.err;
    EXPECT_NE(result.err.find("overwrite"), std::string::npos) << result.err;
    std::ifstream in(dir / "urls.txt");
    EXPECT_EQ(std::string(std::istreambuf_iterator<char>(in), {}), urls) << "the input changed";
  }
  testing::WriteTextFile(dir / "photos/a.png", "photo");
  const auto result = testing::RunWoc({"dataset", "import", "--from", "folder", (dir / "photos").string(),
                           "--class", "pallet", "--out", (dir / "photos/../photos/a.png").string()});
  EXPECT_EQ(result.exit_code, 2) << result.out << result.err;
  std::ifstream in(dir / "photos/a.png");
  EXPECT_EQ(std::string(std::istreambuf_iterator<char>(in), {}), "photo") << "the photo changed";
}

TEST(DatasetCommandTest, ImportedUrlsAreFromTheWebAndBinaryLinesAreQuoted) {
  testing::TemporaryDirectory dir;
  testing::WriteTextFile(dir / "urls.txt", "https://a.example/x.jpg\n\x89PNG\x01\x02\xff\x1b[2J" +
                                               std::string(3000, 'z') + "\n");
  const auto result = testing::RunWoc({"dataset", "import", "--from", "urls", (dir / "urls.txt").string(),
                           "--class", "pallet", "--out", (dir / "m.jsonl").string()});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  const Manifest manifest = ReadManifest(dir / "m.jsonl");
  ASSERT_EQ(manifest.records.size(), 1u);
  EXPECT_EQ(manifest.records[0].source, ImageSource::kWeb);
  EXPECT_NE(result.out.find("urls.txt:2: not an http(s) URL"), std::string::npos) << result.out;
  for (const char raw : {'\x01', '\x02', '\xff', '\x1b'}) {
    EXPECT_EQ(result.out.find(raw), std::string::npos) << "a raw byte in\n" << result.out;
  }
  EXPECT_LT(result.out.size(), 500u) << result.out;
}

TEST(DatasetCommandTest, ImportNotesPathsOutsideTheManifestsFolder) {
  testing::TemporaryDirectory dir;
  testing::WriteTextFile(dir / "photos/a.png", "x");
  auto result = testing::RunWoc({"dataset", "import", "--from", "folder", (dir / "photos").string(), "--class",
                     "pallet", "--out", (dir / "manifests/m.jsonl").string()});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find("1 records name files outside"), std::string::npos) << result.out;
  EXPECT_NE(result.out.find("--allow-outside-paths"), std::string::npos) << result.out;
  result = testing::RunWoc({"dataset", "import", "--from", "folder", (dir / "photos").string(), "--class",
                "pallet", "--out", (dir / "m.jsonl").string()});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_EQ(result.out.find("outside"), std::string::npos) << result.out;
}

TEST(DatasetCommandTest, UsageErrors) {
  testing::TemporaryDirectory dir;
  auto result = testing::RunWoc({"dataset"});
  EXPECT_EQ(result.exit_code, 2) << result.err;
  result = testing::RunWoc({"dataset", "import", "--from", "flickr", "x", "--out", (dir / "m").string()});
  EXPECT_EQ(result.exit_code, 2) << result.err;
  testing::WriteTextFile(dir / "urls.txt", "https://a.example/x.jpg\n");
  result = testing::RunWoc({"dataset", "import", "--from", "urls", (dir / "urls.txt").string(), "--out",
                (dir / "m.jsonl").string()});
  EXPECT_EQ(result.exit_code, 2) << result.err;
  EXPECT_NE(result.err.find("--class is required"), std::string::npos) << result.err;
}

// The output-folder rule (README, "What woc refuses") for dataset review.
TEST(DatasetCommandTest, ReviewRerunKeepsTheUsersFilesAndRefusesForeignFolders) {
  namespace fs = std::filesystem;
  testing::TemporaryDirectory dir;
  fs::create_directories(dir / "photos");
  for (int i = 0; i < 6; ++i) {
    ASSERT_TRUE(cv::imwrite((dir / ("photos/p" + std::to_string(i) + ".png")).string(),
                            cv::Mat(48, 64, CV_8UC3, cv::Scalar(40 * i, 20, 200 - 30 * i))));
  }
  const std::string manifest = (dir / "m.jsonl").string();
  ASSERT_EQ(testing::RunWoc({"dataset",
                             "import",
                             "--from",
                             "folder",
                             (dir / "photos").string(),
                             "--class",
                             "pallet",
                             "--license",
                             "own",
                             "--out",
                             manifest})
                .exit_code,
            0);
  const fs::path set = dir / "set";
  auto result = testing::RunWoc({"dataset",
                                 "fetch",
                                 manifest,
                                 "--out",
                                 set.string(),
                                 "--min-width",
                                 "16",
                                 "--min-height",
                                 "16",
                                 "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  result = testing::RunWoc({"dataset", "review", set.string(), "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  testing::WriteTextFile(set / "review" / "mine.txt", "mine");
  result = testing::RunWoc({"dataset", "review", set.string(), "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_EQ(ReadFile(set / "review" / "mine.txt"), "mine");
  EXPECT_TRUE(fs::exists(set / "review" / "pallet.html"));

  testing::WriteTextFile(dir / "home" / "thesis.tex", "precious");
  result = testing::RunWoc({"dataset", "review", set.string(), "--out", (dir / "home").string()});
  EXPECT_EQ(result.exit_code, 2) << result.err;
  EXPECT_NE(result.err.find("thesis.tex"), std::string::npos) << result.err;
  EXPECT_NE(result.err.find("--force"), std::string::npos) << result.err;
  result = testing::RunWoc(
      {"dataset", "review", set.string(), "--out", (dir / "home").string(), "--force", "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_EQ(ReadFile(dir / "home" / "thesis.tex"), "precious");
  EXPECT_TRUE(fs::exists(dir / "home" / "index.html"));
  // Never the dataset folder itself; an empty --out is a usage error.
  result = testing::RunWoc({"dataset", "review", set.string(), "--out", set.string(), "--force"});
  EXPECT_EQ(result.exit_code, 2) << result.err;
  EXPECT_NE(result.err.find("input"), std::string::npos) << result.err;
  for (const std::vector<std::string>& args :
       {std::vector<std::string>{"dataset", "review", set.string(), "--out", ""},
        std::vector<std::string>{"dataset", "fetch", manifest, "--out", ""}}) {
    result = testing::RunWoc(args);
    EXPECT_EQ(result.exit_code, 2) << result.err;
    EXPECT_NE(result.err.find("--out: expected a folder"), std::string::npos) << result.err;
  }
}

// The download options are declared once: dataset fetch and model fetch take the same values.
TEST(DatasetCommandTest, DownloadOptionsFollowOneRule) {
  testing::TemporaryDirectory dir;
  testing::WriteTextFile(dir / "m.jsonl", "");
  const std::vector<std::pair<std::string, std::string>> refused = {{"--connect-timeout", "0"},
                                                                    {"--connect-timeout", "3601"},
                                                                    {"--stall-timeout", "0"},
                                                                    {"--attempts", "0"},
                                                                    {"--attempts", "101"}};
  for (const auto& [flag, value] : refused) {
    const auto dataset = testing::RunWoc({"dataset",
                                          "fetch",
                                          (dir / "m.jsonl").string(),
                                          "--out",
                                          (dir / "set").string(),
                                          flag,
                                          value});
    const auto model = testing::RunWoc({"model",
                                        "fetch",
                                        "nonesuch",
                                        "--model-dir",
                                        dir.path().string(),
                                        "--out",
                                        (dir / "m").string(),
                                        flag,
                                        value});
    EXPECT_EQ(dataset.exit_code, 2) << flag << " " << value << ": " << dataset.err;
    EXPECT_EQ(model.exit_code, 2) << flag << " " << value << ": " << model.err;
    const std::string expected = flag + ": expected";
    EXPECT_NE(dataset.err.find(expected), std::string::npos) << dataset.err;
    // The same rule in the same words, after the command's name.
    const auto rule = [&](const std::string& err) { return err.substr(err.find(expected)); };
    EXPECT_EQ(rule(dataset.err).substr(0, rule(dataset.err).find(" (see")),
              rule(model.err).substr(0, rule(model.err).find(" (see")));
  }
  EXPECT_FALSE(std::filesystem::exists(dir / "set"));
}

}  // namespace
}  // namespace woc
