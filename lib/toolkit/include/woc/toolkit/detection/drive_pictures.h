// The drive as pictures, for `woc detect`: a video of the annotated frames (annotated.avi) and,
// with tracking, a top-down plot of the tracks on the floor (tracks_topdown.png).
//
// The video is Motion-JPEG in an AVI container, written by OpenCV's own AVI/MJPEG writer
// (cv::CAP_OPENCV_MJPEG): it is part of every OpenCV build, needs no ffmpeg or codec download,
// and each frame stays a JPEG that any player or browser plugin decodes.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <map>
#include <opencv2/core.hpp>
#include <opencv2/videoio.hpp>
#include <string>
#include <vector>

#include "woc/runtime/perception/pipeline.h"

namespace woc {

// The frame rate of frames taken at `timestamps_s` (seconds, in frame order): one over the
// median interval between consecutive frames, so a dropped frame or a late one does not change
// it. `fallback_fps` when there are fewer than two frames or the median is not positive.
double MedianFrameRate(const std::vector<double>& timestamps_s, double fallback_fps = 10.0);

// What AnnotatedVideo wrote.
struct VideoSummary {
  std::string file;  // The video's path; "" when no frame was written.
  size_t frames = 0;
  double fps = 0;      // As the AVI header has it: the rate asked for, to a whole number.
  cv::Size size;       // Frame size, pixels (the first frame's).
  uint64_t bytes = 0;  // File size.
  double seconds = 0;  // Time spent encoding and writing.
};

// An MJPEG AVI written frame by frame to a temporary file beside `target` (its name ends in
// ".avi", which the writer needs) and renamed onto `target` by Finish, so a failed run never
// leaves a half-written video under the target's name. The frame rate is rounded to a whole
// number, the only kind OpenCV's AVI writer stores (12.5 plays as 13). The destructor removes the
// temporary file when Finish was not reached. A killed run leaves it (".<target>.tmp-PID-N.avi"):
// OutputFolder takes it for the target's own, so a rerun is not refused, and the rerun's Finish
// removes it (RemoveStaleTemporaries knows the target's extension). Not thread-safe.
class AnnotatedVideo {
 public:
  // Writes nothing until the first frame. Throws InputError when `fps` is not positive.
  AnnotatedVideo(std::filesystem::path target, double fps, int jpeg_quality = 80);
  ~AnnotatedVideo();
  AnnotatedVideo(const AnnotatedVideo&) = delete;
  AnnotatedVideo& operator=(const AnnotatedVideo&) = delete;

  // Appends a BGR frame (CV_8UC3). A frame of another size than the first is resized to it.
  // Throws IoError naming the target when the writer cannot be opened.
  void Add(const cv::Mat& frame_bgr);
  // Closes the video and moves it onto the target. With no frame written nothing is written
  // and the summary's file is "". Throws IoError when the file cannot be moved into place.
  VideoSummary Finish();

 private:
  std::filesystem::path target_;
  std::filesystem::path temporary_;
  int jpeg_quality_;
  cv::VideoWriter writer_;
  VideoSummary summary_;
};

// Options of the top-down plot.
struct TopDownPlotOptions {
  int size_px = 800;           // Width and height of the image.
  int margin_px = 60;          // Room for the axes' labels around the plotted area.
  double arrow_seconds = 1.0;  // A velocity arrow ends where the track will be this much later.
  double arrow_every_s = 1.0;  // Arrows along a track at about this spacing in time.
  double min_extent_m = 4.0;   // The plotted area spans at least this much on each axis.

  // Throws InputError naming the option when a value is out of range.
  void Check() const;
};

// One track in the plot: its filtered positions in the track frame, frame by frame.
struct PlottedTrack {
  int64_t id = 0;
  bool confirmed = false;  // Was confirmed at some frame; only those are drawn.
  std::string class_name;  // The last fused class.
  std::vector<double> times_s;
  std::vector<Eigen::Vector2d> positions_m;
  std::vector<Eigen::Vector2d> velocities_mps;
};

// Tracks and the truck's path over a run, on the floor plane, collected frame by frame.
class TrackPlot {
 public:
  // Adds the tracks of one frame and the truck's position from its pose (world_from_vehicle,
  // when the frame had one and the tracks are in the world frame).
  void Add(double time_s, const FrameResult& result);
  // The same from parts, for tests.
  void AddTrack(double time_s, const Track& track);
  void AddTruckPosition(const Eigen::Vector2d& position_m) { truck_path_m_.push_back(position_m); }

  bool world_frame() const { return world_frame_; }
  const std::map<int64_t, PlottedTrack>& tracks() const { return tracks_; }
  size_t confirmed_tracks() const;
  const std::vector<Eigen::Vector2d>& truck_path_m() const { return truck_path_m_; }

 private:
  bool world_frame_ = false;
  std::map<int64_t, PlottedTrack> tracks_;
  std::vector<Eigen::Vector2d> truck_path_m_;
};

// Where floor points land in the plot: x to the right, y up, the same scale on both axes, the
// confirmed tracks and the truck's path (the origin in the vehicle frame) inside.
class TopDownView {
 public:
  TopDownView(const TrackPlot& plot, const TopDownPlotOptions& options);
  cv::Point2d ToPixel(const Eigen::Vector2d& position_m) const;
  double pixels_per_m() const { return pixels_per_m_; }
  Eigen::Vector2d min_m() const { return min_m_; }
  Eigen::Vector2d max_m() const { return max_m_; }

 private:
  Eigen::Vector2d min_m_, max_m_;
  double pixels_per_m_ = 1;
  int size_px_ = 0;
  int margin_px_ = 0;
};

// Draws the plot (BGR, options.size_px square, white background): a metre grid with labelled
// axes and a scale bar, each confirmed track's path with velocity arrows and its id and class at
// its last position, the truck's path (or the truck at the origin in the vehicle frame).
// Throws InputError when the options fail Check().
cv::Mat DrawTopDownPlot(const TrackPlot& plot, const TopDownPlotOptions& options = {});

}  // namespace woc
