// Downloading into the content-addressed cache from a loopback server that misbehaves in every
// way the web does: each good image must arrive, each bad one fail with the right reason, no
// transfer may hang, and a rerun (also after a cancellation) downloads nothing twice.
#include "woc/toolkit/dataset/fetch.h"

#include <atomic>
#include <chrono>
#include <fstream>
#include <gtest/gtest.h>
#include <mutex>
#include <random>
#include <sys/wait.h>
#include <thread>
#include <unistd.h>

#include "http_test_server.h"
#include "synthetic_images.h"
#include "test_support.h"

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/sha256.h"
#include "woc/toolkit/support/atomic_file.h"

namespace woc {
namespace {

namespace fs = std::filesystem;
using testing::HttpResponse;
using testing::HttpTestServer;
using testing::PatternPng;
using testing::TemporaryDirectory;

// Short limits so that the slow faults end within a second or two.
FetchOptions FastOptions() {
  FetchOptions options;
  options.connect_timeout_seconds = 2;
  options.stall_timeout_seconds = 1;
  options.transfer_timeout_seconds = 2.5;
  options.attempts = 3;
  options.backoff_seconds = 0.05;
  options.max_backoff_seconds = 0.2;
  options.max_retry_after_seconds = 5;
  options.max_bytes = 1 << 20;
  options.max_redirects = 3;
  options.max_transfers = 32;
  options.max_per_host = 32;
  return options;
}

size_t FilesIn(const fs::path& folder) {
  size_t count = 0;
  for (const auto& entry : fs::recursive_directory_iterator(folder)) {
    if (entry.is_regular_file()) ++count;
  }
  return count;
}

struct Expectation {
  std::string path;
  std::optional<FailureReason> reason;  // nullopt = must succeed.
  std::string body;                     // For successes: the bytes the cache must hold.
};

class FetchTest : public ::testing::Test {
 protected:
  FetchSummary Fetch(const std::vector<std::string>& paths,
                     const FetchOptions& options,
                     const CancellationToken* cancel = nullptr) {
    std::vector<FetchRequest> requests;
    for (const std::string& path : paths) requests.push_back({server_.Url(path), ""});
    DownloadCache cache(dir_ / "cache");
    return FetchUrls(requests, cache, options, nullptr, cancel);
  }

