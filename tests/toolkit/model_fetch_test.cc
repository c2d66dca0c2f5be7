// Downloading model files: file:// URLs and a tiny HTTP server on the loopback interface
// (range requests, a server that ignores them, a connection that drops, a stalled transfer),
// verification, refused downloads and FetchModel over a description. Nothing leaves the machine.
#include "woc/toolkit/model_fetch.h"

#include <arpa/inet.h>
#include <atomic>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <gtest/gtest.h>
#include <mutex>
#include <netinet/in.h>
#include <nlohmann/json.hpp>
#include <poll.h>
#include <random>
#include <sys/socket.h>
#include <thread>
#include <unistd.h>

#include "error_message.h"
#include "test_support.h"

#include "woc/runtime/error.h"
#include "woc/runtime/sha256.h"

namespace woc {
namespace {

using Json = nlohmann::json;

std::string RandomBytes(size_t size, uint32_t seed) {
  std::mt19937 random(seed);
  std::string bytes(size, '\0');
  for (char& byte : bytes) byte = static_cast<char>(random() & 0xFF);
  return bytes;
}

std::string ReadAll(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

std::string FileUrl(const std::filesystem::path& path) { return "file://" + path.string(); }

ModelFile Expected(const std::string& name, const std::string& content) {
  ModelFile file;
  file.file_name = name;
  file.sha256 = Sha256Hex(content);
  file.size_bytes = static_cast<int64_t>(content.size());
  return file;
}

// Serves one body at /file on 127.0.0.1 in a thread, one connection at a time.
class LoopbackServer {
 public:
  enum class Mode {
    kNormal,       // Honours "Range: bytes=N-" with 206.
    kIgnoreRange,  // Always sends the whole body with 200.
    kDropAfter,    // Sends `limit` bytes of the body (after headers of the full length), closes.
    kStallAfter,   // Sends `limit` bytes, then nothing until stopped.
  };

  LoopbackServer(std::string body, Mode mode, size_t limit = 0)
      : body_(std::move(body)), mode_(mode), limit_(limit) {
    listener_ = ::socket(AF_INET, SOCK_STREAM, 0);
    const int one = 1;
    ::setsockopt(listener_, SOL_SOCKET, SO_REUSEADDR, &one, sizeof(one));
    sockaddr_in address{};
    address.sin_family = AF_INET;
    address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    address.sin_port = 0;
    if (::bind(listener_, reinterpret_cast<sockaddr*>(&address), sizeof(address)) != 0 ||
        ::listen(listener_, 4) != 0) {
      throw std::runtime_error("cannot listen on the loopback interface");
    }
    socklen_t length = sizeof(address);
    ::getsockname(listener_, reinterpret_cast<sockaddr*>(&address), &length);
    port_ = ntohs(address.sin_port);
    thread_ = std::thread([this] { Serve(); });
  }

  ~LoopbackServer() {
    stop_ = true;
    thread_.join();
    ::close(listener_);
  }

  std::string Url(const std::string& path = "/file") const {
    return "http://127.0.0.1:" + std::to_string(port_) + path;
  }
  std::vector<std::string> ranges() {
    std::lock_guard<std::mutex> lock(mutex_);
    return ranges_;
  }

 private:
  bool Wait(int fd, short events) {
    pollfd poll_fd{fd, events, 0};
    while (!stop_) {
      if (::poll(&poll_fd, 1, 50) > 0) return true;
    }
    return false;
  }

  void Send(int fd, std::string_view data) {
    while (!data.empty() && !stop_) {
      const ssize_t sent = ::send(fd, data.data(), data.size(), MSG_NOSIGNAL);
      if (sent <= 0) return;
      data.remove_prefix(static_cast<size_t>(sent));
    }
  }

  void Serve() {
    while (Wait(listener_, POLLIN)) {
      const int client = ::accept(listener_, nullptr, nullptr);
      if (client < 0) continue;
      std::string request;
      char buffer[1024];
      while (request.find("\r\n\r\n") == std::string::npos && Wait(client, POLLIN)) {
        const ssize_t got = ::recv(client, buffer, sizeof(buffer), 0);
        if (got <= 0) break;
        request.append(buffer, static_cast<size_t>(got));
      }
      Respond(client, request);
      ::close(client);
    }
  }

  void Respond(int client, const std::string& request) {
    if (request.rfind("GET /file ", 0) != 0) {
      Send(client, "HTTP/1.1 404 Not Found\r\nContent-Length: 0\r\nConnection: close\r\n\r\n");
      return;
    }
    size_t from = 0;
    const auto range = request.find("Range: bytes=");
    if (range != std::string::npos) {
      const std::string value =
          request.substr(range + 13, request.find("\r\n", range) - range - 13);
      {
        std::lock_guard<std::mutex> lock(mutex_);
        ranges_.push_back(value);
      }
      if (mode_ != Mode::kIgnoreRange) from = std::stoul(value);
    }
    std::string headers;
    if (from > 0) {
      headers = "HTTP/1.1 206 Partial Content\r\nContent-Range: bytes " + std::to_string(from) +
                "-" + std::to_string(body_.size() - 1) + "/" + std::to_string(body_.size()) +
                "\r\n";
    } else {
      headers = "HTTP/1.1 200 OK\r\n";
    }
    headers +=
        "Content-Length: " + std::to_string(body_.size() - from) + "\r\nConnection: close\r\n\r\n";
    Send(client, headers);
    const std::string_view rest = std::string_view(body_).substr(from);
    if (mode_ == Mode::kDropAfter || mode_ == Mode::kStallAfter) {
      Send(client, rest.substr(0, limit_));
      if (mode_ == Mode::kStallAfter) {
        while (!stop_) std::this_thread::sleep_for(std::chrono::milliseconds(20));
      }
      return;
    }
    Send(client, rest);
  }

  std::string body_;
  Mode mode_;
  size_t limit_;
  int listener_ = -1;
  int port_ = 0;
  std::atomic<bool> stop_{false};
  std::thread thread_;
  std::mutex mutex_;
  std::vector<std::string> ranges_;
};

ModelFetchOptions QuickOptions() {
  ModelFetchOptions options;
  options.connect_timeout_seconds = 5;
  options.stall_timeout_seconds = 2;
  options.attempts = 1;
  return options;
}

class ModelFetchTest : public ::testing::Test {
 protected:
  void SetUp() override {
    // A proxy from the environment must not see loopback requests.
    ::setenv("no_proxy", "127.0.0.1,localhost", 1);
    ::setenv("NO_PROXY", "127.0.0.1,localhost", 1);
  }

  testing::TemporaryDirectory dir_;
};

TEST_F(ModelFetchTest, FileUrlDownloadsAndVerifies) {
  const std::string content = RandomBytes(200000, 1);
  testing::WriteTextFile(dir_ / "source" / "net.weights", content);
  const auto target = dir_ / "out" / "net.weights";
  const DownloadResult result = DownloadFile(FileUrl(dir_ / "source" / "net.weights"),
                                             target,
                                             Expected("net.weights", content),
                                             QuickOptions());
  EXPECT_EQ(ReadAll(target), content);
  EXPECT_EQ(result.bytes_downloaded, 200000);
  EXPECT_EQ(result.resumed_from, 0);
  EXPECT_EQ(result.sha256, Sha256Hex(content));
  EXPECT_EQ(result.verified_by, "sha256");
  EXPECT_FALSE(std::filesystem::exists(dir_ / "out" / "net.weights.part"));
}

TEST_F(ModelFetchTest, PartialFileIsResumedFromAFileUrl) {
  const std::string content = RandomBytes(100000, 2);
  testing::WriteTextFile(dir_ / "net.weights", content);
  const auto target = dir_ / "out" / "copy.weights";
  testing::WriteTextFile(dir_ / "out" / "copy.weights.part", content.substr(0, 30000));
  const DownloadResult result = DownloadFile(
      FileUrl(dir_ / "net.weights"), target, Expected("copy.weights", content), QuickOptions());
  EXPECT_EQ(result.resumed_from, 30000);
  EXPECT_EQ(result.bytes_downloaded, 70000);
  EXPECT_EQ(ReadAll(target), content);
}

TEST_F(ModelFetchTest, DroppedHttpTransferKeepsThePartAndTheNextRunResumesIt) {
  const std::string content = RandomBytes(300000, 3);
  const auto target = dir_ / "tiny.weights";
  {
    LoopbackServer dropping(content, LoopbackServer::Mode::kDropAfter, 120000);
    EXPECT_THROW(
        DownloadFile(dropping.Url(), target, Expected("tiny.weights", content), QuickOptions()),
        IoError);
    const std::string message = testing::ErrorMessage([&] {
      DownloadFile(dropping.Url(), target, Expected("tiny.weights", content), QuickOptions());
    });
    EXPECT_NE(message.find("run again to resume"), std::string::npos) << message;
  }
  EXPECT_FALSE(std::filesystem::exists(target));
  const int64_t kept = static_cast<int64_t>(std::filesystem::file_size(dir_ / "tiny.weights.part"));
  EXPECT_GE(kept, 120000);  // Both attempts above dropped after 120000 more bytes.
  LoopbackServer server(content, LoopbackServer::Mode::kNormal);
  const DownloadResult result =
      DownloadFile(server.Url(), target, Expected("tiny.weights", content), QuickOptions());
  EXPECT_EQ(result.resumed_from, kept);
  EXPECT_EQ(result.bytes_downloaded, 300000 - kept);
  ASSERT_EQ(server.ranges().size(), 1u);
  EXPECT_EQ(server.ranges()[0], std::to_string(kept) + "-");
  EXPECT_EQ(ReadAll(target), content);
}

TEST_F(ModelFetchTest, RetriesResumeWithinOneCall) {
  const std::string content = RandomBytes(50000, 4);
  LoopbackServer dropping(content, LoopbackServer::Mode::kDropAfter, 20000);
  ModelFetchOptions options = QuickOptions();
  options.attempts = 3;  // 20000 + 20000 + 10000 bytes.
  const DownloadResult result =
      DownloadFile(dropping.Url(), dir_ / "f", Expected("f", content), options);
  EXPECT_EQ(ReadAll(dir_ / "f"), content);
  EXPECT_EQ(dropping.ranges(), (std::vector<std::string>{"20000-", "40000-"}));
  EXPECT_EQ(result.bytes_downloaded, 50000);
}

TEST_F(ModelFetchTest, ServerIgnoringTheRangeReplacesThePartialFile) {
  const std::string content = RandomBytes(40000, 5);
  testing::WriteTextFile(dir_ / "f.part", std::string(1000, 'x'));  // Not a prefix of content.
  LoopbackServer server(content, LoopbackServer::Mode::kIgnoreRange);
  ModelFile expected = Expected("f", content);
  const DownloadResult result = DownloadFile(server.Url(), dir_ / "f", expected, QuickOptions());
  EXPECT_EQ(ReadAll(dir_ / "f"), content);
  EXPECT_EQ(result.resumed_from, 0);
  EXPECT_EQ(server.ranges(), (std::vector<std::string>{"1000-"}));
}

TEST_F(ModelFetchTest, DigestMismatchDeletesTheDownloadAndNamesTheUrl) {
  const std::string content = RandomBytes(5000, 6);
  testing::WriteTextFile(dir_ / "src", content);
  ModelFile expected = Expected("f", content);
  expected.sha256 = Sha256Hex("something else");
  const std::string url = FileUrl(dir_ / "src");
  EXPECT_THROW(DownloadFile(url, dir_ / "f", expected, QuickOptions()), InputError);
  const std::string message =
      testing::ErrorMessage([&] { DownloadFile(url, dir_ / "f", expected, QuickOptions()); });
  EXPECT_NE(message.find(url), std::string::npos) << message;
  EXPECT_NE(message.find(expected.sha256), std::string::npos) << message;
  EXPECT_NE(message.find(Sha256Hex(content)), std::string::npos) << message;
  EXPECT_FALSE(std::filesystem::exists(dir_ / "f"));
  EXPECT_FALSE(std::filesystem::exists(dir_ / "f.part"));

  // Without a SHA-256 the published SHA-1 decides.
  expected.sha256.clear();
  expected.sha1 = Sha1Hex(content);
  EXPECT_EQ(DownloadFile(url, dir_ / "f", expected, QuickOptions()).verified_by, "sha1");
}

TEST_F(ModelFetchTest, StalledTransferTimesOut) {
  const std::string content = RandomBytes(100000, 7);
  // Stalls right after the headers: curl averages the speed over a few seconds, so data sent
  // before a stall would only delay the timeout.
  LoopbackServer server(content, LoopbackServer::Mode::kStallAfter, 0);
  ModelFetchOptions options = QuickOptions();
  options.stall_timeout_seconds = 1;
  std::string message;
  try {
    DownloadFile(server.Url(), dir_ / "f", Expected("f", content), options);
    ADD_FAILURE() << "a stalled transfer did not fail";
  } catch (const IoError& error) {
    message = error.what();
  }
  EXPECT_NE(message.find("stalled"), std::string::npos) << message;
  EXPECT_NE(message.find("1 s"), std::string::npos) << message;
  EXPECT_FALSE(std::filesystem::exists(dir_ / "f"));
}

TEST_F(ModelFetchTest, UnreachableHostSaysThereMayBeNoNetwork) {
  int port = 0;
  {
    LoopbackServer closed("x", LoopbackServer::Mode::kNormal);  // Take a free port, then free it.
    port = std::stoi(closed.Url().substr(17, closed.Url().find('/', 17) - 17));
  }
  const std::string url = "http://127.0.0.1:" + std::to_string(port) + "/file";
  const ModelFile expected = Expected("f", "x");
  EXPECT_THROW(DownloadFile(url, dir_ / "f", expected, QuickOptions()), IoError);
  const std::string message =
      testing::ErrorMessage([&] { DownloadFile(url, dir_ / "f", expected, QuickOptions()); });
  EXPECT_NE(message.find("cannot reach 127.0.0.1"), std::string::npos) << message;
  EXPECT_NE(message.find("network connection"), std::string::npos) << message;
  EXPECT_NE(message.find("--model-dir"), std::string::npos) << message;
  EXPECT_FALSE(std::filesystem::exists(dir_ / "f.part"));  // Nothing to resume, nothing left.
}

TEST_F(ModelFetchTest, HttpErrorStatusIsReported) {
  LoopbackServer server("abc", LoopbackServer::Mode::kNormal);
  const std::string message = testing::ErrorMessage([&] {
    DownloadFile(server.Url("/missing"), dir_ / "f", Expected("f", "abc"), QuickOptions());
  });
  EXPECT_NE(message.find("HTTP 404"), std::string::npos) << message;
}

TEST_F(ModelFetchTest, CancelledBeforeStartIsCancelledError) {
  testing::WriteTextFile(dir_ / "src", "abc");
  CancellationToken cancel;
  cancel.Cancel();
  EXPECT_THROW(DownloadFile(FileUrl(dir_ / "src"),
                            dir_ / "f",
                            Expected("f", "abc"),
                            QuickOptions(),
                            nullptr,
                            &cancel),
               CancelledError);
}

TEST_F(ModelFetchTest, OptionsAreChecked) {
  ModelFetchOptions options;
  EXPECT_NO_THROW(options.Check());
  options.attempts = 0;
  EXPECT_THROW(options.Check(), UsageError);
  options = ModelFetchOptions{};
  options.stall_timeout_seconds = 0;
  EXPECT_THROW(options.Check(), UsageError);
}

// A description with three files: one already in the model folder, one to download, one without
// a URL that is nowhere.
TEST_F(ModelFetchTest, FetchModelKeepsPresentFilesDownloadsMissingOnesAndReportsFailures) {
  const std::string config = "[net]\n";
  const std::string weights = RandomBytes(64000, 8);
  testing::WriteTextFile(dir_ / "models" / "net.cfg", config);
  testing::WriteTextFile(dir_ / "server" / "net.weights", weights);
  const Json description = {
      {"name", "net"},
      {"framework", "darknet"},
      {"files",
       {{{"role", "config"}, {"file", "net.cfg"}, {"sha256", Sha256Hex(config)}},
        {{"role", "weights"},
         {"file", "net.weights"},
         {"sha256", Sha256Hex(weights)},
         {"size", weights.size()},
         {"url", FileUrl(dir_ / "server" / "net.weights")}},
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
  EXPECT_EQ(ReadAll(dir_ / "downloads" / "net.weights"), weights);
  EXPECT_EQ(summary.files[2].status, "failed");
  EXPECT_NE(summary.files[2].error.find("no download URL"), std::string::npos)
      << summary.files[2].error;
  EXPECT_EQ(summary.failed, 1);
  EXPECT_NE(summary.BriefReport().find("1 present, 1 downloaded, 1 failed"), std::string::npos)
      << summary.BriefReport();
  EXPECT_EQ(Json::parse(summary.ToJson())["files"][1]["status"], "downloaded");

  // A second run finds everything in place and downloads nothing.
  const ModelFetchSummary again = FetchModel("net", {dir_ / "models"}, options);
  EXPECT_EQ(again.files[1].status, "present");
  EXPECT_EQ(again.files[1].path, dir_ / "downloads" / "net.weights");

  // A corrupt copy in the way is reported, not overwritten.
  testing::WriteTextFile(dir_ / "downloads" / "net.weights", "corrupt");
  const ModelFetchSummary corrupt = FetchModel("net", {dir_ / "models"}, options);
  EXPECT_EQ(corrupt.files[1].status, "failed");
  EXPECT_NE(corrupt.files[1].error.find("delete it"), std::string::npos) << corrupt.files[1].error;
  EXPECT_EQ(ReadAll(dir_ / "downloads" / "net.weights"), "corrupt");

  options.alternative = "onnx";
  EXPECT_THROW(FetchModel("net", {dir_ / "models"}, options), UsageError);
}

}  // namespace
}  // namespace woc
