#include "woc/toolkit/detection/recording.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <charconv>
#include <cmath>
#include <iomanip>
#include <limits>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/file_reading.h"
#include "woc/runtime/base/json_input.h"
#include "woc/runtime/base/names.h"
#include "woc/runtime/perception/floor_tracking.h"
#include "woc/toolkit/support/atomic_file.h"
#include "woc/toolkit/support/image_check.h"

namespace woc {
namespace {

namespace fs = std::filesystem;

// A pose is a truck's in a warehouse: a translation beyond 10 km is a broken file, not a place
// (1e308 would overflow the tracker's distances).
constexpr double kMaxPoseTranslationM = 1e4;

using ListEntry = RecordingListEntry;
using AssociationEntry = RecordingAssociation;

std::vector<std::string> SplitFields(const std::string& line) {
  std::vector<std::string> fields;
  std::istringstream in(line);
  std::string field;
  while (in >> field) fields.push_back(field);
  return fields;
}

// A finite number that is the whole of `text`; `what` says what was expected.
double ParseNumber(const std::string& text,
                   const char* what,
                   const std::string& file,
                   int64_t line) {
  double value = 0;
  const auto [end, error] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (error != std::errc() || end != text.data() + text.size() || !std::isfinite(value)) {
    throw InputError(ExpectedFound(what, "'" + text + "'"), {file, line});
  }
  return value;
}

double ParseTimestamp(const std::string& text, const std::string& file, int64_t line) {
  return ParseNumber(text, "a timestamp in seconds", file, line);
}

// Calls parse(fields, line) for each non-comment line of a list file's text.
template <class Parse>
void ParseListText(std::string_view content, Parse&& parse) {
  std::istringstream in{std::string(content)};
  std::string text;
  int64_t line = 0;
  while (std::getline(in, text)) {
    ++line;
    if (!text.empty() && text.back() == '\r') text.pop_back();
    const auto first = text.find_first_not_of(" \t");
    if (first == std::string::npos || text[first] == '#') continue;
    parse(SplitFields(text), line);
  }
}

// A list, labels or trajectory file, refused from its size before it is read.
std::string ReadInputFile(const fs::path& path, const char* what) {
  try {
    return ReadFile(path, kMaxRecordingTextBytes);
  } catch (const IoError& error) {
    throw IoError(std::string(what) + ": " + error.reason(), {path.string()});
  }
}

void CheckIncreasing(
    double previous, double current, bool have_previous, const std::string& file, int64_t line) {
  if (have_previous && !(current > previous)) {
    std::ostringstream found;
    found << std::setprecision(17) << current << " after " << previous;
    throw InputError(ExpectedFound("timestamps in increasing order", found.str()), {file, line});
  }
}

void CheckImageExists(const fs::path& folder,
                      const std::string& relative,
                      const std::string& list,
                      int64_t line) {
  if (!fs::is_regular_file(folder / relative)) {
    throw InputError(ExpectedFound("an image file", "no file " + (folder / relative).string()),
                     {list, line, relative});
  }
}

std::string DescribeImage(const cv::Mat& image) {
  const int bits = 8 * static_cast<int>(image.elemSize1());
  return std::to_string(bits) + "-bit with " + std::to_string(image.channels()) + " channel(s), " +
         std::to_string(image.cols) + "x" + std::to_string(image.rows);
}

// A frame's image, decoded only after its header is within the pixel limit and of the
// calibration's size: a small file can announce gigabytes of pixels. The decoded image must be
// what `usable` accepts (`expected` says what that is) and, again, of the calibration's size.
cv::Mat ReadFrameImage(const fs::path& path,
                       const CameraIntrinsics& camera,
                       const std::string& camera_name,
                       int64_t max_pixels,
                       const ErrorContext& context,
                       const char* expected,
                       bool (*usable)(const cv::Mat&)) {
  std::string bytes;
  try {
    bytes = ReadFile(path, kMaxImageFileBytes);
  } catch (const IoError& error) {
    throw IoError(error.reason(), context);
  }
  const ImageProbe probe = ProbeImageWithin(bytes, max_pixels);
  if (probe.failure && probe.failure->reason == FailureReason::kTooLargePixels) {
    throw InputError(probe.failure->detail, context);
  }
  if (probe.failure) {
    throw InputError(ExpectedFound("an image file", probe.failure->detail), context);
  }
  if (probe.header.width != camera.width || probe.header.height != camera.height) {
    throw InputError(
        ExpectedFound(std::to_string(camera.width) + "x" + std::to_string(camera.height) +
                          " (calibration.json " + camera_name + " size)",
                      "a " + std::to_string(probe.header.width) + "x" +
                          std::to_string(probe.header.height) + " " +
                          std::string(ToString(probe.header.format)) + " image"),
        context);
  }
  DecodedImage decoded = DecodeImageWithin(bytes, max_pixels, cv::IMREAD_UNCHANGED);
  if (!decoded.ok()) {
    throw InputError(ExpectedFound("an image file", decoded.failure->detail), context);
  }
  const cv::Mat& image = decoded.image;
  if (!usable(image)) throw InputError(ExpectedFound(expected, DescribeImage(image)), context);
  if (image.cols != camera.width || image.rows != camera.height) {
    throw InputError(
        ExpectedFound(std::to_string(camera.width) + "x" + std::to_string(camera.height) +
                          " (calibration.json " + camera_name + " size)",
                      DescribeImage(image)),
        context);
  }
  return std::move(decoded.image);
}

cv::Rect2d ParseRect(const nlohmann::json& value,
                     const std::string& file,
                     const std::string& record) {
  if (!value.is_array() || value.size() != 4 ||
      !std::all_of(value.begin(), value.end(), [](const auto& v) { return v.is_number(); })) {
    throw InputError(ExpectedFound("[x, y, width, height] in pixels", DescribeJson(value)),
                     {file, 0, record});
  }
  const cv::Rect2d rect(value[0].get<double>(),
                        value[1].get<double>(),
                        value[2].get<double>(),
                        value[3].get<double>());
  if (!(rect.width > 0) || !(rect.height > 0)) {
    throw InputError(ExpectedFound("a box of positive width and height", DescribeJson(value)),
                     {file, 0, record});
  }
  return rect;
}

Eigen::Vector3d ParsePoint(const nlohmann::json& value,
                           const std::string& file,
                           const std::string& record) {
  if (!value.is_array() || value.size() != 3 ||
      !std::all_of(value.begin(), value.end(), [](const auto& v) { return v.is_number(); })) {
    throw InputError(ExpectedFound("[x, y, z] in metres", DescribeJson(value)), {file, 0, record});
  }
  return {value[0].get<double>(), value[1].get<double>(), value[2].get<double>()};
}

// The object id of a label, when it has one.
std::optional<int64_t> ParseObjectId(const nlohmann::json& object,
                                     const std::string& file,
                                     const std::string& record) {
  if (!object.contains("object")) return std::nullopt;
  const nlohmann::json& value = object["object"];
  if (!value.is_number_integer() || (!value.is_number_unsigned() && value.get<int64_t>() < 0)) {
    throw InputError(ExpectedFound("an object id (an integer >= 0)", DescribeJson(value)),
                     {file, 0, record + ".object"});
  }
  if (value.is_number_unsigned() &&
      value.get<uint64_t>() > static_cast<uint64_t>(std::numeric_limits<int64_t>::max())) {
    throw InputError(ExpectedFound("an object id that fits 64 bits", DescribeJson(value)),
                     {file, 0, record + ".object"});
  }
  return value.get<int64_t>();
}

std::string FormatTimestamp(double seconds) {
  std::ostringstream text;
  text << std::fixed << std::setprecision(6) << seconds;
  return text.str();
}

}  // namespace

void RecordingOptions::Check() const {
  if (!(max_time_difference_s >= 0) || !std::isfinite(max_time_difference_s)) {
    throw InputError(ExpectedFound("a time >= 0 s", std::to_string(max_time_difference_s)),
                     {"", 0, "max_time_difference_s"});
  }
  if (max_frame_pixels < 1) {
    throw InputError(ExpectedFound("a pixel limit of at least 1", std::to_string(max_frame_pixels)),
                     {"", 0, "--max-pixels"});
  }
}

std::vector<RecordingListEntry> ParseTimestampList(std::string_view text,
                                                   const std::string& source) {
  std::vector<ListEntry> entries;
  const std::string& file = source;
  ParseListText(text, [&](const std::vector<std::string>& fields, int64_t line) {
    if (fields.size() != 2) {
      throw InputError(
          ExpectedFound("\"timestamp path\"", std::to_string(fields.size()) + " fields"),
          {file, line});
    }
    ListEntry entry{ParseTimestamp(fields[0], file, line), fields[1], line};
    CheckIncreasing(entries.empty() ? 0 : entries.back().timestamp_s,
                    entry.timestamp_s,
                    !entries.empty(),
                    file,
                    line);
    entries.push_back(std::move(entry));
  });
  return entries;
}

std::vector<RecordingAssociation> ParseAssociations(std::string_view text,
                                                    const std::string& source) {
  std::vector<AssociationEntry> entries;
  const std::string& file = source;
  ParseListText(text, [&](const std::vector<std::string>& fields, int64_t line) {
    if (fields.size() != 4) {
      throw InputError(ExpectedFound("\"rgb_timestamp rgb_path depth_timestamp depth_path\"",
                                     std::to_string(fields.size()) + " fields"),
                       {file, line});
    }
    AssociationEntry entry{{ParseTimestamp(fields[0], file, line), fields[1], line},
                           {ParseTimestamp(fields[2], file, line), fields[3], line}};
    CheckIncreasing(entries.empty() ? 0 : entries.back().rgb.timestamp_s,
                    entry.rgb.timestamp_s,
                    !entries.empty(),
                    file,
                    line);
    entries.push_back(std::move(entry));
  });
  return entries;
}

std::vector<RecordingPose> ParseTrajectory(std::string_view text, const std::string& source) {
  std::vector<RecordingPose> poses;
  const std::string& file = source;
  ParseListText(text, [&](const std::vector<std::string>& fields, int64_t line) {
    if (fields.size() != 8) {
      throw InputError(ExpectedFound("\"timestamp tx ty tz qx qy qz qw\"",
                                     std::to_string(fields.size()) + " fields"),
                       {file, line});
    }
    RecordingPose pose;
    pose.line = line;
    pose.timestamp_s = ParseTimestamp(fields[0], file, line);
    double values[7];
    for (int k = 0; k < 7; ++k) {
      values[k] = ParseNumber(fields[static_cast<size_t>(k) + 1],
                              k < 3 ? "a translation in metres" : "a quaternion component",
                              file,
                              line);
    }
    for (int k = 0; k < 3; ++k) {
      if (!(std::abs(values[k]) <= kMaxPoseTranslationM)) {
        throw InputError(ExpectedFound(std::string("t") + "xyz"[k] + " within +-" +
                                           NumberText(kMaxPoseTranslationM) + " m",
                                       NumberText(values[k])),
                         {file, line});
      }
    }
    const Eigen::Quaterniond q(values[6], values[3], values[4], values[5]);
    if (!(std::abs(q.norm() - 1) <= 0.01)) {
      throw InputError(
          ExpectedFound("a unit quaternion qx qy qz qw", "one of norm " + NumberText(q.norm())),
          {file, line});
    }
    pose.world_from_camera.rotation = q.normalized().toRotationMatrix();
    pose.world_from_camera.translation = Eigen::Vector3d(values[0], values[1], values[2]);
    CheckIncreasing(
        poses.empty() ? 0 : poses.back().timestamp_s, pose.timestamp_s, !poses.empty(), file, line);
    poses.push_back(pose);
  });
  return poses;
}

std::vector<std::vector<LabelledObject>> ParseLabels(std::string_view json_text,
                                                     const std::string& source,
                                                     const std::vector<RecordingFrame>& frames) {
  const std::string& file = source;
  nlohmann::json json = ParseJson(json_text, {file});
  if (!json.is_object() || !json.contains("frames") || !json["frames"].is_array()) {
    throw InputError(ExpectedFound("{\"frames\": [...]}", json.type_name()), {file});
  }
  std::map<std::string, size_t> index_of;
  for (size_t i = 0; i < frames.size(); ++i) index_of[frames[i].rgb_path] = i;
  std::vector<std::vector<LabelledObject>> labels(frames.size());
  const nlohmann::json& list = json["frames"];
  for (size_t f = 0; f < list.size(); ++f) {
    const std::string record = "frames[" + std::to_string(f) + "]";
    const nlohmann::json& entry = list[f];
    if (!entry.is_object() || !entry.contains("rgb") || !entry["rgb"].is_string()) {
      throw InputError(ExpectedFound("{\"rgb\": path, \"objects\": [...]}", DescribeJson(entry)),
                       {file, 0, record});
    }
    const std::string rgb = entry["rgb"].get<std::string>();
    const auto it = index_of.find(rgb);
    if (it == index_of.end()) {
      throw InputError(ExpectedFound("an RGB path of a paired frame", "'" + rgb + "'"),
                       {file, 0, record + ".rgb"});
    }
    const nlohmann::json objects = entry.value("objects", nlohmann::json::array());
    if (!objects.is_array()) {
      throw InputError(ExpectedFound("a list of objects", objects.type_name()),
                       {file, 0, record + ".objects"});
    }
    for (size_t o = 0; o < objects.size(); ++o) {
      const std::string object_record = record + ".objects[" + std::to_string(o) + "]";
      const nlohmann::json& object = objects[o];
      if (!object.is_object() || !object.contains("class") || !object["class"].is_string() ||
          object["class"].get<std::string>().empty()) {
        throw InputError(ExpectedFound("an object with a \"class\"", DescribeJson(object)),
                         {file, 0, object_record});
      }
      LabelledObject label;
      label.class_name = object["class"].get<std::string>();
      // Class names become folders of validation crops (woc detect): the name rule applies.
      RequireSafeName(label.class_name, "a class name", {file, 0, object_record + ".class"});
      if (object.contains("box_rgb")) {
        label.box_rgb = ParseRect(object["box_rgb"], file, object_record + ".box_rgb");
      }
      if (object.contains("box_vehicle_m")) {
        const nlohmann::json& box = object["box_vehicle_m"];
        const std::string box_record = object_record + ".box_vehicle_m";
        if (!box.is_object() || !box.contains("min") || !box.contains("max")) {
          throw InputError(
              ExpectedFound("{\"min\": [x, y, z], \"max\": [x, y, z]}", DescribeJson(box)),
              {file, 0, box_record});
        }
        Box3d box3d{ParsePoint(box["min"], file, box_record + ".min"),
                    ParsePoint(box["max"], file, box_record + ".max")};
        if (!(box3d.min.array() < box3d.max.array()).all()) {
          throw InputError(ExpectedFound("min below max on every axis", DescribeJson(box)),
                           {file, 0, box_record});
        }
        label.box_vehicle = box3d;
      }
      if (!label.box_rgb && !label.box_vehicle) {
        throw InputError(ExpectedFound("\"box_rgb\" or \"box_vehicle_m\"", DescribeJson(object)),
                         {file, 0, object_record});
      }
      label.object = ParseObjectId(object, file, object_record);
      std::vector<LabelledObject>& frame_labels = labels[it->second];
      if (label.object &&
          std::any_of(frame_labels.begin(), frame_labels.end(), [&](const LabelledObject& l) {
            return l.object == label.object;
          })) {
        throw InputError(ExpectedFound("each object id once per frame",
                                       "object " + std::to_string(*label.object) + " again"),
                         {file, 0, object_record + ".object"});
      }
      frame_labels.push_back(std::move(label));
    }
  }
  return labels;
}

Recording Recording::Open(const fs::path& folder, const RecordingOptions& options) {
  options.Check();
  if (!fs::is_directory(folder)) {
    throw IoError("not a recording folder (no such directory)", {folder.string()});
  }
  Recording recording;
  recording.folder_ = folder;
  recording.max_frame_pixels_ = options.max_frame_pixels;
  recording.calibration_ = LoadCalibration(folder / "calibration.json");

  const fs::path associations = folder / "associations.txt";
  if (fs::exists(associations)) {
    const std::string list = associations.string();
    for (const AssociationEntry& entry :
         ParseAssociations(ReadInputFile(associations, "list file"), list)) {
      recording.frames_.push_back({entry.rgb.timestamp_s,
                                   entry.depth.timestamp_s,
                                   entry.rgb.path,
                                   entry.depth.path,
                                   list,
                                   entry.rgb.line,
                                   list,
                                   entry.depth.line});
    }
  } else {
    const fs::path rgb_list = folder / "rgb.txt";
    const fs::path depth_list = folder / "depth.txt";
    const std::vector<ListEntry> rgb =
        ParseTimestampList(ReadInputFile(rgb_list, "list file"), rgb_list.string());
    const std::vector<ListEntry> depth =
        ParseTimestampList(ReadInputFile(depth_list, "list file"), depth_list.string());
    for (const ListEntry& colour : rgb) {
      // Depth timestamps are increasing: the nearest one is beside the insertion point.
      const auto after = std::lower_bound(
          depth.begin(), depth.end(), colour.timestamp_s, [](const ListEntry& entry, double t) {
            return entry.timestamp_s < t;
          });
      const ListEntry* best = nullptr;
      if (after != depth.end()) best = &*after;
      if (after != depth.begin()) {
        const ListEntry* before = &*(after - 1);
        if (best == nullptr ||
            colour.timestamp_s - before->timestamp_s < best->timestamp_s - colour.timestamp_s) {
          best = before;
        }
      }
      if (best == nullptr ||
          std::abs(best->timestamp_s - colour.timestamp_s) > options.max_time_difference_s) {
        ++recording.unpaired_rgb_frames_;
        continue;
      }
      recording.frames_.push_back({colour.timestamp_s,
                                   best->timestamp_s,
                                   colour.path,
                                   best->path,
                                   rgb_list.string(),
                                   colour.line,
                                   depth_list.string(),
                                   best->line});
    }
  }
  for (const RecordingFrame& frame : recording.frames_) {
    CheckImageExists(folder, frame.rgb_path, frame.rgb_list, frame.rgb_line);
    CheckImageExists(folder, frame.depth_path, frame.depth_list, frame.depth_line);
  }
  recording.labels_.assign(recording.frames_.size(), {});
  const fs::path labels = folder / "labels.json";
  if (fs::exists(labels)) {
    recording.labels_ =
        ParseLabels(ReadInputFile(labels, "labels file"), labels.string(), recording.frames_);
    recording.has_labels_ = true;
    for (const std::vector<LabelledObject>& frame_labels : recording.labels_) {
      recording.labelled_objects_ += frame_labels.size();
      for (const LabelledObject& label : frame_labels) {
        if (!label.object) ++recording.labels_without_object_id_;
      }
    }
  }
  const fs::path trajectory = folder / "groundtruth.txt";
  if (fs::exists(trajectory)) {
    recording.MatchPoses(
        ParseTrajectory(ReadInputFile(trajectory, "trajectory file"), trajectory.string()),
        trajectory.string(),
        options.max_time_difference_s);
  }
  return recording;
}

void Recording::MatchPoses(const std::vector<RecordingPose>& poses,
                           const std::string& file,
                           double max_time_difference_s) {
  if (poses.empty()) {
    pose_note_ = file + ": no poses";
    return;
  }
  if (frames_.empty()) return;
  std::vector<RigidTransform> world_from_camera;
  for (size_t i = 0; i < frames_.size(); ++i) {
    const double t = frames_[i].rgb_timestamp_s;
    const auto after =
        std::lower_bound(poses.begin(), poses.end(), t, [](const RecordingPose& p, double time) {
          return p.timestamp_s < time;
        });
    const RecordingPose* best = after != poses.end() ? &*after : nullptr;
    if (after != poses.begin() &&
        (best == nullptr || t - (after - 1)->timestamp_s < best->timestamp_s - t)) {
      best = &*(after - 1);
    }
    if (std::abs(best->timestamp_s - t) > max_time_difference_s) {
      std::ostringstream note;
      note << std::setprecision(17) << file << ": no pose within "
           << NumberText(max_time_difference_s) << " s of frame " << i << " ("
           << frames_[i].rgb_path << ", t = " << t << " s; nearest: line " << best->line
           << ", t = " << best->timestamp_s << " s; " << poses.size() << " poses for "
           << frames_.size() << " frames)";
      pose_note_ = note.str();
      return;
    }
    world_from_camera.push_back(best->world_from_camera);
  }
  world_from_camera_ = std::move(world_from_camera);
  if (!calibration_.has_vehicle_frame) return;  // Before the teach-in: no truck to place.
  const RigidTransform camera_from_vehicle = calibration_.vehicle_from_camera.Inverse();
  const GroundPlane floor =
      calibration_.ground_plane.value_or(PlaneFromVehicleFrame(calibration_.vehicle_from_camera));
  const RigidTransform floor_world_from_world =
      FloorWorldFromWorld(PlaneToWorld(floor, world_from_camera_.front()));
  for (const RigidTransform& pose : world_from_camera_) {
    world_from_vehicle_.push_back(floor_world_from_world * pose * camera_from_vehicle);
  }
}

const RigidTransform* Recording::world_from_vehicle(size_t i) const {
  WOC_CHECK(i < frames_.size(), "frame index out of range");
  return world_from_vehicle_.empty() ? nullptr : &world_from_vehicle_[i];
}

const RigidTransform* Recording::world_from_camera(size_t i) const {
  WOC_CHECK(i < frames_.size(), "frame index out of range");
  return world_from_camera_.empty() ? nullptr : &world_from_camera_[i];
}

const std::vector<LabelledObject>& Recording::labels(size_t i) const {
  WOC_CHECK(i < labels_.size(), "label index out of range");
  return labels_[i];
}

cv::Mat Recording::ReadRgb(size_t i) const {
  WOC_CHECK(i < frames_.size(), "frame index out of range");
  const RecordingFrame& frame = frames_[i];
  cv::Mat image = ReadFrameImage(
      folder_ / frame.rgb_path,
      calibration_.rgb,
      "rgb",
      max_frame_pixels_,
      {frame.rgb_list, frame.rgb_line, frame.rgb_path},
      "an 8-bit colour image",
      [](const cv::Mat& m) {
        return m.depth() == CV_8U && (m.channels() == 3 || m.channels() == 4 || m.channels() == 1);
      });
  if (image.channels() == 4) cv::cvtColor(image, image, cv::COLOR_BGRA2BGR);
  if (image.channels() == 1) cv::cvtColor(image, image, cv::COLOR_GRAY2BGR);
  return image;
}

cv::Mat Recording::ReadDepth(size_t i) const {
  WOC_CHECK(i < frames_.size(), "frame index out of range");
  const RecordingFrame& frame = frames_[i];
  return ReadFrameImage(folder_ / frame.depth_path,
                        calibration_.depth,
                        "depth",
                        max_frame_pixels_,
                        {frame.depth_list, frame.depth_line, frame.depth_path},
                        "a 16-bit single-channel depth image",
                        [](const cv::Mat& m) { return m.type() == CV_16UC1; });
}

void SaveCalibration(const Calibration& calibration, const fs::path& path) {
  calibration.Check(path.string());
  WriteFileAtomically(path, calibration.ToJson().dump(2) + "\n");
}

void WriteRecordingLists(const fs::path& folder, const std::vector<RecordingFrame>& frames) {
  std::string rgb = "# timestamp filename\n";
  std::string depth = "# timestamp filename\n";
  std::string associations = "# rgb_timestamp rgb_filename depth_timestamp depth_filename\n";
  for (const RecordingFrame& frame : frames) {
    const std::string rgb_time = FormatTimestamp(frame.rgb_timestamp_s);
    const std::string depth_time = FormatTimestamp(frame.depth_timestamp_s);
    rgb += rgb_time + " " + frame.rgb_path + "\n";
    depth += depth_time + " " + frame.depth_path + "\n";
    associations +=
        rgb_time + " " + frame.rgb_path + " " + depth_time + " " + frame.depth_path + "\n";
  }
  WriteFileAtomically(folder / "rgb.txt", rgb);
  WriteFileAtomically(folder / "depth.txt", depth);
  WriteFileAtomically(folder / "associations.txt", associations);
}

void WriteTrajectory(const fs::path& path, const std::vector<RecordingPose>& poses) {
  std::ostringstream text;
  text << "# world_from_camera of the depth camera (TUM RGB-D layout)\n"
          "# timestamp tx ty tz qx qy qz qw\n";
  for (const RecordingPose& pose : poses) {
    const Eigen::Quaterniond q(pose.world_from_camera.rotation);
    const Eigen::Vector3d& t = pose.world_from_camera.translation;
    text << FormatTimestamp(pose.timestamp_s) << std::fixed << std::setprecision(6) << ' ' << t.x()
         << ' ' << t.y() << ' ' << t.z() << std::setprecision(9) << ' ' << q.x() << ' ' << q.y()
         << ' ' << q.z() << ' ' << q.w() << '\n';
  }
  WriteFileAtomically(path, text.str());
}

nlohmann::json LabelsToJson(const std::vector<RecordingFrame>& frames,
                            const std::vector<std::vector<LabelledObject>>& labels) {
  WOC_CHECK(frames.size() == labels.size(), "one label list per frame");
  nlohmann::json list = nlohmann::json::array();
  for (size_t i = 0; i < frames.size(); ++i) {
    nlohmann::json objects = nlohmann::json::array();
    for (const LabelledObject& label : labels[i]) {
      nlohmann::json object = {{"class", label.class_name}};
      if (label.box_rgb) {
        const cv::Rect2d& r = *label.box_rgb;
        object["box_rgb"] = {r.x, r.y, r.width, r.height};
      }
      if (label.box_vehicle) {
        const Box3d& b = *label.box_vehicle;
        object["box_vehicle_m"] = {{"min", {b.min.x(), b.min.y(), b.min.z()}},
                                   {"max", {b.max.x(), b.max.y(), b.max.z()}}};
      }
      if (label.object) object["object"] = *label.object;
      objects.push_back(std::move(object));
    }
    list.push_back({{"rgb", frames[i].rgb_path}, {"objects", std::move(objects)}});
  }
  return {{"frames", std::move(list)}};
}

}  // namespace woc
