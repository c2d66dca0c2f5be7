// Recordings of an RGB-D camera in the TUM RGB-D layout:
//
//   RECORDING/
//     rgb/ depth/         images; depth as 16-bit PNG, value / depth_scale_per_m = metres
//     rgb.txt depth.txt   "timestamp path" lines, '#' comments, timestamps increasing
//     associations.txt    optional: "rgb_timestamp rgb_path depth_timestamp depth_path" lines
//     calibration.json    see woc/runtime/geometry/camera.h
//     labels.json         optional: objects per frame, for evaluation
//     groundtruth.txt     optional: the camera's trajectory, for tracking in the world frame
//
// Without associations.txt each RGB frame is paired with the depth frame nearest in time, if it
// is within RecordingOptions::max_time_difference_s. A frame's time is its RGB timestamp (the
// lists keep those strictly increasing).
//
// labels.json: {"frames": [{"rgb": "rgb/0001.png", "objects": [
//     {"class": "human", "box_rgb": [x, y, width, height]},                  // RGB pixels, or
//     {"class": "pallet", "box_vehicle_m": {"min": [x, y, z], "max": [x, y, z]}, "object": 7}]}]}
// A frame is named by its RGB path as listed in rgb.txt / associations.txt. "object" is
// optional: an integer >= 0 naming the physical object, the same in every frame it is seen in
// and used once per frame; tracking metrics that follow objects over time need it on every
// label.
//
// groundtruth.txt: "timestamp tx ty tz qx qy qz qw" lines ('#' comments, timestamps
// increasing), TUM RGB-D's trajectory layout with TUM's meaning: the pose of the depth camera
// (camera frame of camera.h: x right, y down, z along the optical axis) in a world frame,
// world_from_camera, translation in metres and rotation as a unit quaternion (qw last). The
// camera's pose and not the vehicle's because that is what TUM recordings and visual odometry
// give, and because a point's world position then does not depend on calibration.json. The
// world's axes may be any: `woc detect` carries the taught floor into each frame with these
// poses and places the truck in the floor world (woc/runtime/perception/floor_tracking.h: the
// pose world turned so that the floor seen in frame 0 is its x-y plane, z up), from each
// frame's own vehicle frame. world_from_vehicle(i) is the truck's pose for a camera fixed on it:
// world_from_camera * inverse(calibration.json's vehicle_from_camera), in that floor world.
// Each frame takes the pose nearest in time to its RGB timestamp. The poses are used only when
// every frame has one within max_time_difference_s; otherwise Open keeps the recording without
// poses and pose_note() says which frame or line failed (a trajectory with gaps must not stop
// detection: the floor is then refitted per frame and tracking runs in the vehicle frame). A
// malformed line is an InputError naming the file and line.
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <map>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "woc/runtime/geometry/camera.h"
#include "woc/toolkit/support/image_check.h"

namespace woc {

// The largest rgb.txt, depth.txt, associations.txt, labels.json or groundtruth.txt Open reads
// (InputError naming the file, from its size and before reading): an hour of 100 Hz poses is
// about 30 MB, and a file much larger is not a recording's.
inline constexpr int64_t kMaxRecordingTextBytes = int64_t{256} << 20;

struct RecordingOptions {
  double max_time_difference_s = 0.02;  // Largest RGB-depth time difference when pairing.
  // Frames whose header announces more pixels are refused before decoding (`--max-pixels`).
  int64_t max_frame_pixels = kDefaultMaxPixels;

  // Throws InputError naming the option when a value is out of range.
  void Check() const;
};

// One RGB-D pair of a recording.
struct RecordingFrame {
  double rgb_timestamp_s = 0;
  double depth_timestamp_s = 0;
  std::string rgb_path;  // Relative to the recording folder, as listed.
  std::string depth_path;
  std::string rgb_list;  // The list file and line that named each image, for messages.
  int64_t rgb_line = 0;
  std::string depth_list;
  int64_t depth_line = 0;
};

// One labelled object of a frame: a 2-D box in the RGB image, a 3-D box in the vehicle frame,
// or both.
struct LabelledObject {
  std::string class_name;
  std::optional<cv::Rect2d> box_rgb;  // x, y, width, height in RGB pixels.
  std::optional<Box3d> box_vehicle;   // Vehicle frame, metres.
  std::optional<int64_t> object;      // The object's id across frames; unset when not given.
};

// One line of groundtruth.txt.
struct RecordingPose {
  double timestamp_s = 0;
  RigidTransform world_from_camera;  // Rotation from the normalised quaternion.
  int64_t line = 0;                  // 1-based line in the file.
};

class Recording {
 public:
  // Reads the lists, calibration.json and labels.json and checks that every listed image
  // exists. Throws IoError for an unreadable folder or file, InputError naming the file and
  // line (or key) for malformed lines, timestamps out of order, missing images, labels of
  // unknown frames, or an invalid calibration.
  static Recording Open(const std::filesystem::path& folder, const RecordingOptions& options = {});

  const std::filesystem::path& folder() const { return folder_; }
  std::filesystem::path calibration_path() const { return folder_ / "calibration.json"; }
  const Calibration& calibration() const { return calibration_; }
  const std::vector<RecordingFrame>& frames() const { return frames_; }
  size_t size() const { return frames_.size(); }
  // RGB frames without a depth frame close enough in time (not in frames()).
  size_t unpaired_rgb_frames() const { return unpaired_rgb_frames_; }

