// The download client itself: which URLs the policy lets through, its options, and a download
// without resume. Resume, caps, stalls and cancellation are tested through its two callers
// (fetch_test, model_fetch_test) against the loopback server.
#include "woc/toolkit/support/http_download.h"

#include <cstdlib>
#include <gtest/gtest.h>

#include "error_message.h"
#include "http_test_server.h"
#include "test_support.h"

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/file_reading.h"

namespace woc {
namespace {

namespace fs = std::filesystem;
using testing::HttpResponse;
using testing::HttpTestServer;

TEST(CheckDownloadUrlTest, OnlyHttpAndHttpsUnlessFilesAreAllowed) {
  EXPECT_FALSE(CheckDownloadUrl("http://a.example/x", false).has_value());
  EXPECT_FALSE(CheckDownloadUrl("HTTPS://a.example/x", false).has_value());
  const std::optional<Failure> ftp = CheckDownloadUrl("ftp://a.example/x", false);
  ASSERT_TRUE(ftp.has_value());
  EXPECT_EQ(ftp->reason, FailureReason::kBadUrl);
  EXPECT_EQ(ftp->detail, "the scheme \"ftp\" is not downloaded (allowed: http, https)");
  const std::optional<Failure> file = CheckDownloadUrl("file:///tmp/x", false);
  ASSERT_TRUE(file.has_value());
  EXPECT_EQ(file->detail, "the scheme \"file\" is not downloaded (allowed: http, https)");
  EXPECT_FALSE(CheckDownloadUrl("file:///tmp/x", true).has_value());
  EXPECT_EQ(CheckDownloadUrl("ftp://a.example/x", true)->detail,
            "the scheme \"ftp\" is not downloaded (allowed: http, https, file)");
  // Text before a colon that cannot be a scheme is not quoted as one.
  EXPECT_EQ(CheckDownloadUrl("images/a b:1.jpg", false)->detail,
            "not a URL with a scheme (allowed: http, https)");
  EXPECT_EQ(CheckDownloadUrl("", false)->detail, "not a URL with a scheme (allowed: http, https)");
}

TEST(HttpDownloadOptionsTest, CheckNamesTheBadField) {
  EXPECT_NO_THROW(HttpDownloadOptions{}.Check());
  HttpDownloadOptions options;
  options.max_bytes = 0;
  EXPECT_NE(testing::ErrorMessage([&] { options.Check(); }).find("max_bytes"), std::string::npos);
  options = HttpDownloadOptions{};
  options.transfer_timeout_seconds = -1;
  EXPECT_NE(testing::ErrorMessage([&] { options.Check(); }).find("transfer_timeout_seconds"),
            std::string::npos);
  options = HttpDownloadOptions{};
  options.stall_timeout_seconds = 0;
  EXPECT_NE(testing::ErrorMessage([&] { options.Check(); }).find("stall_timeout_seconds"),
            std::string::npos);
}

class HttpDownloadTest : public ::testing::Test {
 protected:
  testing::TemporaryDirectory dir_;
  HttpTestServer server_;
};

TEST_F(HttpDownloadTest, RefusedUrlIsAFailureAndTouchesNothing) {
  const HttpDownloadResult result =
      DownloadOverHttp("ftp://127.0.0.1/x", dir_ / "x.part", HttpDownloadOptions{});
  ASSERT_TRUE(result.failure.has_value());
  EXPECT_EQ(result.failure->reason, FailureReason::kBadUrl);
  EXPECT_FALSE(result.connected);
  EXPECT_FALSE(fs::exists(dir_ / "x.part"));
}

TEST_F(HttpDownloadTest, WithoutResumeAnOldPartialFileIsReplaced) {
  server_.Route("/x", HttpResponse::Ok("fresh body", "text/plain"));
  testing::WriteTextFile(dir_ / "x.part", "an older, longer partial file");
  const HttpDownloadResult result =
      DownloadOverHttp(server_.Url("/x"), dir_ / "x.part", HttpDownloadOptions{});
  ASSERT_FALSE(result.failure.has_value()) << result.failure->detail;
  EXPECT_EQ(result.http_status, 200);
  EXPECT_EQ(result.bytes_received, 10);
  EXPECT_EQ(result.resumed_from, 0);
  EXPECT_EQ(result.content_type, "text/plain");
  EXPECT_EQ(ReadFile(dir_ / "x.part"), "fresh body");
  EXPECT_EQ(server_.Log().at(0).headers.count("range"), 0u);
}

TEST_F(HttpDownloadTest, RedirectsAreCappedAndAnErrorPageIsNotWritten) {
  server_.Route("/loop", HttpResponse::Redirect(302, "/loop"));
  HttpDownloadOptions options;
  options.max_redirects = 2;
  HttpDownloadResult result = DownloadOverHttp(server_.Url("/loop"), dir_ / "x.part", options);
  ASSERT_TRUE(result.failure.has_value());
  EXPECT_EQ(result.failure->reason, FailureReason::kRedirectLoop);
  EXPECT_EQ(result.failure->detail, "more than 2 redirects");
  EXPECT_EQ(server_.Requests("/loop"), 3);

  server_.Route("/gone", HttpResponse::Status(503, "<html>down for maintenance</html>"));
  result = DownloadOverHttp(server_.Url("/gone"), dir_ / "x.part", options);
  ASSERT_TRUE(result.failure.has_value());
  EXPECT_EQ(result.failure->detail, "HTTP 503");
  EXPECT_TRUE(result.retryable);
  EXPECT_EQ(fs::file_size(dir_ / "x.part"), 0u);
}

}  // namespace
}  // namespace woc
