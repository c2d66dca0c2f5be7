// Downloading model files from the loopback HTTP server of tests/support (range requests, a
// server that ignores them or cannot continue, a connection that drops, a stalled transfer),
// the size cap, verification, refused schemes and FetchModel over a description. Nothing leaves
// the machine.
#include "woc/toolkit/features/model_fetch.h"

#include <chrono>
#include <cstdlib>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <random>
#include <thread>

#include "error_message.h"
#include "http_test_server.h"
#include "test_support.h"

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/file_reading.h"
#include "woc/runtime/base/sha256.h"

namespace woc {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::json;
using testing::HttpRequest;
using testing::HttpResponse;
using testing::HttpTestServer;

std::string RandomBytes(size_t size, uint32_t seed) {
  std::mt19937 random(seed);
  std::string bytes(size, '\0');
  for (char& byte : bytes) byte = static_cast<char>(random() & 0xFF);
  return bytes;
}

ModelFile Expected(const std::string& name, const std::string& content) {
  ModelFile file;
  file.file_name = name;
  file.sha256 = Sha256Hex(content);
  file.size_bytes = static_cast<int64_t>(content.size());
  return file;
}

// Serves `body` at `path` as a file with ranges. With `drop_after` >= 0 each answer sends at
// most that many bytes of its body and closes, its Content-Length still announcing them all.
void ServeFile(HttpTestServer& server,
               const std::string& path,
               const std::string& body,
               long long drop_after = -1) {
  server.Route(path, [body, drop_after](const HttpRequest& request, int) {
    HttpResponse response = HttpResponse::File(request, body);
    if (drop_after >= 0 && static_cast<long long>(response.body.size()) > drop_after) {
      response.content_length = static_cast<long long>(response.body.size());
      response.body.resize(static_cast<size_t>(drop_after));
    }
    return response;
  });
}

// The Range headers the server got for `path`, without the "bytes=".
std::vector<std::string> Ranges(const HttpTestServer& server, const std::string& path) {
  std::vector<std::string> ranges;
  for (const HttpRequest& request : server.Log()) {
    const auto range = request.headers.find("range");
    if (request.path == path && range != request.headers.end()) {
      ranges.push_back(range->second.substr(range->second.find('=') + 1));
    }
  }
  return ranges;
}

ModelFetchOptions QuickOptions() {
  ModelFetchOptions options;
  options.connect_timeout_seconds = 5;
  options.stall_timeout_seconds = 2;
  options.attempts = 1;
  return options;
}

// Records what DownloadFile reports.
class RecordingProgress : public ProgressReporter {
 public:
  void Start(std::string_view task, size_t total) override {
    task_ = task;
    total_ = total;
  }
  void Advance(size_t items) override { done_ += items; }
  void Finish() override { finished_ = true; }

