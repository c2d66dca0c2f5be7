// `woc synth`: recordings of a procedural warehouse seen from a truck-mounted RGB-D camera, with
// exact labels and per-class training crops. Everything is deterministic from the seed.
//
// Output folder:
//   recording/   a recording in the TUM layout (recording.h): rgb/, depth/, the lists,
//                calibration.json (exact, ground plane included) and labels.json
//   crops/<class>/<frame>_<k>.png   RGB crops of the labelled objects (10 % margin)
//   summary.json SynthSummary::ToJson
//
// The first `empty_frames` frames show only floor, racks and walls (for `woc calibrate`); the
// others add 1..max_objects pallets with goods, people and forklifts at random distances and
// angles. An object is labelled when it lies within label_range_m and at least
// min_label_pixels of its depth pixels are seen; labels carry the 3-D box (vehicle frame) and
// the projected 2-D box. Frame i's RGB timestamp is 1 + i / frame_rate_hz seconds, its depth
// timestamp 1 ms later.
//
// With `motion` the frames are one drive instead of unrelated scenes. The world frame has the
// floor at z = 0, z up and x along the aisle; the truck starts at the origin heading along +x,
// stands still through the empty frames (the aisle without objects, for the teach-in) and then
// drives forward at a constant speed drawn from [min_speed_mps, max_speed_mps] while
// max_objects objects (fewer when they do not fit) live in the aisle for the whole drive:
//   * two people crossing the truck's path the same way, both straight ahead (3-3.4 m and
//     0.9-1.2 m farther) at the same moment, the farther one faster, so that it overtakes the
//     nearer one in the image and is hidden behind it once for 0.2-0.6 s (as far as 50 random
//     tries find such a pair; with max_objects >= 2);
//   * then in turn a pallet standing beside the path, a forklift driving along the aisle
//     beside the path (either way, 1-2 m/s), and a person walking from the racks towards the
//     path and stopping at its edge.
// Objects never come within 0.5 m of each other, of the racks or of the truck. Labels carry
// "object", the object's id (1, 2, ...) in every frame, and recording/groundtruth.txt the
// depth camera's pose (world_from_camera = world_from_vehicle * vehicle_from_camera, the
// layout and meaning of recording.h) at each frame's RGB timestamp. The objects are placed
// along the whole drive, so a longer recording is another drive, not a longer one.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <string>

#include "woc/toolkit/support/progress.h"

namespace woc {

// A synthetic recording longer than this (about an hour at 30 Hz) is surely a typo: each frame
// takes a few MB and a fraction of a second.
inline constexpr int kMaxSynthFrames = 100000;

struct SynthOptions {
  int frames = 20;               // Frames to render (1 to kMaxSynthFrames).
  uint64_t seed = 1;             // Same seed, same recording, byte for byte.
  int empty_frames = 2;          // Leading frames without objects, for the teach-in.
  int max_objects = 6;           // Objects per frame: 1 .. max_objects.
  double camera_height_m = 1.2;  // Depth camera above the floor.
  double pitch_down_deg = 10;    // Optical axis below the horizontal.
  double min_distance_m = 1.8;   // Nearest object footprint (floor-plane distance).
  double max_distance_m = 4.8;   // Farthest object centre.
  double sigma_per_m2 = 0.0016;  // Depth noise sigma = sigma_per_m2 * depth^2 (Kinect-like).
  double edge_dropout = 0.5;     // Chance a reading at a depth edge (jump > 10 cm) is lost.
  double dark_dropout = 0.5;     // Chance a reading on a dark surface (luma < 40) is lost.
  double label_range_m = 5.0;    // Label objects whose footprint starts within this distance.
  int min_label_pixels = 150;    // ... and of which at least this many depth pixels are seen.
  bool crops = true;             // Write crops/<class>/.
  bool force = false;            // Write beside files woc did not write in the folder (kept).
  double frame_rate_hz = 30;     // Frames per second of the timestamps (and of the drive).
  bool motion = false;           // One drive with moving objects and poses (see above).
  double min_speed_mps = 1.0;    // With motion: the truck's speed is drawn from
  double max_speed_mps = 2.0;    // [min_speed_mps, max_speed_mps].

  // Throws InputError naming the option when a value is out of range.
  void Check() const;
};

struct SynthSummary {
  std::string out_dir;
  int frames = 0;
  std::map<std::string, size_t> labels;  // Labelled objects per class.
  std::map<std::string, size_t> crops;   // Crops written per class.
  size_t unlabelled_objects = 0;         // Placed but out of range or hidden.
  // With motion (in summary.json only then): the truck's speed, the objects of the drive per
  // class (each counted once), and the frames in which an object was not labelled (out of
  // range or hidden) between two frames in which it was: occlusions, mostly.
  bool motion = false;
  double truck_speed_mps = 0;
  std::map<std::string, size_t> objects;
  size_t gap_frames = 0;
  double seconds = 0;

  std::string BriefReport() const;
  nlohmann::json ToJson() const;
};

// Renders the recording and crops into `out_dir`, which follows output_folder.h (command
// "synth": a rerun replaces its own files and removes those it no longer writes; the user's
// stay). Throws InputError for bad options, UsageError before rendering when the folder may not
// be written, IoError when writing fails, CancelledError when cancelled.
SynthSummary WriteSyntheticWarehouse(const std::filesystem::path& out_dir,
                                     const SynthOptions& options,
                                     ProgressReporter* progress = nullptr,
                                     const CancellationToken* cancel = nullptr);

}  // namespace woc
