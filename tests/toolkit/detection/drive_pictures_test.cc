#include "woc/toolkit/detection/drive_pictures.h"

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "test_support.h"

#include "woc/runtime/base/error.h"

namespace woc {
namespace {

namespace fs = std::filesystem;

Track MakeTrack(int64_t id, Eigen::Vector2d position_m, Eigen::Vector2d velocity_mps) {
  Track track;
  track.id = id;
  track.state = TrackState::kConfirmed;
  track.world_frame = true;
  track.position_m = position_m;
  track.velocity_mps = velocity_mps;
  track.class_name = "human";
  return track;
}

// Pixels within `radius_px` of `centre` that are not the white background.
int DrawnPixelsNear(const cv::Mat& image, cv::Point2d centre, int radius_px) {
  int drawn = 0;
  for (int dy = -radius_px; dy <= radius_px; ++dy) {
    for (int dx = -radius_px; dx <= radius_px; ++dx) {
      const cv::Point p(static_cast<int>(centre.x) + dx, static_cast<int>(centre.y) + dy);
      if (p.x < 0 || p.y < 0 || p.x >= image.cols || p.y >= image.rows) continue;
      if (image.at<cv::Vec3b>(p) != cv::Vec3b(255, 255, 255)) ++drawn;
    }
  }
  return drawn;
}

TEST(MedianFrameRateTest, UsesTheMedianIntervalAndFallsBack) {
  // One dropped frame (0.2 s gap) does not move the median of 0.1 s intervals.
  EXPECT_NEAR(MedianFrameRate({0.0, 0.1, 0.2, 0.4, 0.5, 0.6}), 10.0, 1e-9);
  EXPECT_DOUBLE_EQ(MedianFrameRate({1.0}, 7.0), 7.0);
  EXPECT_DOUBLE_EQ(MedianFrameRate({1.0, 1.0, 1.0}, 7.0), 7.0);
}

TEST(TopDownPlotTest, DrawsEachConfirmedTrackWhereTheViewPutsIt) {
  TrackPlot plot;
  // Off the 2 m grid lines, so that only a track's own drawing is found there.
  const std::vector<Eigen::Vector2d> ends = {{6.5, 1.3}, {3.3, -2.3}, {8.7, 0.7}};
  for (int step = 0; step <= 10; ++step) {
    const double t = 0.1 * step;
    plot.AddTrack(t, MakeTrack(1, ends[0] - Eigen::Vector2d(1 - t, 0), {1, 0}));
    plot.AddTrack(t, MakeTrack(2, ends[1] + Eigen::Vector2d(0, 1 - t), {0, -1}));
    plot.AddTrack(t, MakeTrack(3, ends[2], {0, 0}));
    plot.AddTruckPosition({0.5 * step, 0});
  }
  Track tentative = MakeTrack(4, {-20, -20}, {0, 0});
  tentative.state = TrackState::kTentative;
  plot.AddTrack(1.0, tentative);

  const TopDownPlotOptions options;
  const cv::Mat image = DrawTopDownPlot(plot, options);
  ASSERT_EQ(image.size(), cv::Size(800, 800));
  ASSERT_EQ(image.type(), CV_8UC3);
  EXPECT_EQ(plot.confirmed_tracks(), 3u);
  const TopDownView view(plot, options);
  for (const Eigen::Vector2d& end : ends) {
    const cv::Point2d pixel = view.ToPixel(end);
    EXPECT_GT(DrawnPixelsNear(image, pixel, 3), 10) << "no track drawn at " << end.transpose();
  }
  // A tentative track is left out, and so does not stretch the view to (-20, -20).
  EXPECT_GT(view.min_m().x(), -5);
  // Empty floor far from every track and from the grid lines stays background.
  EXPECT_EQ(DrawnPixelsNear(image, view.ToPixel({7.7, -3.3}), 2), 0);
}

TEST(TopDownPlotTest, RefusesBadOptions) {
  TopDownPlotOptions options;
  options.size_px = 10;
  EXPECT_THROW(DrawTopDownPlot(TrackPlot(), options), InputError);
}

TEST(AnnotatedVideoTest, WritesFramesThatReadBackInOrder) {
  testing::TemporaryDirectory dir;
  const fs::path target = dir / "annotated.avi";
  {
    AnnotatedVideo video(target, 12.5);
    for (int i = 0; i < 7; ++i) {
      cv::Mat frame(120, 160, CV_8UC3, cv::Scalar(0, 0, 0));
      cv::rectangle(frame, cv::Rect(i * 20, 0, 20, 120), cv::Scalar(255, 255, 255), cv::FILLED);
      video.Add(frame);
    }
    // A frame of another size is scaled to the first one's.
    video.Add(cv::Mat(60, 80, CV_8UC3, cv::Scalar(0, 0, 0)));
    EXPECT_FALSE(fs::exists(target)) << "the video appears only when finished";
    const VideoSummary summary = video.Finish();
    EXPECT_EQ(summary.frames, 8u);
    EXPECT_DOUBLE_EQ(summary.fps, 13);
    EXPECT_EQ(summary.file, target.string());
    EXPECT_EQ(summary.bytes, fs::file_size(target));
  }
  std::vector<fs::path> left;
  for (const auto& entry : fs::directory_iterator(dir.path())) left.push_back(entry.path());
  EXPECT_EQ(left, std::vector<fs::path>{target}) << "no temporary file is left";

  cv::VideoCapture capture(target.string(), cv::CAP_OPENCV_MJPEG);
  ASSERT_TRUE(capture.isOpened());
  EXPECT_NEAR(capture.get(cv::CAP_PROP_FPS), 13, 0.01) << "12.5 to a whole number";
  std::vector<cv::Mat> frames;
  for (cv::Mat frame; capture.read(frame);) frames.push_back(frame.clone());
  ASSERT_EQ(frames.size(), 8u);
  for (int i = 0; i < 7; ++i) {
    ASSERT_EQ(frames[static_cast<size_t>(i)].size(), cv::Size(160, 120));
    // Frame i has its white band at columns 20 i .. 20 i + 19.
    const cv::Vec3b band = frames[static_cast<size_t>(i)].at<cv::Vec3b>(60, i * 20 + 10);
    EXPECT_GT(band[0], 200) << "frame " << i;
  }
}

TEST(AnnotatedVideoTest, AFailedRunLeavesNoFile) {
  testing::TemporaryDirectory dir;
  const fs::path target = dir / "annotated.avi";
  {
    AnnotatedVideo video(target, 10);
    video.Add(cv::Mat(40, 40, CV_8UC3, cv::Scalar(1, 2, 3)));
    // Destroyed without Finish, as when a later frame throws.
  }
  EXPECT_TRUE(fs::is_empty(dir.path()));
  EXPECT_THROW(AnnotatedVideo(target, 0), InputError);
  AnnotatedVideo unused(target, 10);
  EXPECT_EQ(unused.Finish().file, "");
  EXPECT_FALSE(fs::exists(target));
}

}  // namespace
}  // namespace woc