  std::string task_;
  size_t total_ = 0;
  size_t done_ = 0;
  bool finished_ = false;
};

class ModelFetchTest : public ::testing::Test {
 protected:
  testing::TemporaryDirectory dir_;
  HttpTestServer server_;
};

TEST_F(ModelFetchTest, HttpDownloadIsVerifiedAndRenamedIntoPlace) {
  const std::string content = RandomBytes(200000, 1);
  ServeFile(server_, "/net.weights", content);
  const auto target = dir_ / "out" / "net.weights";
  const DownloadResult result = DownloadFile(
      server_.Url("/net.weights"), target, Expected("net.weights", content), QuickOptions());
  EXPECT_EQ(ReadFile(target), content);
  EXPECT_EQ(result.bytes_downloaded, 200000);
  EXPECT_EQ(result.resumed_from, 0);
  EXPECT_EQ(result.sha256, Sha256Hex(content));
  EXPECT_EQ(result.verified_by, "sha256");
  EXPECT_FALSE(fs::exists(dir_ / "out" / "net.weights.part"));
  EXPECT_TRUE(Ranges(server_, "/net.weights").empty());
  EXPECT_EQ(server_.Log().at(0).headers.at("user-agent").rfind("woc/", 0), 0u);
}

TEST_F(ModelFetchTest, PartialFileIsResumedWithARangeRequest) {
  const std::string content = RandomBytes(100000, 2);
  ServeFile(server_, "/net.weights", content);
  const auto target = dir_ / "out" / "copy.weights";
  testing::WriteTextFile(dir_ / "out" / "copy.weights.part", content.substr(0, 30000));
  RecordingProgress progress;
  const DownloadResult result = DownloadFile(server_.Url("/net.weights"),
                                             target,
                                             Expected("copy.weights", content),
                                             QuickOptions(),
                                             &progress);
  EXPECT_EQ(result.resumed_from, 30000);
  EXPECT_EQ(result.bytes_downloaded, 70000);
  EXPECT_EQ(Ranges(server_, "/net.weights"), std::vector<std::string>{"30000-"});
  EXPECT_EQ(ReadFile(target), content);
  // The progress callback of the shared client reaches the caller's reporter, in bytes.
  EXPECT_EQ(progress.task_, "download copy.weights");
  EXPECT_EQ(progress.total_, 100000u);
  EXPECT_EQ(progress.done_, 100000u);
  EXPECT_TRUE(progress.finished_);
}

TEST_F(ModelFetchTest, DroppedHttpTransferKeepsThePartAndTheNextRunResumesIt) {
  const std::string content = RandomBytes(300000, 3);
  const auto target = dir_ / "tiny.weights";
  ServeFile(server_, "/dropping", content, 120000);
  const ModelFile expected = Expected("tiny.weights", content);
  EXPECT_THROW(DownloadFile(server_.Url("/dropping"), target, expected, QuickOptions()), IoError);
  const std::string message = testing::ErrorMessage(
      [&] { DownloadFile(server_.Url("/dropping"), target, expected, QuickOptions()); });
  EXPECT_NE(message.find("run again to resume"), std::string::npos) << message;
  EXPECT_FALSE(fs::exists(target));
  const int64_t kept = static_cast<int64_t>(fs::file_size(dir_ / "tiny.weights.part"));
  EXPECT_EQ(kept, 240000);  // Each of the two calls above got 120000 bytes.
  ServeFile(server_, "/file", content);
  const DownloadResult result =
      DownloadFile(server_.Url("/file"), target, expected, QuickOptions());
  EXPECT_EQ(result.resumed_from, kept);
  EXPECT_EQ(result.bytes_downloaded, 300000 - kept);
  EXPECT_EQ(Ranges(server_, "/file"), std::vector<std::string>{std::to_string(kept) + "-"});
  EXPECT_EQ(ReadFile(target), content);
}

TEST_F(ModelFetchTest, RetriesResumeWithinOneCall) {
  const std::string content = RandomBytes(50000, 4);
  ServeFile(server_, "/file", content, 20000);
  ModelFetchOptions options = QuickOptions();
  options.attempts = 3;  // 20000 + 20000 + 10000 bytes.
  const DownloadResult result =
      DownloadFile(server_.Url("/file"), dir_ / "f", Expected("f", content), options);
  EXPECT_EQ(ReadFile(dir_ / "f"), content);
  EXPECT_EQ(Ranges(server_, "/file"), (std::vector<std::string>{"20000-", "40000-"}));
  EXPECT_EQ(result.bytes_downloaded, 50000);
}

TEST_F(ModelFetchTest, ServerIgnoringTheRangeReplacesThePartialFile) {
  const std::string content = RandomBytes(40000, 5);
  testing::WriteTextFile(dir_ / "f.part", std::string(1000, 'x'));  // Not a prefix of content.
  server_.Route("/file", HttpResponse::Ok(content, "application/octet-stream"));
  const DownloadResult result =
      DownloadFile(server_.Url("/file"), dir_ / "f", Expected("f", content), QuickOptions());
  EXPECT_EQ(ReadFile(dir_ / "f"), content);
  EXPECT_EQ(result.resumed_from, 0);
  // The range request, then one for the whole file within the same attempt.
  EXPECT_EQ(Ranges(server_, "/file"), std::vector<std::string>{"1000-"});
  EXPECT_EQ(server_.Requests("/file"), 2);
}

TEST_F(ModelFetchTest, PartialFileAtOrPastTheEndIsFetchedAgain) {
  const std::string content = RandomBytes(30000, 6);
  ServeFile(server_, "/file", content);
  ModelFile expected = Expected("f", content);
  expected.size_bytes = 0;  // Unknown: the partial file's size cannot be judged before asking.
  testing::WriteTextFile(dir_ / "f.part", content + "stale tail");
  const DownloadResult result =
      DownloadFile(server_.Url("/file"), dir_ / "f", expected, QuickOptions());
  EXPECT_EQ(ReadFile(dir_ / "f"), content);
  EXPECT_EQ(result.resumed_from, 0);
  EXPECT_EQ(result.verified_by, "sha256");
  // 416 for the range, then the whole file.
  EXPECT_EQ(Ranges(server_, "/file"), std::vector<std::string>{"30010-"});
  EXPECT_EQ(server_.Requests("/file"), 2);
}

TEST_F(ModelFetchTest, DigestMismatchDeletesTheDownloadAndNamesTheUrl) {
  const std::string content = RandomBytes(5000, 7);
  ServeFile(server_, "/src", content);
  ModelFile expected = Expected("f", content);
  expected.sha256 = Sha256Hex("something else");
  const std::string url = server_.Url("/src");
  EXPECT_THROW(DownloadFile(url, dir_ / "f", expected, QuickOptions()), InputError);
  const std::string message =
      testing::ErrorMessage([&] { DownloadFile(url, dir_ / "f", expected, QuickOptions()); });
  EXPECT_NE(message.find(url), std::string::npos) << message;
  EXPECT_NE(message.find(expected.sha256), std::string::npos) << message;
  EXPECT_NE(message.find(Sha256Hex(content)), std::string::npos) << message;
  EXPECT_FALSE(fs::exists(dir_ / "f"));
  EXPECT_FALSE(fs::exists(dir_ / "f.part"));

  // Without a SHA-256 the published SHA-1 decides, both ways.
  expected.sha256.clear();
  expected.sha1 = Sha1Hex("something else");
  const std::string sha1_message =
      testing::ErrorMessage([&] { DownloadFile(url, dir_ / "f", expected, QuickOptions()); });
  EXPECT_NE(sha1_message.find("SHA-1 " + expected.sha1), std::string::npos) << sha1_message;
  EXPECT_FALSE(fs::exists(dir_ / "f"));
  expected.sha1 = Sha1Hex(content);
  EXPECT_EQ(DownloadFile(url, dir_ / "f", expected, QuickOptions()).verified_by, "sha1");
}

TEST_F(ModelFetchTest, ResumedDownloadIsVerifiedAsAWhole) {
  const std::string content = RandomBytes(20000, 8);
  ServeFile(server_, "/file", content);
  // A partial file from another file of the same size: the server continues it faithfully.
  testing::WriteTextFile(dir_ / "f.part", std::string(8000, 'x'));
  const ModelFile expected = Expected("f", content);
  const std::string message = testing::ErrorMessage(
      [&] { DownloadFile(server_.Url("/file"), dir_ / "f", expected, QuickOptions()); });
  EXPECT_NE(message.find("SHA-256 " + expected.sha256), std::string::npos) << message;
  EXPECT_NE(message.find("the download is deleted"), std::string::npos) << message;
  EXPECT_EQ(Ranges(server_, "/file"), std::vector<std::string>{"8000-"});
  EXPECT_FALSE(fs::exists(dir_ / "f"));
  EXPECT_FALSE(fs::exists(dir_ / "f.part"));
  // The next run starts from nothing and succeeds.
  EXPECT_EQ(DownloadFile(server_.Url("/file"), dir_ / "f", expected, QuickOptions()).resumed_from,
            0);
  EXPECT_EQ(ReadFile(dir_ / "f"), content);
}

TEST_F(ModelFetchTest, RefusesFtpAndFileUrlsNamingTheUrlAndTheAllowedSchemes) {
  testing::WriteTextFile(dir_ / "local.weights", "abc");
  const std::vector<std::pair<std::string, std::string>> refused = {
      {"ftp://127.0.0.1/net.weights", "ftp"},
      {"file://" + (dir_ / "local.weights").string(), "file"},
      {"FILE://" + (dir_ / "local.weights").string(), "file"}};
  for (const auto& [url, scheme] : refused) {
    EXPECT_THROW(DownloadFile(url, dir_ / "f", Expected("f", "abc"), QuickOptions()), InputError)
        << url;
    const std::string message = testing::ErrorMessage(
        [&] { DownloadFile(url, dir_ / "f", Expected("f", "abc"), QuickOptions()); });
    EXPECT_EQ(message.rfind(url + ": ", 0), 0u) << message;
    EXPECT_NE(
        message.find("the scheme \"" + scheme + "\" is not downloaded (allowed: http, https)"),
        std::string::npos)
        << message;
    EXPECT_NE(message.find("--model-dir"), std::string::npos) << message;
    EXPECT_FALSE(fs::exists(dir_ / "f")) << url;
    EXPECT_FALSE(fs::exists(dir_ / "f.part")) << url;
  }
  // Nor can a redirect lead there.
  server_.Route("/moved",
                HttpResponse::Redirect(302, "file://" + (dir_ / "local.weights").string()));
  const std::string message = testing::ErrorMessage([&] {
    DownloadFile(server_.Url("/moved"), dir_ / "f", Expected("f", "abc"), QuickOptions());
  });
  EXPECT_NE(message.find("download of " + server_.Url("/moved") + " failed"), std::string::npos)
      << message;
  EXPECT_FALSE(fs::exists(dir_ / "f"));
}

TEST_F(ModelFetchTest, FollowsTheSizeCap) {
  const std::string content = RandomBytes(5000, 9);
  ServeFile(server_, "/file", content);
  HttpResponse no_length = HttpResponse::Ok(content, "application/octet-stream");
  no_length.send_content_length = false;
  server_.Route("/no-length", no_length);

  // The described size is the cap: refused from the Content-Length, before the body.
  ModelFile described = Expected("f", content);
  described.size_bytes = 1000;
  std::string message = testing::ErrorMessage(
      [&] { DownloadFile(server_.Url("/file"), dir_ / "f", described, QuickOptions()); });
  EXPECT_NE(message.find("exceeds the cap of 1000 bytes, the size its description gives"),
            std::string::npos)
      << message;
  EXPECT_EQ(message.rfind(server_.Url("/file") + ": ", 0), 0u) << message;
  EXPECT_FALSE(fs::exists(dir_ / "f.part"));
  EXPECT_EQ(server_.Requests("/file"), 1);  // No retry: the answer will not shrink.

  // No size given: max_file_bytes is the cap, also while receiving a body of unknown length.
  ModelFile unknown = Expected("f", content);
  unknown.size_bytes = 0;
  ModelFetchOptions options = QuickOptions();
  options.max_file_bytes = 4000;
  message = testing::ErrorMessage(
      [&] { DownloadFile(server_.Url("/no-length"), dir_ / "f", unknown, options); });
  EXPECT_NE(message.find("the file exceeds the cap of 4000 bytes for a file of unknown size"),
            std::string::npos)
      << message;
  EXPECT_FALSE(fs::exists(dir_ / "f.part"));

  // A resumed file counts as a whole: 3000 kept + 2000 announced is above 4000.
  testing::WriteTextFile(dir_ / "f.part", content.substr(0, 3000));
  message = testing::ErrorMessage(
      [&] { DownloadFile(server_.Url("/file"), dir_ / "f", unknown, options); });
  EXPECT_NE(message.find("Content-Length 5000 exceeds the cap of 4000 bytes"), std::string::npos)
      << message;
  EXPECT_FALSE(fs::exists(dir_ / "f.part"));

  // Exactly at the cap is allowed.
  options.max_file_bytes = 5000;
  EXPECT_EQ(DownloadFile(server_.Url("/no-length"), dir_ / "f", unknown, options).verified_by,
            "sha256");
  EXPECT_EQ(ReadFile(dir_ / "f"), content);
}

TEST_F(ModelFetchTest, StalledTransferTimesOut) {
  HttpResponse stall = HttpResponse::Ok(RandomBytes(100000, 10), "application/octet-stream");
  stall.stall_after_bytes = 0;
  server_.Route("/file", stall);
  ModelFetchOptions options = QuickOptions();
  options.stall_timeout_seconds = 1;
  std::string message;
  try {
    DownloadFile(server_.Url("/file"), dir_ / "f", Expected("f", stall.body), options);
    ADD_FAILURE() << "a stalled transfer did not fail";
  } catch (const IoError& error) {
    message = error.what();
  }
  EXPECT_NE(message.find("stalled"), std::string::npos) << message;
  EXPECT_NE(message.find("1 s"), std::string::npos) << message;
  EXPECT_FALSE(fs::exists(dir_ / "f"));
}

TEST_F(ModelFetchTest, UnreachableHostSaysThereMayBeNoNetwork) {
  std::string url;
  {
    HttpTestServer closed;  // Take a free port, then free it.
    url = closed.Url("/file");
  }
  const ModelFile expected = Expected("f", "x");
  EXPECT_THROW(DownloadFile(url, dir_ / "f", expected, QuickOptions()), IoError);
  const std::string message =
      testing::ErrorMessage([&] { DownloadFile(url, dir_ / "f", expected, QuickOptions()); });
  EXPECT_NE(message.find("cannot reach 127.0.0.1"), std::string::npos) << message;
  EXPECT_NE(message.find("network connection"), std::string::npos) << message;
  EXPECT_NE(message.find("--model-dir"), std::string::npos) << message;
  EXPECT_FALSE(fs::exists(dir_ / "f.part"));  // Nothing to resume, nothing left.
}

TEST_F(ModelFetchTest, HttpErrorStatusIsReported) {
  const std::string message = testing::ErrorMessage([&] {
    DownloadFile(server_.Url("/missing"), dir_ / "f", Expected("f", "abc"), QuickOptions());
  });
  EXPECT_NE(message.find("HTTP 404"), std::string::npos) << message;
  EXPECT_FALSE(fs::exists(dir_ / "f.part"));
}

TEST_F(ModelFetchTest, CancelledBeforeStartIsCancelledError) {
  ServeFile(server_, "/src", "abc");
  CancellationToken cancel;
  cancel.Cancel();
  EXPECT_THROW(
      DownloadFile(
          server_.Url("/src"), dir_ / "f", Expected("f", "abc"), QuickOptions(), nullptr, &cancel),
      CancelledError);
  EXPECT_EQ(server_.TotalRequests(), 0);
}

TEST_F(ModelFetchTest, CancelledDuringTheTransferKeepsThePart) {
  const std::string content = RandomBytes(100000, 11);
  HttpResponse stall = HttpResponse::Ok(content, "application/octet-stream");
  stall.stall_after_bytes = 10000;
  server_.Route("/file", stall);
  ModelFetchOptions options = QuickOptions();
  options.stall_timeout_seconds = 30;  // Only the cancellation may end it.
  CancellationToken cancel;
  std::thread canceller([&] {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
    std::error_code error;
    while (fs::file_size(dir_ / "f.part", error) < 10000 || error) {
      if (std::chrono::steady_clock::now() > deadline) break;  // The checks below then fail.
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    cancel.Cancel();
  });
  const std::string message = testing::ErrorMessage([&] {
    DownloadFile(
        server_.Url("/file"), dir_ / "f", Expected("f", content), options, nullptr, &cancel);
  });
  canceller.join();
  EXPECT_NE(message.find("10000 bytes are kept in " + (dir_ / "f.part").string()),
            std::string::npos)
      << message;
  EXPECT_EQ(fs::file_size(dir_ / "f.part"), 10000u);
  EXPECT_FALSE(fs::exists(dir_ / "f"));
}

TEST_F(ModelFetchTest, OptionsAreChecked) {
  ModelFetchOptions options;
  EXPECT_NO_THROW(options.Check());
  options.attempts = 0;
  EXPECT_THROW(options.Check(), UsageError);
  options = ModelFetchOptions{};
  options.stall_timeout_seconds = 0;
  EXPECT_THROW(options.Check(), UsageError);
  options = ModelFetchOptions{};
  options.max_file_bytes = 0;
  EXPECT_NE(testing::ErrorMessage([&] { options.Check(); }).find("max_file_bytes"),
            std::string::npos);
}

// A description with three files: one already in the model folder, one to download, one without
// a URL that is nowhere.
TEST_F(ModelFetchTest, FetchModelKeepsPresentFilesDownloadsMissingOnesAndReportsFailures) {
  const std::string config = "[net]\n";
  const std::string weights = RandomBytes(64000, 12);
  testing::WriteTextFile(dir_ / "models" / "net.cfg", config);
  ServeFile(server_, "/net.weights", weights);
  Json description = {
      {"name", "net"},
      {"framework", "darknet"},
      {"files",
       {{{"role", "config"}, {"file", "net.cfg"}, {"sha256", Sha256Hex(config)}},
        {{"role", "weights"},
         {"file", "net.weights"},
         {"sha256", Sha256Hex(weights)},
         {"size", weights.size()},
         {"url", server_.Url("/net.weights")}},
        {{"role", "labels"}, {"file", "net.names"}, {"sha256", Sha256Hex("a\n")}}}},
      {"input", {{"width", 8}, {"height", 8}}},
      {"preprocessing",
       {{"resize", "stretch"}, {"mean", {0, 0, 0}}, {"scale", 1}, {"channel_order", "rgb"}}},
      {"layers", {{{"name", "out"}, {"blob", "out"}, {"pooling", "none"}, {"dimension", 1}}}},
      {"default_layer", "out"}};
  testing::WriteTextFile(dir_ / "models" / "net.json", description.dump(2));
  ModelFetchOptions options = QuickOptions();
  options.out_dir = dir_ / "downloads";
  const ModelFetchSummary summary = FetchModel("net", {dir_ / "models"}, options);
  ASSERT_EQ(summary.files.size(), 3u);
  EXPECT_EQ(summary.files[0].status, "present");
  EXPECT_EQ(summary.files[0].path, dir_ / "models" / "net.cfg");
  EXPECT_EQ(summary.files[1].status, "downloaded");
  EXPECT_EQ(ReadFile(dir_ / "downloads" / "net.weights"), weights);
  EXPECT_EQ(summary.files[2].status, "failed");
  EXPECT_NE(summary.files[2].error.find("no download URL"), std::string::npos)
      << summary.files[2].error;
  EXPECT_EQ(summary.failed, 1);
  EXPECT_NE(summary.BriefReport().find("1 present, 1 downloaded, 1 failed"), std::string::npos)
      << summary.BriefReport();
  EXPECT_EQ(Json::parse(summary.ToJson())["files"][1]["status"], "downloaded");

  // A second run finds everything in place and downloads nothing.
  server_.ResetCounts();
  const ModelFetchSummary again = FetchModel("net", {dir_ / "models"}, options);
  EXPECT_EQ(again.files[1].status, "present");
  EXPECT_EQ(again.files[1].path, dir_ / "downloads" / "net.weights");
  EXPECT_EQ(server_.TotalRequests(), 0);

  // A corrupt copy in the way is reported, not overwritten.
  testing::WriteTextFile(dir_ / "downloads" / "net.weights", "corrupt");
  const ModelFetchSummary corrupt = FetchModel("net", {dir_ / "models"}, options);
  EXPECT_EQ(corrupt.files[1].status, "failed");
  EXPECT_NE(corrupt.files[1].error.find("delete it"), std::string::npos) << corrupt.files[1].error;
  EXPECT_EQ(ReadFile(dir_ / "downloads" / "net.weights"), "corrupt");

  // A file:// URL in a description is refused like any other scheme but http and https.
  fs::remove(dir_ / "downloads" / "net.weights");
  testing::WriteTextFile(dir_ / "elsewhere" / "net.weights", weights);
  description["files"][1]["url"] = "file://" + (dir_ / "elsewhere" / "net.weights").string();
  testing::WriteTextFile(dir_ / "models" / "net.json", description.dump(2));
  const ModelFetchSummary local = FetchModel("net", {dir_ / "models"}, options);
  EXPECT_EQ(local.files[1].status, "failed");
  EXPECT_NE(local.files[1].error.find("the scheme \"file\" is not downloaded"), std::string::npos)
      << local.files[1].error;
  EXPECT_FALSE(fs::exists(dir_ / "downloads" / "net.weights"));

  options.alternative = "onnx";
  EXPECT_THROW(FetchModel("net", {dir_ / "models"}, options), UsageError);
}

}  // namespace
}  // namespace woc