  TemporaryDirectory dir_;
  HttpTestServer server_;
};

TEST_F(FetchTest, EveryGoodImageArrivesAndEveryFaultHasItsReason) {
  std::vector<Expectation> expected;
  const auto good = [&](const std::string& path, std::string body) {
    expected.push_back({path, std::nullopt, body});
  };
  const auto bad = [&](const std::string& path, FailureReason reason) {
    expected.push_back({path, reason, ""});
  };
  for (int i = 1; i <= 3; ++i) {
    const std::string png = PatternPng(i);
    server_.Route("/good/" + std::to_string(i) + ".png", HttpResponse::Ok(png, "image/png"));
    good("/good/" + std::to_string(i) + ".png", png);
  }
  const std::string jpeg = testing::EncodeJpeg(testing::PatternImage(4));
  server_.Route("/good/4.jpg", HttpResponse::Ok(jpeg, "image/jpeg"));
  good("/good/4.jpg", jpeg);
  // The bytes decide, not the Content-Type.
  const std::string mislabelled = PatternPng(5);
  server_.Route("/wrong-type.png", HttpResponse::Ok(mislabelled, "text/html"));
  good("/wrong-type.png", mislabelled);

  bad("/missing.png", FailureReason::kHttp404);  // Not routed: the server answers 404.

  const std::string flaky = PatternPng(6);
  server_.RouteSequence("/flaky.png",
                        {HttpResponse::Status(500), HttpResponse::Ok(flaky, "image/png")});
  good("/flaky.png", flaky);

  std::mutex times_mutex;
  std::vector<std::chrono::steady_clock::time_point> busy_times;
  const std::string busy = PatternPng(7);
  server_.Route("/busy.png", [&](const testing::HttpRequest&, int calls) {
    std::lock_guard<std::mutex> lock(times_mutex);
    busy_times.push_back(std::chrono::steady_clock::now());
    if (calls > 0) return HttpResponse::Ok(busy, "image/png");
    HttpResponse response = HttpResponse::Status(429);
    response.headers.emplace_back("Retry-After", "1");
    return response;
  });
  good("/busy.png", busy);

  server_.Route("/always-503.png", HttpResponse::Status(503));
  bad("/always-503.png", FailureReason::kHttpStatus);

  const std::string after_reset = PatternPng(8);
  HttpResponse reset;
  reset.close_without_response = true;
  server_.RouteSequence("/reset.png", {reset, HttpResponse::Ok(after_reset, "image/png")});
  good("/reset.png", after_reset);

  HttpResponse truncated = HttpResponse::Ok(PatternPng(9), "image/png");
  truncated.content_length = static_cast<long long>(truncated.body.size()) + 1000;
  server_.Route("/truncated.png", truncated);
  bad("/truncated.png", FailureReason::kTruncated);

  server_.Route("/error-page.png",
                HttpResponse::Ok("<!DOCTYPE html>\n<html><body>This photo is no longer "
                                 "available</body></html>",
                                 "image/png"));
  bad("/error-page.png", FailureReason::kHtmlPage);

  std::string junk(5000, '\0');
  std::mt19937 random(1);
  for (char& c : junk) c = static_cast<char>(random() & 0x7F);
  junk[0] = 'x';
  server_.Route("/junk.jpg", HttpResponse::Ok(junk, "image/jpeg"));
  bad("/junk.jpg", FailureReason::kNotAnImage);

  server_.Route("/loop.png", HttpResponse::Redirect(302, "/loop.png"));
  bad("/loop.png", FailureReason::kRedirectLoop);
  server_.Route("/moved.png", HttpResponse::Redirect(301, "/good/1.png"));
  good("/moved.png", PatternPng(1));

  const std::string huge = PatternPng(10) + std::string(2 << 20, 'x');
  server_.Route("/huge.png", HttpResponse::Ok(huge, "image/png"));
  bad("/huge.png", FailureReason::kTooLarge);
  HttpResponse huge_unknown = HttpResponse::Ok(huge, "image/png");
  huge_unknown.send_content_length = false;
  server_.Route("/huge-unknown-length.png", huge_unknown);
  bad("/huge-unknown-length.png", FailureReason::kTooLarge);

  HttpResponse stall = HttpResponse::Ok(PatternPng(11), "image/png");
  stall.stall_after_bytes = 100;
  server_.Route("/stall.png", stall);
  bad("/stall.png", FailureReason::kStalled);

  HttpResponse silent = HttpResponse::Ok(PatternPng(12), "image/png");
  silent.delay_seconds = 30;  // Never answers within the test.
  server_.Route("/silent.png", silent);
  bad("/silent.png", FailureReason::kStalled);

  // 50 bytes every 0.3 s: fast enough not to stall, too slow to end in the overall timeout.
  HttpResponse trickle = HttpResponse::Ok(PatternPng(13, 300, 300), "image/png");
  trickle.chunk_bytes = 50;
  trickle.chunk_interval_seconds = 0.3;
  server_.Route("/trickle.png", trickle);
  bad("/trickle.png", FailureReason::kTimeout);

  std::vector<std::string> paths;
  for (const Expectation& e : expected) paths.push_back(e.path);
  const auto start = std::chrono::steady_clock::now();
  DownloadCache cache(dir_ / "cache");
  std::vector<FetchRequest> requests;
  for (const std::string& path : paths) requests.push_back({server_.Url(path), ""});
  requests.push_back({"file:///etc/hostname", ""});
  requests.push_back({"ftp://127.0.0.1/x.png", ""});
  requests.push_back({"http://[::1/x.png", ""});
  const FetchSummary summary = FetchUrls(requests, cache, FastOptions());
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  ASSERT_EQ(summary.results.size(), requests.size());

  size_t good_count = 0;
  for (size_t i = 0; i < expected.size(); ++i) {
    const FetchResult& result = summary.results[i];
    const Expectation& e = expected[i];
    EXPECT_EQ(result.url, server_.Url(e.path));
    if (!e.reason) {
      ++good_count;
      ASSERT_TRUE(result.ok) << e.path << ": " << ToString(result.failure->reason) << " "
                             << result.failure->detail;
      EXPECT_EQ(result.entry.sha256, Sha256Hex(e.body)) << e.path;
      EXPECT_EQ(result.entry.bytes, static_cast<int64_t>(e.body.size()));
      EXPECT_EQ(ReadFile(cache.BlobPath(result.entry.sha256)), e.body) << e.path;
      EXPECT_FALSE(result.from_cache);
    } else {
      EXPECT_FALSE(result.ok) << e.path;
      ASSERT_TRUE(result.failure.has_value()) << e.path;
      EXPECT_EQ(ToString(result.failure->reason), ToString(*e.reason))
          << e.path << ": " << result.failure->detail;
    }
  }
  for (size_t i = expected.size(); i < requests.size(); ++i) {
    ASSERT_TRUE(summary.results[i].failure.has_value()) << requests[i].url;
    EXPECT_EQ(summary.results[i].failure->reason, FailureReason::kBadUrl) << requests[i].url;
  }
  EXPECT_EQ(summary.failed, requests.size() - good_count);
  // /moved.png and /good/1.png are one blob; the flaky, busy and reset ones took two tries.
  EXPECT_EQ(summary.downloaded, good_count);
  EXPECT_EQ(server_.Requests("/missing.png"), 1);
  EXPECT_EQ(server_.Requests("/flaky.png"), 2);
  EXPECT_EQ(server_.Requests("/busy.png"), 2);
  EXPECT_EQ(server_.Requests("/reset.png"), 2);
  EXPECT_EQ(server_.Requests("/always-503.png"), 3);
  EXPECT_EQ(server_.Requests("/truncated.png"), 3);
  EXPECT_EQ(server_.Requests("/error-page.png"), 1);
  EXPECT_EQ(server_.Requests("/loop.png"), 4);  // The first request and 3 redirects.
  const auto result_of = [&](const std::string& path) -> const FetchResult& {
    for (size_t i = 0; i < expected.size(); ++i) {
      if (expected[i].path == path) return summary.results[i];
    }
    throw std::runtime_error("no request for " + path);
  };
  EXPECT_EQ(result_of("/always-503.png").attempts, 3);
  EXPECT_EQ(result_of("/always-503.png").http_status, 503);
  EXPECT_NE(result_of("/always-503.png").failure->detail.find("HTTP 503 after 3 attempts"),
            std::string::npos)
      << result_of("/always-503.png").failure->detail;
  EXPECT_EQ(result_of("/missing.png").http_status, 404);
  // Retry-After: 1 was honoured (the second request came at least a second later).
  ASSERT_EQ(busy_times.size(), 2u);
  EXPECT_GE(std::chrono::duration<double>(busy_times[1] - busy_times[0]).count(), 0.95);
  for (const testing::HttpRequest& request : server_.Log()) {
    EXPECT_EQ(request.headers.at("user-agent").rfind("woc/", 0), 0u)
        << request.headers.at("user-agent");
  }
  // Nothing hangs: every fault ended within its limits (a loose bound, not a benchmark).
  EXPECT_LT(seconds, 20);
  EXPECT_EQ(FilesIn(dir_ / "cache/tmp"), 0u) << "partial downloads were left behind";
  EXPECT_EQ(cache.entries(), good_count);
}

TEST_F(FetchTest, RerunDownloadsNothingTwice) {
  std::vector<std::string> paths;
  for (int i = 0; i < 6; ++i) {
    const std::string path = "/img/" + std::to_string(i) + ".png";
    server_.Route(path, HttpResponse::Ok(PatternPng(100 + i), "image/png"));
    paths.push_back(path);
  }
  paths.push_back("/dead.png");
  paths.push_back(paths.front());  // The same URL twice is fetched once.
  FetchSummary first = Fetch(paths, FastOptions());
  EXPECT_EQ(first.downloaded, 6u);
  EXPECT_EQ(first.failed, 1u);
  EXPECT_TRUE(first.results.back().ok);
  EXPECT_EQ(server_.Requests(paths.front()), 1);

  server_.ResetCounts();
  FetchSummary second = Fetch(paths, FastOptions());
  EXPECT_EQ(second.downloaded, 0u);
  EXPECT_EQ(second.from_cache, 7u);
  for (int i = 0; i < 6; ++i) EXPECT_EQ(server_.Requests(paths[i]), 0) << paths[i];
  EXPECT_EQ(server_.Requests("/dead.png"), 1) << "failures are tried again";
  for (size_t i = 0; i < paths.size(); ++i) {
    EXPECT_EQ(second.results[i].ok, first.results[i].ok);
    EXPECT_EQ(second.results[i].entry.sha256, first.results[i].entry.sha256);
  }

  // --offline: the cache answers; anything else is not_cached, and no request is made.
  server_.ResetCounts();
  FetchOptions offline = FastOptions();
  offline.offline = true;
  FetchSummary third = Fetch(paths, offline);
  EXPECT_EQ(server_.TotalRequests(), 0);
  EXPECT_TRUE(third.results[0].ok);
  EXPECT_EQ(third.results[6].failure->reason, FailureReason::kNotCached);
}

TEST_F(FetchTest, ChecksTheExpectedSha256AndUsesItAsAKey) {
  const std::string png = PatternPng(200);
  server_.Route("/a.png", HttpResponse::Ok(png, "image/png"));
  server_.Route("/b.png", HttpResponse::Ok(PatternPng(201), "image/png"));
  DownloadCache cache(dir_ / "cache");
  const std::string wrong(64, 'a');
  FetchSummary summary =
      FetchUrls({{server_.Url("/a.png"), Sha256Hex(png)}, {server_.Url("/b.png"), wrong}},
                cache,
                FastOptions());
  EXPECT_TRUE(summary.results[0].ok);
  ASSERT_FALSE(summary.results[1].ok);
  EXPECT_EQ(summary.results[1].failure->reason, FailureReason::kSha256Mismatch);
  EXPECT_NE(summary.results[1].failure->detail.find(wrong), std::string::npos);

  // Another URL with the same content hash needs no download at all.
  server_.ResetCounts();
  summary = FetchUrls({{server_.Url("/mirror-of-a.png"), Sha256Hex(png)}}, cache, FastOptions());
  EXPECT_TRUE(summary.results[0].ok);
  EXPECT_TRUE(summary.results[0].from_cache);
  EXPECT_EQ(server_.TotalRequests(), 0);
}

TEST_F(FetchTest, CancellationAbortsAndTheRerunResumes) {
  std::vector<std::string> paths;
  for (int i = 0; i < 10; ++i) {
    const std::string path = "/slow/" + std::to_string(i) + ".png";
    HttpResponse response = HttpResponse::Ok(PatternPng(300 + i), "image/png");
    response.delay_seconds = 0.15;
    server_.Route(path, response);
    paths.push_back(path);
  }
  FetchOptions options = FastOptions();
  options.max_transfers = 2;
  CancellationToken token;
  {
    DownloadCache cache(dir_ / "cache");
    std::vector<FetchRequest> requests;
    for (const std::string& path : paths) requests.push_back({server_.Url(path), ""});
    std::thread canceller([&] {
      while (cache.entries() < 3) std::this_thread::sleep_for(std::chrono::milliseconds(5));
      token.Cancel();
    });
    EXPECT_THROW(FetchUrls(requests, cache, options, nullptr, &token), CancelledError);
    canceller.join();
  }
  EXPECT_EQ(FilesIn(dir_ / "cache/tmp"), 0u);
  std::vector<int> before;
  for (const std::string& path : paths) before.push_back(server_.Requests(path));

  DownloadCache reopened(dir_ / "cache");
  const size_t finished = reopened.entries();
  EXPECT_GE(finished, 3u);
  EXPECT_LT(finished, paths.size()) << "the cancellation came too late to test anything";
  std::vector<FetchRequest> requests;
  for (const std::string& path : paths) requests.push_back({server_.Url(path), ""});
  const FetchSummary rerun = FetchUrls(requests, reopened, options);
  EXPECT_EQ(rerun.failed, 0u);
  EXPECT_EQ(rerun.from_cache, finished);
  EXPECT_EQ(rerun.downloaded, paths.size() - finished);
  for (size_t i = 0; i < paths.size(); ++i) {
    if (rerun.results[i].from_cache) {
      EXPECT_EQ(server_.Requests(paths[i]), before[i]) << paths[i] << " was downloaded again";
    } else {
      EXPECT_EQ(server_.Requests(paths[i]), before[i] + 1) << paths[i];
    }
  }
}

TEST_F(FetchTest, KeepsToThePerHostLimit) {
  std::atomic<int> in_flight{0};
  std::atomic<int> most{0};
  std::vector<std::string> paths;
  for (int i = 0; i < 8; ++i) {
    const std::string path = "/limited/" + std::to_string(i) + ".png";
    const std::string png = PatternPng(400 + i);
    server_.Route(path, [&, png](const testing::HttpRequest&, int) {
      const int now = ++in_flight;
      int seen = most.load();
      while (now > seen && !most.compare_exchange_weak(seen, now)) {
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
      --in_flight;
      return HttpResponse::Ok(png, "image/png");
    });
    paths.push_back(path);
  }
  FetchOptions options = FastOptions();
  options.max_per_host = 2;
  const FetchSummary summary = Fetch(paths, options);
  EXPECT_EQ(summary.downloaded, 8u);
  EXPECT_LE(most.load(), 2);
  EXPECT_GE(most.load(), 1);
}

TEST_F(FetchTest, RetryAfterBeyondTheLimitFailsAtOnce) {
  HttpResponse response = HttpResponse::Status(429);
  response.headers.emplace_back("Retry-After", "3600");
  server_.Route("/later.png", response);
  const FetchSummary summary = Fetch({"/later.png"}, FastOptions());
  ASSERT_FALSE(summary.results[0].ok);
  EXPECT_EQ(summary.results[0].failure->reason, FailureReason::kRateLimited);
  EXPECT_NE(summary.results[0].failure->detail.find("Retry-After 3600"), std::string::npos)
      << summary.results[0].failure->detail;
  EXPECT_EQ(server_.Requests("/later.png"), 1);
}

TEST_F(FetchTest, FileUrlsOnlyWithTheFlag) {
  const std::string png = PatternPng(500);
  testing::WriteTextFile(dir_ / "local.png", png);
  const std::string url = "file://" + (dir_ / "local.png").string();
  DownloadCache cache(dir_ / "cache");
  FetchOptions options = FastOptions();
  FetchSummary summary = FetchUrls({{url, ""}}, cache, options);
  ASSERT_FALSE(summary.results[0].ok);
  EXPECT_EQ(summary.results[0].failure->reason, FailureReason::kBadUrl);
  options.allow_file_urls = true;
  summary = FetchUrls({{url, ""}, {"file://" + (dir_ / "none.png").string(), ""}}, cache, options);
  ASSERT_TRUE(summary.results[0].ok) << summary.results[0].failure->detail;
  EXPECT_EQ(summary.results[0].entry.sha256, Sha256Hex(png));
  ASSERT_FALSE(summary.results[1].ok);
  EXPECT_EQ(summary.results[1].failure->reason, FailureReason::kMissingFile);
  // A redirect never leads to a file.
  server_.Route("/to-file.png", HttpResponse::Redirect(302, url));
  summary = FetchUrls({{server_.Url("/to-file.png"), ""}}, cache, options);
  ASSERT_FALSE(summary.results[0].ok);
  EXPECT_EQ(summary.results[0].failure->reason, FailureReason::kBadUrl)
      << summary.results[0].failure->detail;
}

TEST(DownloadCacheTest, SkipsATornLineAndRemovesPartialsOfDeadRuns) {
  TemporaryDirectory dir;
  const fs::path root = dir / "cache";
  const std::string body = PatternPng(600);
  {
    DownloadCache cache(root);
    const fs::path temporary = cache.NewTemporaryPath();
    testing::WriteTextFile(temporary, body);
    cache.Add(
        "http://a.example/x.png",
        temporary,
        DownloadCache::Entry{Sha256Hex(body), static_cast<int64_t>(body.size()), "image/png"});
  }
  // A run killed in the middle of appending, and one killed in the middle of a download.
  std::ofstream(root / "urls.jsonl", std::ios::app)
      << "{\"url\": \"http://a.example/y.png\", \"sha";
  const pid_t child = ::fork();
  if (child == 0) ::_exit(0);
  ::waitpid(child, nullptr, 0);  // Its pid now belongs to no process.
  testing::WriteTextFile(root / "tmp" / (std::to_string(child) + "-0.part"), "partial");
  testing::WriteTextFile(root / "tmp" / (std::to_string(::getpid()) + "-99999.part"), "mine");

  DownloadCache cache(root);
  EXPECT_EQ(cache.entries(), 1u);
  EXPECT_EQ(cache.skipped_lines(), 1u);
  const auto entry = cache.Find("http://a.example/x.png");
  ASSERT_TRUE(entry.has_value());
  EXPECT_EQ(entry->sha256, Sha256Hex(body));
  EXPECT_EQ(entry->content_type, "image/png");
  EXPECT_EQ(cache.BlobPath(entry->sha256),
            root / "sha256" / entry->sha256.substr(0, 2) / entry->sha256);
  EXPECT_FALSE(fs::exists(root / "tmp" / (std::to_string(child) + "-0.part")));
  EXPECT_TRUE(fs::exists(root / "tmp" / (std::to_string(::getpid()) + "-99999.part")));
  // An entry whose blob was deleted by hand counts as absent.
  fs::remove(cache.BlobPath(entry->sha256));
  EXPECT_FALSE(cache.Find("http://a.example/x.png").has_value());
}

// Regression: "bytes": 1e300 went through get<int64_t>(), an undefined float-to-integer
// conversion, and negative sizes were accepted.
TEST(DownloadCacheTest, UrlMapSkipsLinesWithoutAUsableSize) {
  const std::string sha = Sha256Hex("x");
  auto line = [&](const std::string& url, const std::string& bytes) {
    return "{\"url\": \"" + url + "\", \"sha256\": \"" + sha + "\", \"bytes\": " + bytes + "}\n";
  };
  size_t skipped = 0;
  const auto entries = DownloadCache::ParseUrlMap(
      line("http://a/1", "12") + line("http://a/2", "1e300") + line("http://a/3", "-1") +
          line("http://a/4", "1.5") + line("http://a/5", "18446744073709551615") +
          line("http://a/6", "\"7\"") + "\r\n" + line("http://a/7", "0"),
      &skipped);
  EXPECT_EQ(skipped, 5u);
  ASSERT_EQ(entries.size(), 2u);
  EXPECT_EQ(entries.at("http://a/1").bytes, 12);
  EXPECT_EQ(entries.at("http://a/7").bytes, 0);
  EXPECT_EQ(entries.at("http://a/7").sha256, sha);
}

TEST(FetchOptionsTest, CheckNamesTheBadOption) {
  EXPECT_NO_THROW(FetchOptions{}.Check());
  const auto message = [](FetchOptions options) {
    try {
      options.Check();
    } catch (const UsageError& error) {
      return std::string(error.what());
    }
    return std::string("(no error)");
  };
  FetchOptions options;
  options.max_per_host = 0;
  EXPECT_NE(message(options).find("max_per_host"), std::string::npos);
  options = FetchOptions{};
  options.stall_timeout_seconds = 0;
  EXPECT_NE(message(options).find("stall_timeout_seconds"), std::string::npos);
  options = FetchOptions{};
  options.connect_timeout_seconds = -1;
  EXPECT_NE(message(options).find("connect_timeout_seconds"), std::string::npos);
  options = FetchOptions{};
  options.backoff_seconds = 100;
  EXPECT_NE(message(options).find("backoff"), std::string::npos);
  options = FetchOptions{};
  options.max_bytes = 0;
  EXPECT_NE(message(options).find("max_bytes"), std::string::npos);
  EXPECT_EQ(DefaultUserAgent().rfind("woc/", 0), 0u);
}

}  // namespace
}  // namespace woc
