// woc model check / fetch run as the real binary: exit codes, output and messages.
#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>

#include "http_test_server.h"
#include "test_support.h"
#include "tiny_networks.h"
#include "woc/runtime/base/file_reading.h"
#include "woc/runtime/base/sha256.h"

namespace woc {
namespace {

using Json = nlohmann::json;

TEST(ModelCommandTest, CheckTinyCaffeModelPrintsShapesAndWritesJson) {
  testing::TemporaryDirectory dir;
  testing::WriteTinyModel(dir.path(), testing::TinyNetwork::Random(1));
  const auto json_path = dir / "check.json";
  const auto result = testing::RunWoc({"model", "check", "tiny", "--model-dir", dir.path().string(),
                           "--summary", json_path.string(), "--threads", "1"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find("layer conv1_mean: blob relu1 output 1x4x6x6, spatial_mean -> 4"),
            std::string::npos)
      << result.out;
  EXPECT_NE(result.out.find("forward"), std::string::npos) << result.out;
  std::ifstream in(json_path);
  const Json summary = Json::parse(in);
  EXPECT_EQ(summary["model"], "tiny");
  EXPECT_EQ(summary["layers"].size(), 6u);
  EXPECT_EQ(summary["threads"], 1);

  const auto json = testing::RunWoc({"model", "check", "tiny", "--model-dir", dir.path().string(), "--json"});
  ASSERT_EQ(json.exit_code, 0) << json.err;
  EXPECT_EQ(Json::parse(json.out)["layers"][0]["blob_shape"], Json({1, 5}));
}

TEST(ModelCommandTest, CheckSaysWhichEngineRanTheNetwork) {
  testing::TemporaryDirectory dir;
  const auto files = testing::WriteTinyModel(dir.path(), testing::TinyNetwork::Random(1));
  const std::vector<std::string> check = {
      "model", "check", "tiny", "--model-dir", dir.path().string(), "--threads", "1"};
  const auto with = [&check](std::vector<std::string> extra) {
    std::vector<std::string> args = check;
    args.insert(args.end(), extra.begin(), extra.end());
    return testing::RunWoc(args);
  };
  for (const std::string engine : {"opencv", "onednn"}) {
    SCOPED_TRACE(engine);
    const auto brief = with({"--engine", engine});
    ASSERT_EQ(brief.exit_code, 0) << brief.err;
    EXPECT_NE(brief.out.find("\nengine " + engine + "\n"), std::string::npos) << brief.out;
    // Both engines check every described layer with the same shapes.
    EXPECT_NE(brief.out.find("layer conv1_mean: blob relu1 output 1x4x6x6, spatial_mean -> 4"),
              std::string::npos)
        << brief.out;
    const auto json = with({"--engine", engine, "--json"});
    ASSERT_EQ(json.exit_code, 0) << json.err;
    EXPECT_EQ(Json::parse(json.out)["engine"], engine);
    EXPECT_EQ(Json::parse(json.out)["engine_note"], "");
  }
  // Left to the description ("auto"): oneDNN runs every layer of the Caffe net.
  const auto automatic = with({"--json"});
  ASSERT_EQ(automatic.exit_code, 0) << automatic.err;
  EXPECT_EQ(Json::parse(automatic.out)["engine"], "onednn");

  // The ONNX copy has a Flatten layer oneDNN does not run: auto falls back and says why, and
  // asking for oneDNN fails naming the file.
  std::filesystem::remove(files.caffemodel);
  const auto fallback = with({});
  ASSERT_EQ(fallback.exit_code, 0) << fallback.err;
  EXPECT_NE(fallback.out.find("\nengine opencv (oneDNN cannot run it: "), std::string::npos)
      << fallback.out;
  EXPECT_NE(fallback.out.find("Flatten"), std::string::npos) << fallback.out;
  const auto fallback_json = with({"--json"});
  ASSERT_EQ(fallback_json.exit_code, 0) << fallback_json.err;
  EXPECT_EQ(Json::parse(fallback_json.out)["engine"], "opencv");
  EXPECT_NE(Json::parse(fallback_json.out)["engine_note"].get<std::string>().find("Flatten"),
            std::string::npos)
      << fallback_json.out;
  const auto refused = with({"--engine", "onednn"});
  EXPECT_EQ(refused.exit_code, 1) << refused.err;
  EXPECT_NE(refused.err.find("engine onednn cannot run the network"), std::string::npos)
      << refused.err;
  EXPECT_NE(refused.err.find(files.onnx.filename().string()), std::string::npos) << refused.err;

  const auto unknown = with({"--engine", "gpu"});
  EXPECT_EQ(unknown.exit_code, 2) << unknown.err;
  EXPECT_NE(unknown.err.find("--engine: expected auto, opencv or onednn, found gpu"),
            std::string::npos)
      << unknown.err;
  EXPECT_TRUE(unknown.out.empty()) << unknown.out;
}

TEST(ModelCommandTest, FailingCheckExitsWithOneNamingTheFile) {
  testing::TemporaryDirectory dir;
  const auto files = testing::WriteTinyModel(dir.path(), testing::TinyNetwork::Random(2));
  testing::WriteBinaryFile(files.caffemodel, testing::TinyNetwork::Random(3).CaffeModel());
  const auto result = testing::RunWoc({"model", "check", "tiny", "--model-dir", dir.path().string()});
  EXPECT_EQ(result.exit_code, 1);
  EXPECT_NE(result.err.find(files.caffemodel.string()), std::string::npos) << result.err;
  EXPECT_NE(result.err.find("SHA-256"), std::string::npos) << result.err;
  EXPECT_TRUE(result.out.empty()) << result.out;
}

TEST(ModelCommandTest, UnknownModelAndMissingSubcommand) {
  testing::TemporaryDirectory dir;
  auto result = testing::RunWoc({"model", "check", "nonesuch", "--model-dir", dir.path().string()});
  EXPECT_EQ(result.exit_code, 1);
  EXPECT_NE(result.err.find("nonesuch.json"), std::string::npos) << result.err;
  result = testing::RunWoc({"model"});
  EXPECT_EQ(result.exit_code, 2) << result.err;
  result = testing::RunWoc({"model", "check"});
  EXPECT_EQ(result.exit_code, 2) << result.err;
}

TEST(ModelCommandTest, CheckRealTinyDarknet) {
  const auto real = testing::RealDataDir();
  if (!real) GTEST_SKIP() << testing::RealDataMissingMessage();
  const auto result = testing::RunWoc({"model", "check", "tiny-darknet", "--model-dir",
                           (*real / "models" / "tiny-darknet").string(), "--model-dir",
                           (testing::SourceDir() / "models").string()});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find("layer leaky_18: blob leaky_18 output 1x512x14x14, spatial_mean -> 512"),
            std::string::npos)
      << result.out;
  EXPECT_NE(result.out.find("verified by sha256"), std::string::npos) << result.out;
}

TEST(ModelCommandTest, FetchDownloadsThenFindsFilesPresent) {
  testing::TemporaryDirectory dir;
  const auto files = testing::WriteTinyModel(dir / "source", testing::TinyNetwork::Random(4));
  // A description in its own folder whose files must be fetched from a loopback server (model
  // fetch downloads over HTTP(S) only).
  testing::HttpTestServer server;
  Json description = testing::TinyModelDescription(files, testing::TinyNetwork::Random(4));
  for (auto& file : description["files"]) {
    const std::string name = file["file"].get<std::string>();
    server.Route("/" + name,
                 testing::HttpResponse::Ok(ReadFile(files.dir / name), "application/octet-stream"));
    file["url"] = server.Url("/" + name);
  }
  testing::WriteTextFile(dir / "descriptions" / "tiny.json", description.dump(2));
  const auto out = dir / "downloaded";
  auto result = testing::RunWoc({"model", "fetch", "tiny", "--model-dir", (dir / "descriptions").string(),
                     "--out", out.string(), "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find("0 present, 2 downloaded, 0 failed"), std::string::npos) << result.out;
  EXPECT_EQ(Sha256OfFile(out / "tiny.caffemodel"), Sha256OfFile(files.caffemodel));

  result = testing::RunWoc({"model", "fetch", "tiny", "--model-dir", (dir / "descriptions").string(), "--out",
                out.string(), "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find("2 present, 0 downloaded"), std::string::npos) << result.out;

  // The fetched files now load.
  result = testing::RunWoc({"model", "check", "tiny", "--model-dir", (dir / "descriptions").string(),
                "--model-dir", out.string()});
  EXPECT_EQ(result.exit_code, 0) << result.err;

  // A file that cannot be fetched makes the batch a partial failure (exit 3).
  // A file:// URL is such a file, even when the file is there.
  description["files"][1]["url"] = "file://" + files.caffemodel.string();
  testing::WriteTextFile(dir / "descriptions" / "tiny.json", description.dump(2));
  std::filesystem::remove(out / "tiny.caffemodel");
  result = testing::RunWoc({"model", "fetch", "tiny", "--model-dir", (dir / "descriptions").string(), "--out",
                out.string(), "-q"});
  EXPECT_EQ(result.exit_code, 3) << result.err;
  EXPECT_NE(result.out.find("failed tiny.caffemodel"), std::string::npos) << result.out;
  EXPECT_NE(result.out.find("the scheme \"file\" is not downloaded (allowed: http, https)"),
            std::string::npos)
      << result.out;
}

}  // namespace
}  // namespace woc
