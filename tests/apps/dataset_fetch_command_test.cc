// woc dataset fetch and woc dataset review through the real binary, against a loopback server:
// dead links among good ones (exit 3, every failure named), the review pages, a rerun that
// downloads nothing, `woc features` reading the index, and a fetch killed with SIGKILL midway
// whose rerun downloads only what was not finished.
#include <chrono>
#include <fcntl.h>
#include <fstream>
#include <gtest/gtest.h>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <signal.h>
#include <sys/wait.h>
#include <thread>
#include <unistd.h>

#include "http_test_server.h"
#include "synthetic_images.h"
#include "test_support.h"

namespace woc {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::json;
using testing::HttpResponse;
using testing::HttpTestServer;

// Options that keep every fault short.
std::vector<std::string> FastFlags() {
  return {"--connect-timeout",
          "2",
          "--stall-timeout",
          "1",
          "--timeout",
          "3",
          "--attempts",
          "2",
          "--backoff",
          "0.05",
          "--min-width",
          "16",
          "--min-height",
          "16",
          "--train-fraction",
          "0.5",
          "--test-fraction",
          "0.5",
          "-q"};
}

std::string ReadAll(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

void WriteManifest(const fs::path& path, const std::vector<Json>& records) {
  std::string text;
  for (const Json& record : records) text += record.dump() + "\n";
  testing::WriteTextFile(path, text);
}

Json UrlRecord(const std::string& id, const std::string& class_name, const std::string& url) {
  return Json{{"id", id},
              {"class", class_name},
              {"source", "bing"},
              {"url", url},
              {"license", "generated test image"}};
}

TEST(DatasetFetchCommandTest, DeadLinksAreNamedReviewWorksAndRerunDownloadsNothing) {
  testing::TemporaryDirectory dir;
  HttpTestServer server;
  std::vector<Json> records;
  std::vector<std::string> good_paths;
  const char* classes[] = {"forklift", "pallet", "human"};
  for (int i = 0; i < 9; ++i) {
    const std::string path = "/photos/" + std::to_string(i) + ".jpg";
    server.Route(
        path,
        HttpResponse::Ok(testing::EncodeJpeg(testing::PatternImage(i + 1, 128, 96)), "image/jpeg"));
    good_paths.push_back(path);
    records.push_back(UrlRecord("img-" + std::to_string(i), classes[i % 3], server.Url(path)));
  }
  server.Route("/gone.jpg", HttpResponse::Status(404));
  server.Route("/soft-404.jpg",
               HttpResponse::Ok("<!doctype html><title>Not here</title>", "image/jpeg"));
  server.Route("/down.jpg", HttpResponse::Status(503));
  records.insert(records.begin() + 2, UrlRecord("dead-404", "pallet", server.Url("/gone.jpg")));
  records.insert(records.begin() + 5, UrlRecord("dead-html", "human", server.Url("/soft-404.jpg")));
  records.push_back(UrlRecord("dead-503", "forklift", server.Url("/down.jpg")));
  WriteManifest(dir / "manifests/test.jsonl", records);
  const fs::path dataset = dir / "datasets/test";

  std::vector<std::string> args = {
      "dataset", "fetch", (dir / "manifests/test.jsonl").string(), "--out", dataset.string()};
  for (const std::string& flag : FastFlags()) args.push_back(flag);
  auto result = testing::RunWoc(args);
  ASSERT_EQ(result.exit_code, 3) << result.out << result.err;
  const std::map<std::string, std::string> expected = {
      {"dead-404", "http_404"}, {"dead-html", "html_page"}, {"dead-503", "http_status"}};
  for (const auto& [id, reason] : expected) {
    EXPECT_NE(result.out.find("failed " + id + ": " + reason), std::string::npos) << id << "\n"
                                                                                  << result.out;
  }
  EXPECT_NE(result.out.find("9 images"), std::string::npos) << result.out;
  const Json summary = Json::parse(ReadAll(dataset / "summary.json"));
  std::map<std::string, std::string> failures;
  for (const Json& failure : summary["failures"]) failures[failure["id"]] = failure["reason"];
  EXPECT_EQ(failures, expected);
  EXPECT_EQ(summary["per_source"]["bing"]["usable"], 9);
  EXPECT_NEAR(summary["per_source"]["bing"]["success_rate"].get<double>(), 0.75, 1e-9);
  EXPECT_TRUE(fs::exists(dir / "datasets/.cache/urls.jsonl"));

  result = testing::RunWoc({"dataset", "review", dataset.string(), "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find("review of 9 images in 3 classes"), std::string::npos) << result.out;
  for (const char* page : {"index.html", "forklift.html", "pallet.html", "human.html"}) {
    EXPECT_TRUE(fs::exists(dataset / "review" / page)) << page;
  }
  EXPECT_NE(ReadAll(dataset / "review/pallet.html").find("img-1  # reason"), std::string::npos);

  const std::string index = ReadAll(dataset / "index.jsonl");
  server.ResetCounts();
  result = testing::RunWoc(args);
  EXPECT_EQ(result.exit_code, 3) << result.err;
  for (const std::string& path : good_paths) EXPECT_EQ(server.Requests(path), 0) << path;
  EXPECT_NE(result.out.find("0 downloaded"), std::string::npos) << result.out;
  EXPECT_EQ(ReadAll(dataset / "index.jsonl"), index);

  result = testing::RunWoc({"features",
                dataset.string(),
                "--model",
                "hog",
                "--out",
                (dir / "features.h5").string(),
                "-q"});
  EXPECT_EQ(result.exit_code, 0) << result.out << result.err;
  EXPECT_TRUE(fs::exists(dir / "features.h5"));
}

// Starts woc with stdout and stderr thrown away; returns its pid.
pid_t Spawn(const std::vector<std::string>& args) {
  const pid_t pid = ::fork();
  if (pid == 0) {
    const int null = ::open("/dev/null", O_WRONLY);
    ::dup2(null, STDOUT_FILENO);
    ::dup2(null, STDERR_FILENO);
    std::vector<char*> argv;
    for (const std::string& arg : args) argv.push_back(const_cast<char*>(arg.c_str()));
    argv.push_back(nullptr);
    ::execv(argv[0], argv.data());
    ::_exit(127);
  }
  return pid;
}

std::set<std::string> UrlsInCache(const fs::path& map) {
  std::set<std::string> urls;
  std::ifstream in(map);
  std::string line;
  while (std::getline(in, line)) {
    try {
      urls.insert(Json::parse(line).at("url").get<std::string>());
    } catch (const std::exception&) {
      // A line torn by the kill.
    }
  }
  return urls;
}

TEST(DatasetFetchCommandTest, KilledFetchResumesWithoutDownloadingFinishedFilesAgain) {
  testing::TemporaryDirectory dir;
  HttpTestServer server;
  std::vector<Json> records;
  std::vector<std::string> paths;
  for (int i = 0; i < 12; ++i) {
    const std::string path = "/slow/" + std::to_string(i) + ".png";
    HttpResponse response = HttpResponse::Ok(testing::PatternPng(50 + i, 96, 96), "image/png");
    response.delay_seconds = 0.25;
    server.Route(path, response);
    paths.push_back(path);
    records.push_back(UrlRecord("slow-" + std::to_string(i), "pallet", server.Url(path)));
  }
  WriteManifest(dir / "m.jsonl", records);
  std::vector<std::string> args = {testing::WocBinary().string(),
                                   "dataset",
                                   "fetch",
                                   (dir / "m.jsonl").string(),
                                   "--out",
                                   (dir / "set").string(),
                                   "--transfers",
                                   "2"};
  for (const std::string& flag : FastFlags()) args.push_back(flag);
  const pid_t child = Spawn(args);
  ASSERT_GT(child, 0);
  const fs::path map = dir / ".cache/urls.jsonl";
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (UrlsInCache(map).size() < 3 && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ::kill(child, SIGKILL);
  int status = 0;
  ::waitpid(child, &status, 0);
  ASSERT_TRUE(WIFSIGNALED(status)) << "the fetch ended before it was killed";
  const std::set<std::string> finished = UrlsInCache(map);
  ASSERT_GE(finished.size(), 3u);
  ASSERT_LT(finished.size(), paths.size()) << "killed too late to test a resume";
  EXPECT_FALSE(fs::exists(dir / "set/index.jsonl")) << "no index from a killed run";
  std::map<std::string, int> before;
  for (const std::string& path : paths) before[path] = server.Requests(path);

  args.erase(args.begin());
  const auto result = testing::RunWoc(args);
  ASSERT_EQ(result.exit_code, 0) << result.out << result.err;
  for (const std::string& path : paths) {
    if (finished.count(server.Url(path)) != 0) {
      EXPECT_EQ(server.Requests(path), before[path]) << path << " was downloaded again";
    } else {
      EXPECT_EQ(server.Requests(path), before[path] + 1) << path;
    }
  }
  const Json summary = Json::parse(ReadAll(dir / "set/summary.json"));
  EXPECT_EQ(summary["images"], 12);
  EXPECT_EQ(summary["downloads"]["from_cache"], finished.size());
  size_t partials = 0;
  for (const auto& entry : fs::directory_iterator(dir / ".cache/tmp")) {
    (void)entry;
    ++partials;
  }
  EXPECT_EQ(partials, 0u) << "the killed run's partial download was not cleaned up";
}

// Issue 10, D5, as reported: the photos a manifest was imported from sit in OUT/images.
TEST(DatasetFetchCommandTest, FetchIntoAFolderOfPhotosDeletesNone) {
  testing::TemporaryDirectory dir;
  const fs::path photos = dir / "P/images";
  std::map<fs::path, std::string> originals;
  for (int i = 0; i < 4; ++i) {
    const fs::path path = photos / ("photo" + std::to_string(i) + ".png");
    originals[path] = testing::PatternPng(120 + i, 64, 64);
    testing::WriteTextFile(path, originals[path]);
  }
  auto result = testing::RunWoc({"dataset",
                     "import",
                     "--from",
                     "folder",
                     photos.string(),
                     "--class",
                     "human",
                     "--out",
                     (dir / "M.jsonl").string()});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  const std::vector<std::string> fetch = {"dataset",
                                          "fetch",
                                          (dir / "M.jsonl").string(),
                                          "--out",
                                          (dir / "P").string(),
                                          "--train-fraction",
                                          "0.5",
                                          "--test-fraction",
                                          "0.5",
                                          "-q"};
  const auto originals_intact = [&] {
    for (const auto& [path, content] : originals) {
      if (ReadAll(path) != content) return false;
    }
    return true;
  };
  result = testing::RunWoc(fetch);
  EXPECT_EQ(result.exit_code, 2) << result.out << result.err;
  EXPECT_NE(result.err.find("no woc dataset"), std::string::npos) << result.err;
  EXPECT_NE(result.err.find("--force"), std::string::npos) << result.err;
  EXPECT_TRUE(originals_intact());

  std::vector<std::string> forced = fetch;
  forced.push_back("--force");
  result = testing::RunWoc(forced);
  EXPECT_EQ(result.exit_code, 0) << result.out << result.err;
  EXPECT_TRUE(originals_intact());
  EXPECT_EQ(Json::parse(ReadAll(dir / "P/summary.json"))["images"], 4);
  result = testing::RunWoc(fetch);  // Now a woc dataset: no --force needed, and still nothing deleted.
  EXPECT_EQ(result.exit_code, 0) << result.out << result.err;
  EXPECT_TRUE(originals_intact());
}

// Issue 10, D8: a path to any readable file used to put its first bytes, as hex, in the summary.
TEST(DatasetFetchCommandTest, LocalPathsOutsideTheManifestsFolderAreRefused) {
  testing::TemporaryDirectory dir;
  const std::string secret = "PRIVATE KEY 0123456789\n";
  testing::WriteTextFile(dir / "home/secret", secret);
  const Json record = {{"id", "grab"},
                       {"class", "human"},
                       {"source", "local"},
                       {"path", (dir / "home/secret").string()}};
  WriteManifest(dir / "m/m.jsonl", {record});
  std::vector<std::string> args = {
      "dataset", "fetch", (dir / "m/m.jsonl").string(), "--out", (dir / "set").string(), "-q"};
  auto result = testing::RunWoc(args);
  EXPECT_EQ(result.exit_code, 1) << result.out << result.err;
  EXPECT_NE(result.err.find("m.jsonl:1"), std::string::npos) << result.err;
  EXPECT_NE(result.err.find("grab"), std::string::npos) << result.err;
  EXPECT_NE(result.err.find("--allow-outside-paths"), std::string::npos) << result.err;
  EXPECT_FALSE(fs::exists(dir / "set"));

  args.push_back("--allow-outside-paths");
  result = testing::RunWoc(args);
  EXPECT_EQ(result.exit_code, 3) << result.out << result.err;
  const std::string summary = ReadAll(dir / "set/summary.json");
  EXPECT_NE(summary.find("not_an_image"), std::string::npos) << summary;
  for (const std::string& leak : {std::string("5052495641544520"), std::string("PRIVATE")}) {
    EXPECT_EQ(summary.find(leak), std::string::npos) << leak << " in\n" << summary;
    EXPECT_EQ(result.out.find(leak), std::string::npos) << leak << " in\n" << result.out;
  }
}

TEST(DatasetFetchCommandTest, UsageErrors) {
  testing::TemporaryDirectory dir;
  testing::WriteTextFile(dir / "m.jsonl", "");
  auto result = testing::RunWoc({"dataset", "fetch", (dir / "m.jsonl").string()});
  EXPECT_EQ(result.exit_code, 2) << result.err;
  EXPECT_NE(result.err.find("--out"), std::string::npos) << result.err;
  result = testing::RunWoc({"dataset",
                "fetch",
                (dir / "m.jsonl").string(),
                "--out",
                (dir / "o").string(),
                "--train-fraction",
                "0.5"});
  EXPECT_EQ(result.exit_code, 2) << result.err;
  EXPECT_NE(result.err.find("fraction"), std::string::npos) << result.err;
  result = testing::RunWoc({"dataset",
                "fetch",
                (dir / "m.jsonl").string(),
                "--out",
                (dir / "o").string(),
                "--rejects",
                (dir / "none.txt").string()});
  EXPECT_EQ(result.exit_code, 2) << result.err;
  result = testing::RunWoc({"dataset", "review", (dir / "nothing").string()});
  EXPECT_EQ(result.exit_code, 2) << result.err;
  result = testing::RunWoc({"dataset", "review", dir.path().string()});
  EXPECT_EQ(result.exit_code, 1) << result.err;
  EXPECT_NE(result.err.find("index.jsonl"), std::string::npos) << result.err;
}

}  // namespace
}  // namespace woc
