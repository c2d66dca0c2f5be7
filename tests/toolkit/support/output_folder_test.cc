#include "woc/toolkit/support/output_folder.h"

#include <gtest/gtest.h>
#include <string>
#include <unistd.h>

#include "test_support.h"

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/file_reading.h"
#include "woc/toolkit/support/atomic_file.h"

namespace woc {
namespace {

namespace fs = std::filesystem;

OutputFolderOptions Options(const std::string& command = "detect") {
  OutputFolderOptions options;
  options.command = command;
  return options;
}

// One run of a command that writes `files` (each with its own name as content).
void RunCommand(const fs::path& folder,
                const std::vector<std::string>& files,
                OutputFolderOptions options = Options()) {
  OutputFolder out(folder, std::move(options));
  for (const std::string& file : files) WriteFileAtomically(out.Claim(file), file);
  out.Finish();
}

std::string UsageMessage(const std::function<void()>& run) {
  try {
    run();
  } catch (const UsageError& error) {
    return error.what();
  }
  ADD_FAILURE() << "no UsageError";
  return "";
}

TEST(OutputFolderTest, WritesIntoAMissingOrEmptyFolder) {
  testing::TemporaryDirectory dir;
  RunCommand(dir / "new" / "deep", {"a.json", "sub/b.png"});
  EXPECT_EQ(ReadFile(dir / "new" / "deep" / "sub" / "b.png"), "sub/b.png");
  fs::create_directories(dir / "empty");
  EXPECT_NO_THROW(RunCommand(dir / "empty", {"a.json"}));
  EXPECT_TRUE(fs::exists(dir / "empty" / OutputFolder::RecordFileName("detect")));
}

TEST(OutputFolderTest, RerunRemovesOnlyItsOwnStaleFiles) {
  testing::TemporaryDirectory dir;
  RunCommand(dir / "out", {"keep.json", "frames/1.json", "frames/2.json"});
  testing::WriteTextFile(dir / "out" / "README.md", "mine");
  testing::WriteTextFile(dir / "out" / "frames" / "notes.txt", "mine too");
  RunCommand(dir / "out", {"keep.json", "frames/1.json"});
  EXPECT_TRUE(fs::exists(dir / "out" / "frames" / "1.json"));
  EXPECT_FALSE(fs::exists(dir / "out" / "frames" / "2.json"));
  EXPECT_EQ(ReadFile(dir / "out" / "README.md"), "mine");
  EXPECT_EQ(ReadFile(dir / "out" / "frames" / "notes.txt"), "mine too");
  // A folder emptied of woc's files goes with them; one with the user's stays.
  RunCommand(dir / "out", {"keep.json"});
  EXPECT_TRUE(fs::exists(dir / "out" / "frames" / "notes.txt"));
  RunCommand(dir / "other", {"x/1.json"});
  RunCommand(dir / "other", {"y.json"});
  EXPECT_FALSE(fs::exists(dir / "other" / "x"));
}

// A listed file whose folder has since become a link to somewhere else is not followed there.
TEST(OutputFolderTest, StaleFilesBehindALinkedFolderStay) {
  testing::TemporaryDirectory dir;
  RunCommand(dir / "out", {"a.json", "frames/1.json"});
  fs::remove_all(dir / "out" / "frames");
  testing::WriteTextFile(dir / "elsewhere" / "1.json", "not woc's");
  fs::create_directory_symlink(dir / "elsewhere", dir / "out" / "frames");
  RunCommand(dir / "out", {"a.json"});
  EXPECT_EQ(ReadFile(dir / "elsewhere" / "1.json"), "not woc's");
}

// A name that is not UTF-8 is listed byte for byte, so its rerun still knows it.
TEST(OutputFolderTest, ListsNamesThatAreNotUtf8) {
  testing::TemporaryDirectory dir;
  RunCommand(dir / "out", {"frames/caf\xe9.json", "a.json"});
  RunCommand(dir / "out", {"a.json"});
  EXPECT_FALSE(fs::exists(dir / "out" / "frames" / "caf\xe9.json"));
  EXPECT_TRUE(fs::exists(dir / "out" / "a.json"));
}

TEST(OutputFolderTest, RefusesAForeignFolderNamingItsFilesBeforeAnyWrite) {
  testing::TemporaryDirectory dir;
  testing::WriteTextFile(dir / "home" / "thesis.tex", "precious");
  testing::WriteTextFile(dir / "home" / "sub" / "data.txt", "precious");
  const std::string message = UsageMessage([&] { OutputFolder out(dir / "home", Options()); });
  EXPECT_NE(message.find("--out"), std::string::npos) << message;
  EXPECT_NE(message.find((dir / "home").string()), std::string::npos) << message;
  EXPECT_NE(message.find("thesis.tex"), std::string::npos) << message;
  EXPECT_NE(message.find("sub/data.txt"), std::string::npos) << message;
  EXPECT_NE(message.find("--force"), std::string::npos) << message;
  EXPECT_FALSE(fs::exists(dir / "home" / OutputFolder::RecordFileName("detect")));
}

TEST(OutputFolderTest, ForceWritesBesideForeignFilesButNeverReplacesThem) {
  testing::TemporaryDirectory dir;
  testing::WriteTextFile(dir / "home" / "thesis.tex", "precious");
  testing::WriteTextFile(dir / "home" / "summary.json", "the user's");
  OutputFolderOptions options = Options();
  options.force = true;
  RunCommand(dir / "home", {"frames/1.json"}, options);
  EXPECT_EQ(ReadFile(dir / "home" / "thesis.tex"), "precious");
  // A file the run is known to write is refused up front; one found later, when claimed.
  options.expected_files = {"summary.json"};
  const std::string message = UsageMessage([&] { OutputFolder out(dir / "home", options); });
  EXPECT_NE(message.find("summary.json"), std::string::npos) << message;
  options.expected_files.clear();
  OutputFolder out(dir / "home", options);
  EXPECT_THROW(out.Claim("summary.json"), IoError);
  EXPECT_EQ(ReadFile(dir / "home" / "summary.json"), "the user's");
}

TEST(OutputFolderTest, AnotherCommandsFolderIsNotItsOwn) {
  testing::TemporaryDirectory dir;
  RunCommand(dir / "out", {"a.json"}, Options("synth"));
  const std::string message = UsageMessage([&] { OutputFolder out(dir / "out", Options()); });
  EXPECT_NE(message.find("woc synth"), std::string::npos) << message;
  // With force both share the folder, each keeping to its own files.
  OutputFolderOptions forced = Options();
  forced.force = true;
  RunCommand(dir / "out", {"b.json"}, forced);
  RunCommand(dir / "out", {"c.json"}, Options("synth"));
  EXPECT_FALSE(fs::exists(dir / "out" / "a.json"));  // synth's, gone stale in synth's rerun.
  EXPECT_TRUE(fs::exists(dir / "out" / "b.json"));   // detect's, which synth leaves alone.
  RunCommand(dir / "out", {}, Options());
  EXPECT_FALSE(fs::exists(dir / "out" / "b.json"));
  EXPECT_TRUE(fs::exists(dir / "out" / "c.json"));
  // A record that is not one (checked for what it is) makes no folder woc's.
  testing::WriteTextFile(dir / "fake" / OutputFolder::RecordFileName("detect"),
                         "{\"woc_output_folder\": 1, \"command\": \"detect\"}\n\"../../etc\"\n");
  testing::WriteTextFile(dir / "fake" / "data.txt", "precious");
  EXPECT_THROW(OutputFolder(dir / "fake", Options()), UsageError);
}

TEST(OutputFolderTest, RefusesItsInputsAndAnEmptyPath) {
  testing::TemporaryDirectory dir;
  testing::WriteTextFile(dir / "model" / "manifest.json", "{}");
  testing::WriteTextFile(dir / "caches" / "a.h5", "cache");
  OutputFolderOptions options = Options("export");
  options.force = true;  // Inputs are refused even so.
  options.inputs = {{dir / "model"}, {dir / "caches" / "a.h5"}};
  const std::string same = UsageMessage([&] { OutputFolder out(dir / "model" / ".", options); });
  EXPECT_NE(same.find("is the input folder"), std::string::npos) << same;
  const std::string inside = UsageMessage([&] { OutputFolder out(dir / "model" / "b", options); });
  EXPECT_NE(inside.find("inside the input folder"), std::string::npos) << inside;
  const std::string holds = UsageMessage([&] { OutputFolder out(dir.path(), options); });
  EXPECT_NE(holds.find("holds the input"), std::string::npos) << holds;
  const std::string file = UsageMessage([&] { OutputFolder out(dir / "caches", options); });
  EXPECT_NE(file.find("folder of the input"), std::string::npos) << file;
  EXPECT_NO_THROW(OutputFolder(dir / "caches" / "model", options));
  options.inputs = {{dir / "model", /*output_may_be_inside=*/true}};
  EXPECT_NO_THROW(OutputFolder(dir / "model" / "review", options));
  fs::remove_all(dir / "model" / "review");

  const std::string empty = UsageMessage([&] { OutputFolder out("", Options()); });
  EXPECT_NE(empty.find("--out"), std::string::npos) << empty;
  testing::WriteTextFile(dir / "file", "x");
  EXPECT_THROW(OutputFolder(dir / "file", Options()), UsageError);
  EXPECT_EQ(ReadFile(dir / "model" / "manifest.json"), "{}");
}

TEST(OutputFolderTest, AKilledRunsFilesAreListedForTheRerun) {
  testing::TemporaryDirectory dir;
  {
    OutputFolder out(dir / "out", Options());
    WriteFileAtomically(out.Claim("frames/1.json"), "1");
    // No Finish: the run was killed here.
  }
  RunCommand(dir / "out", {"summary.json"});
  EXPECT_FALSE(fs::exists(dir / "out" / "frames" / "1.json"));
  EXPECT_TRUE(fs::exists(dir / "out" / "summary.json"));
}

TEST(OutputFolderTest, ReplacesAWholeFolderAtOnceOnlyWithoutForeignFiles) {
  testing::TemporaryDirectory dir;
  const auto write_bundle = [&](const std::string& content) {
    OutputFolder out(dir / "bundle", Options("export"));
    ASSERT_TRUE(out.CanReplaceWhole());
    out.ReplaceWhole({"manifest.json"}, [&](const fs::path& staging) {
      WriteFileAtomically(staging / "manifest.json", content);
    });
  };
  write_bundle("1");
  // A staging folder of a killed run (a pid above any pid_max) goes with the next swap.
  testing::WriteTextFile(dir / ".bundle.tmp-4194305-0" / "manifest.json", "0");
  write_bundle("2");
  EXPECT_EQ(ReadFile(dir / "bundle" / "manifest.json"), "2");
  size_t entries = 0;
  for (const auto& entry : fs::directory_iterator(dir.path())) entries += !entry.path().empty();
  EXPECT_EQ(entries, 1u);  // No staging folder left.
  testing::WriteTextFile(dir / "bundle" / "README", "mine");
  OutputFolder out(dir / "bundle", Options("export"));
  EXPECT_FALSE(out.CanReplaceWhole());
  // Nor the working directory, which a swap would leave deleted under the shell.
  const fs::path cwd = fs::current_path();
  fs::create_directories(dir / "here");
  fs::current_path(dir / "here");
  OutputFolder here(".", Options("export"));
  EXPECT_FALSE(here.CanReplaceWhole());
  fs::current_path(cwd);
}

TEST(OutputFolderTest, RecognisesAFolderWrittenBeforeRecords) {
  testing::TemporaryDirectory dir;
  testing::WriteTextFile(dir / "old" / "manifest.json", "{}");
  testing::WriteTextFile(dir / "old" / "stale.bin", "x");
  testing::WriteTextFile(dir / "old" / "README", "mine");
  OutputFolderOptions options = Options("export");
  options.recognise_earlier = [](const fs::path& folder) -> std::optional<std::set<std::string>> {
    if (!fs::exists(folder / "manifest.json")) return std::nullopt;
    return std::set<std::string>{"manifest.json", "stale.bin"};
  };
  RunCommand(dir / "old", {"manifest.json"}, options);
  EXPECT_FALSE(fs::exists(dir / "old" / "stale.bin"));
  EXPECT_EQ(ReadFile(dir / "old" / "README"), "mine");
}

}  // namespace
}  // namespace woc