  bool has_labels() const { return has_labels_; }
  // Labels of frame i (empty when the frame has none or there is no labels.json).
  const std::vector<LabelledObject>& labels(size_t i) const;
  // Labels, of all frames, without an object id (0 when there are no labels).
  size_t labels_without_object_id() const { return labels_without_object_id_; }
  // There are labels and every one carries an object id.
  bool labels_have_object_ids() const {
    return has_labels_ && labels_without_object_id_ == 0 && labelled_objects_ > 0;
  }

  // groundtruth.txt gave every frame a usable pose (see the top of this file).
  bool has_poses() const { return !world_from_camera_.empty(); }
  // Frame i's truck pose for a camera fixed on the truck (world_from_vehicle in the floor world,
  // z up); nullptr when has_poses() is false or calibration.json has no vehicle frame yet.
  const RigidTransform* world_from_vehicle(size_t i) const;
  // Frame i's pose as groundtruth.txt gives it; nullptr when has_poses() is false.
  const RigidTransform* world_from_camera(size_t i) const;
  // Why groundtruth.txt's poses are not used, naming the file and the frame or line; "" when
  // they are used or there is no groundtruth.txt.
  const std::string& pose_note() const { return pose_note_; }

  // Frame i's images. Each file's header is read first: an image over the options'
  // max_frame_pixels, or whose header size is not the calibration's, is refused before any pixel
  // is decoded. Throws IoError when the file cannot be read, and InputError, naming the list
  // file, line and image, for a header over the limit or of another size, data that is not an
  // image or cannot be decoded, an RGB image that is not 8-bit colour or a depth image that is
  // not 16-bit single-channel.
  cv::Mat ReadRgb(size_t i) const;
  cv::Mat ReadDepth(size_t i) const;

 private:
  std::filesystem::path folder_;
  Calibration calibration_;
  std::vector<RecordingFrame> frames_;
  std::vector<std::vector<LabelledObject>> labels_;
  bool has_labels_ = false;
  size_t labelled_objects_ = 0;
  size_t labels_without_object_id_ = 0;
  std::vector<RigidTransform> world_from_camera_;  // Per frame, or empty without poses.
  std::vector<RigidTransform> world_from_vehicle_;
  std::string pose_note_;
  size_t unpaired_rgb_frames_ = 0;

  // Pairs frames with poses and converts them (see the top of this file).
  void MatchPoses(const std::vector<RecordingPose>& poses,
                  const std::string& file,
                  double max_time_difference_s);
  int64_t max_frame_pixels_ = kDefaultMaxPixels;
};

// One "timestamp path" line of rgb.txt or depth.txt.
struct RecordingListEntry {
  double timestamp_s = 0;
  std::string path;  // As listed, relative to the recording folder.
  int64_t line = 0;  // 1-based line in the list.
};

// One "rgb_timestamp rgb_path depth_timestamp depth_path" line of associations.txt.
struct RecordingAssociation {
  RecordingListEntry rgb;
  RecordingListEntry depth;
};

// The parsers Recording::Open uses, on a file's text; `source` names the file in errors. Each
// throws InputError naming source and line (or key) and never another exception.
// rgb.txt / depth.txt: a line that is not two fields or timestamps that do not increase.
std::vector<RecordingListEntry> ParseTimestampList(std::string_view text,
                                                   const std::string& source);
// associations.txt: a line that is not four fields or RGB timestamps that do not increase.
std::vector<RecordingAssociation> ParseAssociations(std::string_view text,
                                                    const std::string& source);
// groundtruth.txt: a line that is not eight numbers, a value that is not finite, a translation
// beyond 10 km (1e4 m) on an axis, a quaternion whose norm is not within 1 % of 1, or timestamps
// that do not increase.
std::vector<RecordingPose> ParseTrajectory(std::string_view text, const std::string& source);
// labels.json for `frames` (matched by RGB path): the labels of frame i at [i]. Throws for
// malformed JSON, a frame that is not in `frames`, an object without a class or box, an empty
// box, an "object" that is not an integer >= 0, or one object id twice in a frame.
std::vector<std::vector<LabelledObject>> ParseLabels(std::string_view json_text,
                                                     const std::string& source,
                                                     const std::vector<RecordingFrame>& frames);

// Writes calibration.json atomically (a crash leaves the old file), after Check().
void SaveCalibration(const Calibration& calibration, const std::filesystem::path& path);

// Writes a recording's lists and calibration for frames whose images the caller has written:
// rgb.txt, depth.txt and associations.txt. Used by generators (woc synth, tests).
void WriteRecordingLists(const std::filesystem::path& folder,
                         const std::vector<RecordingFrame>& frames);

// Writes groundtruth.txt (ParseTrajectory's layout, with a comment header) atomically.
void WriteTrajectory(const std::filesystem::path& path, const std::vector<RecordingPose>& poses);

// The JSON of labels.json for `labels[i]` belonging to `frames[i]`.
nlohmann::json LabelsToJson(const std::vector<RecordingFrame>& frames,
                            const std::vector<std::vector<LabelledObject>>& labels);

}  // namespace woc
