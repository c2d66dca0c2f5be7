// `woc detect --track` on a rendered drive as the real binary: annotated.avi and
// tracks_topdown.png are written, decode, and are linked from report.html; --no-video and
// --no-annotated leave the video out.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include "test_support.h"

#include "woc/runtime/base/file_reading.h"

namespace woc {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::json;

// A drive of `frames` frames at 10 Hz with poses (woc synth --motion), its floor taught in.
fs::path MakeDrive(const fs::path& dir, int frames) {
  auto result = testing::RunWoc({"synth",
                                 "--motion",
                                 "--out",
                                 dir.string(),
                                 "--frames",
                                 std::to_string(frames),
                                 "--fps",
                                 "10",
                                 "--seed",
                                 "7",
                                 "--no-crops",
                                 "-q"});
  EXPECT_EQ(result.exit_code, 0) << result.err;
  const fs::path recording = dir / "recording";
  result = testing::RunWoc({"calibrate", recording.string(), "--frames", "2", "-q"});
  EXPECT_EQ(result.exit_code, 0) << result.err;
  return recording;
}

TEST(DrivePicturesCommandTest, DetectWithTrackingWritesTheVideoAndThePlot) {
  testing::TemporaryDirectory dir;
  const fs::path recording = MakeDrive(dir / "drive", 20);
  const fs::path out = dir / "detect";
  auto result = testing::RunWoc(
      {"detect", recording.string(), "--out", out.string(), "--track", "--no-crops", "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err << result.out;

  cv::VideoCapture capture((out / "annotated.avi").string(), cv::CAP_OPENCV_MJPEG);
  ASSERT_TRUE(capture.isOpened());
  EXPECT_NEAR(capture.get(cv::CAP_PROP_FPS), 10.0, 0.01) << "the recording's frame rate";
  const fs::path annotated = fs::directory_iterator(out / "annotated")->path();
  const cv::Mat one_annotated = cv::imread(annotated.string());
  ASSERT_FALSE(one_annotated.empty()) << annotated;
  size_t frames = 0;
  for (cv::Mat frame; capture.read(frame); ++frames) {
    EXPECT_EQ(frame.size(), one_annotated.size());
  }
  EXPECT_EQ(frames, 20u);

  const cv::Mat plot = cv::imread((out / "tracks_topdown.png").string());
  ASSERT_FALSE(plot.empty());
  EXPECT_EQ(plot.size(), cv::Size(800, 800));

  const Json summary = Json::parse(ReadFile(out / "summary.json"));
  EXPECT_EQ(summary["video"]["frames"], 20);
  EXPECT_EQ(summary["video"]["bytes"], fs::file_size(out / "annotated.avi"));
  const std::string page = ReadFile(out / "report.html");
  EXPECT_NE(page.find("href=\"annotated.avi\""), std::string::npos);
  EXPECT_NE(page.find("src=\"tracks_topdown.png\""), std::string::npos);

  // A rerun without the video removes the earlier one, and the page no longer links it.
  result = testing::RunWoc(
      {"detect", recording.string(), "--out", out.string(), "--no-video", "--no-crops", "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err << result.out;
  EXPECT_FALSE(fs::exists(out / "annotated.avi"));
  EXPECT_FALSE(fs::exists(out / "tracks_topdown.png")) << "no plot without --track";
  EXPECT_EQ(ReadFile(out / "report.html").find("annotated.avi"), std::string::npos);

  result = testing::RunWoc({"detect",
                            recording.string(),
                            "--out",
                            (dir / "bare").string(),
                            "--no-annotated",
                            "--no-crops",
                            "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err << result.out;
  EXPECT_FALSE(fs::exists(dir / "bare" / "annotated.avi")) << "no frames, no video";
}

}  // namespace
}  // namespace woc
