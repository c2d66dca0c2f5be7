#include "woc/toolkit/support/html_page.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "woc/runtime/base/error.h"

namespace woc {
namespace {

TEST(HtmlPageTest, EscapesMarkupAndQuotes) {
  EXPECT_EQ(HtmlEscape("<a href=\"x\">Tom & Jerry's</a>"),
            "&lt;a href=&quot;x&quot;&gt;Tom &amp; Jerry&#39;s&lt;/a&gt;");
  EXPECT_EQ(HtmlEscape("plain"), "plain");
  EXPECT_EQ(HtmlEscape(std::string("bad \xff byte")), "bad \\xFF byte") << "not UTF-8";
}

TEST(HtmlPageTest, LinksEncodeEveryUnsafeByte) {
  EXPECT_EQ(UrlPath("thumbs/human/a~1.jpg"), "thumbs/human/a~1.jpg");
  EXPECT_EQ(UrlPath("a b/c#d?.png"), "a%20b/c%23d%3F.png");
  EXPECT_EQ(UrlPath("../x\"y"), "../x%22y");
}

TEST(HtmlPageTest, PageHasTitleStyleBodyAndScriptInOrder) {
  const std::string page = HtmlPage("a <b>", "p{color:red}", "<p>hi</p>", "let x = 1;");
  EXPECT_EQ(page.rfind("<!doctype html>", 0), 0u);
  EXPECT_NE(page.find("<title>a &lt;b&gt;</title>"), std::string::npos);
  EXPECT_NE(page.find("<meta charset=\"utf-8\">"), std::string::npos);
  const size_t style = page.find("<style>p{color:red}</style>");
  const size_t body = page.find("<p>hi</p>");
  const size_t script = page.find("<script>\nlet x = 1;</script>");
  ASSERT_NE(script, std::string::npos);
  EXPECT_LT(style, body);
  EXPECT_LT(body, script);
  EXPECT_EQ(HtmlPage("t", "", "b").find("<script>"), std::string::npos);
}

TEST(HtmlPageTest, ShrinksToTheLongerSideAndNeverEnlarges) {
  const cv::Mat wide(100, 400, CV_8UC3, cv::Scalar(1, 2, 3));
  double scale = 0;
  const cv::Mat small = ShrinkToFit(wide, 200, &scale);
  EXPECT_EQ(small.cols, 200);
  EXPECT_EQ(small.rows, 50);
  EXPECT_DOUBLE_EQ(scale, 0.5);
  const cv::Mat same = ShrinkToFit(wide, 1000, &scale);
  EXPECT_EQ(same.size(), wide.size());
  EXPECT_DOUBLE_EQ(scale, 1.0);
}

TEST(HtmlPageTest, JpegDecodesAndAnEmptyPictureNamesItsFile) {
  const std::string jpeg = EncodeJpeg(cv::Mat(20, 30, CV_8UC3, cv::Scalar(0, 0, 255)), 80, "t.jpg");
  const cv::Mat back = cv::imdecode(std::vector<uchar>(jpeg.begin(), jpeg.end()), cv::IMREAD_COLOR);
  EXPECT_EQ(back.size(), cv::Size(30, 20));
  try {
    EncodeJpeg(cv::Mat(), 80, "out/empty.jpg");
    FAIL() << "an empty picture was encoded";
  } catch (const IoError& error) {
    EXPECT_NE(std::string(error.what()).find("out/empty.jpg"), std::string::npos) << error.what();
  }
}

}  // namespace
}  // namespace woc
