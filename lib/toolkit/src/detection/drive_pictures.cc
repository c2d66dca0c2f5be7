#include "woc/toolkit/detection/drive_pictures.h"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "woc/internal/stopwatch.h"
#include "woc/runtime/base/error.h"
#include "woc/toolkit/support/atomic_file.h"

namespace woc {
namespace {

namespace fs = std::filesystem;

const cv::Scalar kGridColour(225, 225, 225);
const cv::Scalar kAxisColour(90, 90, 90);
const cv::Scalar kTruckColour(40, 40, 40);

// Distinct colours for neighbouring ids (BGR).
cv::Scalar TrackColour(int64_t id) {
  static const cv::Scalar kColours[] = {{200, 90, 20},
                                        {30, 140, 230},
                                        {60, 170, 60},
                                        {40, 40, 210},
                                        {170, 80, 160},
                                        {120, 120, 20},
                                        {20, 100, 140},
                                        {150, 40, 90}};
  return kColours[static_cast<size_t>(id) % (sizeof(kColours) / sizeof(kColours[0]))];
}

// A grid step of 1, 2 or 5 times a power of ten that gives about `lines` lines over `extent_m`.
double GridStep(double extent_m, double lines) {
  const double raw = extent_m / lines;
  const double power = std::pow(10.0, std::floor(std::log10(raw)));
  for (const double factor : {1.0, 2.0, 5.0}) {
    if (factor * power >= raw) return factor * power;
  }
  return 10 * power;
}

std::string MetresText(double value_m) {
  std::ostringstream text;
  const double rounded = std::round(value_m * 100) / 100;
  text << std::setprecision(3) << (rounded == 0 ? 0.0 : rounded);
  return text.str();
}

void Label(cv::Mat& image, const std::string& text, cv::Point origin, const cv::Scalar& colour) {
  cv::putText(image, text, origin, cv::FONT_HERSHEY_SIMPLEX, 0.42, colour, 1, cv::LINE_AA);
}

cv::Point Round(const cv::Point2d& point) {
  return {static_cast<int>(std::lround(point.x)), static_cast<int>(std::lround(point.y))};
}

void DrawGrid(cv::Mat& image, const TopDownView& view, const TopDownPlotOptions& options) {
  const Eigen::Vector2d min = view.min_m(), max = view.max_m();
  const double step = GridStep(std::max(max.x() - min.x(), max.y() - min.y()), 8);
  const int low = options.margin_px, high = options.size_px - options.margin_px;
  for (double x = std::ceil(min.x() / step) * step; x <= max.x() + 1e-9; x += step) {
    const int px = Round(view.ToPixel({x, min.y()})).x;
    cv::line(image, {px, low}, {px, high}, std::abs(x) < 1e-9 ? kAxisColour : kGridColour, 1);
    Label(image, MetresText(x), {px - 10, high + 16}, kAxisColour);
  }
  for (double y = std::ceil(min.y() / step) * step; y <= max.y() + 1e-9; y += step) {
    const int py = Round(view.ToPixel({min.x(), y})).y;
    cv::line(image, {low, py}, {high, py}, std::abs(y) < 1e-9 ? kAxisColour : kGridColour, 1);
    Label(image, MetresText(y), {low - 44, py + 4}, kAxisColour);
  }
  cv::rectangle(image, cv::Point(low, low), cv::Point(high, high), kAxisColour, 1);
  Label(image, "x (m)", {high - 40, high + 36}, kAxisColour);
  Label(image, "y (m)", {8, low - 12}, kAxisColour);
  // The scale bar: one grid step, under the plot's right end.
  const int bar_px = static_cast<int>(std::lround(step * view.pixels_per_m()));
  const cv::Point bar_end(high, options.size_px - 14);
  cv::line(image, bar_end - cv::Point(bar_px, 0), bar_end, kTruckColour, 3);
  Label(image, MetresText(step) + " m", bar_end - cv::Point(bar_px + 60, -4), kTruckColour);
}

void DrawTruck(cv::Mat& image, const TrackPlot& plot, const TopDownView& view) {
  std::vector<cv::Point> path;
  for (const Eigen::Vector2d& position : plot.truck_path_m()) {
    path.push_back(Round(view.ToPixel(position)));
  }
  if (!plot.world_frame() || path.empty()) {
    const cv::Point origin = Round(view.ToPixel(Eigen::Vector2d::Zero()));
    cv::drawMarker(image, origin, kTruckColour, cv::MARKER_TRIANGLE_UP, 14, 2);
    Label(image, "truck", origin + cv::Point(8, 16), kTruckColour);
    return;
  }
  cv::polylines(image, path, false, kTruckColour, 2, cv::LINE_AA);
  cv::drawMarker(image, path.back(), kTruckColour, cv::MARKER_TRIANGLE_UP, 14, 2);
  Label(image, "truck", path.back() + cv::Point(8, 16), kTruckColour);
}

void DrawTrack(cv::Mat& image,
               const PlottedTrack& track,
               const TopDownView& view,
               const TopDownPlotOptions& options) {
  const cv::Scalar colour = TrackColour(track.id);
  std::vector<cv::Point> path;
  for (const Eigen::Vector2d& position : track.positions_m) {
    path.push_back(Round(view.ToPixel(position)));
  }
  cv::polylines(image, path, false, colour, 2, cv::LINE_AA);
  double next_arrow_s = track.times_s.front();
  for (size_t i = 0; i < track.positions_m.size(); ++i) {
    const bool last = i + 1 == track.positions_m.size();
    if (!last && track.times_s[i] < next_arrow_s) continue;
    next_arrow_s = track.times_s[i] + options.arrow_every_s;
    const Eigen::Vector2d ahead =
        track.positions_m[i] + track.velocities_mps[i] * options.arrow_seconds;
    cv::arrowedLine(image, path[i], Round(view.ToPixel(ahead)), colour, 1, cv::LINE_AA, 0, 0.25);
  }
  cv::circle(image, path.back(), 4, colour, cv::FILLED, cv::LINE_AA);
  std::string text = "#" + std::to_string(track.id);
  if (!track.class_name.empty()) text += " " + track.class_name;
  Label(image, text, path.back() + cv::Point(6, -6), colour);
}

}  // namespace

double MedianFrameRate(const std::vector<double>& timestamps_s, double fallback_fps) {
  std::vector<double> intervals;
  for (size_t i = 1; i < timestamps_s.size(); ++i) {
    intervals.push_back(timestamps_s[i] - timestamps_s[i - 1]);
  }
  if (intervals.empty()) return fallback_fps;
  const auto middle = intervals.begin() + static_cast<std::ptrdiff_t>(intervals.size() / 2);
  std::nth_element(intervals.begin(), middle, intervals.end());
  const double median_s = *middle;
  return median_s > 0 && std::isfinite(median_s) ? 1.0 / median_s : fallback_fps;
}

AnnotatedVideo::AnnotatedVideo(fs::path target, double fps, int jpeg_quality)
    : target_(std::move(target)), jpeg_quality_(jpeg_quality) {
  if (!(fps > 0 && std::isfinite(fps))) {
    throw InputError(ExpectedFound("a frame rate > 0", NumberText(fps)), {target_.string()});
  }
  // OpenCV's AVI writer keeps a whole number of frames per second in the header; say so.
  summary_.fps = std::max(1.0, std::round(fps));
}

AnnotatedVideo::~AnnotatedVideo() {
  if (temporary_.empty()) return;
  writer_.release();
  std::error_code error;
  fs::remove(temporary_, error);  // A failed run leaves no half-written video behind.
}

void AnnotatedVideo::Add(const cv::Mat& frame_bgr) {
  const internal::Stopwatch elapsed;
  if (!writer_.isOpened()) {
    RequireWritableFileTarget(target_, "the video");
    // OpenCV's MJPEG writer only writes names ending in ".avi"; the rest of the name is the
    // usual temporary one, which OutputFolder takes for the target's own file.
    temporary_ = TemporaryPathFor(target_);
    temporary_ += ".avi";
    summary_.size = frame_bgr.size();
    if (!writer_.open(temporary_.string(),
                      cv::CAP_OPENCV_MJPEG,
                      cv::VideoWriter::fourcc('M', 'J', 'P', 'G'),
                      summary_.fps,
                      summary_.size,
                      {cv::VIDEOWRITER_PROP_QUALITY, jpeg_quality_})) {
      throw IoError("cannot open OpenCV's MJPEG writer", {target_.string()});
    }
  }
  if (frame_bgr.size() == summary_.size) {
    writer_.write(frame_bgr);
  } else {
    cv::Mat resized;
    cv::resize(frame_bgr, resized, summary_.size, 0, 0, cv::INTER_AREA);
    writer_.write(resized);
  }
  ++summary_.frames;
  summary_.seconds += elapsed.Seconds();
}

VideoSummary AnnotatedVideo::Finish() {
  if (temporary_.empty()) return summary_;
  const internal::Stopwatch elapsed;
  writer_.release();  // Writes the AVI index and closes the file.
  // WriteAtomically syncs and renames; the video it "writes" is the finished temporary file.
  WriteAtomically(target_,
                  [this](const fs::path& temporary) { fs::rename(temporary_, temporary); });
  temporary_.clear();
  summary_.file = target_.string();
  summary_.bytes = fs::file_size(target_);
  summary_.seconds += elapsed.Seconds();
  return summary_;
}

void TopDownPlotOptions::Check() const {
  const auto require = [](bool ok, const std::string& expected, double value, const char* name) {
    if (!ok) throw InputError(ExpectedFound(expected, NumberText(value)), {"", 0, name});
  };
  require(size_px >= 200 && size_px <= 4000, "a size in [200, 4000] px", size_px, "size_px");
  require(margin_px >= 0 && 3 * margin_px < size_px,
          "a margin below a third of the size",
          margin_px,
          "margin_px");
  require(arrow_seconds >= 0, "seconds >= 0", arrow_seconds, "arrow_seconds");
  require(arrow_every_s > 0, "seconds > 0", arrow_every_s, "arrow_every_s");
  require(min_extent_m > 0, "metres > 0", min_extent_m, "min_extent_m");
}

void TrackPlot::Add(double time_s, const FrameResult& result) {
  for (const Track& track : result.tracks) AddTrack(time_s, track);
  if (world_frame_ && result.world_from_vehicle) {
    AddTruckPosition(result.world_from_vehicle->translation.head<2>());
  }
}

void TrackPlot::AddTrack(double time_s, const Track& track) {
  world_frame_ = world_frame_ || track.world_frame;
  PlottedTrack& plotted = tracks_[track.id];
  plotted.id = track.id;
  plotted.confirmed = plotted.confirmed || track.state == TrackState::kConfirmed;
  plotted.class_name = track.class_name;
  plotted.times_s.push_back(time_s);
  plotted.positions_m.push_back(track.position_m);
  plotted.velocities_mps.push_back(track.velocity_mps);
}

size_t TrackPlot::confirmed_tracks() const {
  return static_cast<size_t>(std::count_if(
      tracks_.begin(), tracks_.end(), [](const auto& entry) { return entry.second.confirmed; }));
}

TopDownView::TopDownView(const TrackPlot& plot, const TopDownPlotOptions& options)
    : size_px_(options.size_px), margin_px_(options.margin_px) {
  // The truck belongs in the view: at the origin in the vehicle frame, along its path otherwise.
  min_m_ = max_m_ = plot.world_frame() && !plot.truck_path_m().empty() ? plot.truck_path_m()[0]
                                                                       : Eigen::Vector2d::Zero();
  for (const Eigen::Vector2d& position : plot.truck_path_m()) {
    min_m_ = min_m_.cwiseMin(position);
    max_m_ = max_m_.cwiseMax(position);
  }
  for (const auto& [id, track] : plot.tracks()) {
    if (!track.confirmed) continue;
    for (size_t i = 0; i < track.positions_m.size(); ++i) {
      // The arrow's tip too, so that an arrow does not run off the plot.
      const Eigen::Vector2d tip =
          track.positions_m[i] + track.velocities_mps[i] * options.arrow_seconds;
      min_m_ = min_m_.cwiseMin(track.positions_m[i]).cwiseMin(tip);
      max_m_ = max_m_.cwiseMax(track.positions_m[i]).cwiseMax(tip);
    }
  }
  // A square area with a little room around the points, so both axes share one scale.
  const Eigen::Vector2d centre = (min_m_ + max_m_) / 2;
  const double half = std::max((max_m_ - min_m_).maxCoeff() * 0.55, options.min_extent_m / 2);
  min_m_ = centre.array() - half;
  max_m_ = centre.array() + half;
  pixels_per_m_ = (size_px_ - 2 * margin_px_) / (2 * half);
}

cv::Point2d TopDownView::ToPixel(const Eigen::Vector2d& position_m) const {
  return {margin_px_ + (position_m.x() - min_m_.x()) * pixels_per_m_,
          size_px_ - margin_px_ - (position_m.y() - min_m_.y()) * pixels_per_m_};
}

cv::Mat DrawTopDownPlot(const TrackPlot& plot, const TopDownPlotOptions& options) {
  options.Check();
  cv::Mat image(options.size_px, options.size_px, CV_8UC3, cv::Scalar(255, 255, 255));
  const TopDownView view(plot, options);
  DrawGrid(image, view, options);
  DrawTruck(image, plot, view);
  for (const auto& [id, track] : plot.tracks()) {
    if (track.confirmed && !track.positions_m.empty()) DrawTrack(image, track, view, options);
  }
  const std::string title =
      std::string("confirmed tracks: ") + std::to_string(plot.confirmed_tracks()) + ", " +
      (plot.world_frame() ? "world frame" : "vehicle frame") + "; arrows: where each will be in " +
      MetresText(options.arrow_seconds) + " s";
  cv::putText(image,
              title,
              {options.margin_px, 24},
              cv::FONT_HERSHEY_SIMPLEX,
              0.5,
              kTruckColour,
              1,
              cv::LINE_AA);
  return image;
}

}  // namespace woc
