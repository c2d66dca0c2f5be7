#include "woc/toolkit/detection/synthetic_warehouse.h"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <optional>
#include <random>
#include <sstream>

#include "woc/internal/stopwatch.h"
#include "woc/runtime/base/error.h"
#include "woc/runtime/base/json_input.h"
#include "woc/runtime/geometry/roi.h"
#include "woc/synthetic/synthetic_scene.h"
#include "woc/toolkit/detection/recording.h"
#include "woc/toolkit/support/atomic_file.h"
#include "woc/toolkit/support/output_folder.h"

namespace woc {
namespace {

namespace fs = std::filesystem;

constexpr double kPi = 3.14159265358979323846;

void WritePng(const fs::path& path, const cv::Mat& image) {
  std::vector<uchar> buffer;
  if (!cv::imencode(".png", image, buffer)) throw IoError("cannot encode PNG", {path.string()});
  WriteFileAtomically(
      path, std::string_view(reinterpret_cast<const char*>(buffer.data()), buffer.size()));
}

class SceneBuilder {
 public:
  SceneBuilder(SyntheticScene& scene, std::mt19937_64& random) : scene_(scene), random_(random) {}

  double Uniform(double low, double high) {
    return std::uniform_real_distribution<double>(low, high)(random_);
  }
  cv::Vec3b Colour(int low, int high) {
    std::uniform_int_distribution<int> channel(low, high);
    return cv::Vec3b(static_cast<uint8_t>(channel(random_)),
                     static_cast<uint8_t>(channel(random_)),
                     static_cast<uint8_t>(channel(random_)));
  }

  // A box of object `object` at local offset (along, across) from the object's centre.
  void Part(int object,
            const Eigen::Vector2d& center,
            double yaw,
            double along,
            double across,
            const Eigen::Vector3d& size,
            double base_z,
            const cv::Vec3b& colour) {
    SceneBox box;
    const double c = std::cos(yaw), s = std::sin(yaw);
    box.center_xy_m = center + Eigen::Vector2d(c * along - s * across, s * along + c * across);
    box.yaw_rad = yaw;
    box.size_m = size;
    box.base_z_m = base_z;
    box.colour_bgr = colour;
    box.object = object;
    scene_.boxes.push_back(box);
  }

  int NewObject(const std::string& class_name) {
    scene_.objects.push_back({class_name});
    return static_cast<int>(scene_.objects.size()) - 1;
  }

  void Pallet(const Eigen::Vector2d& center, double yaw) {
    const int id = NewObject("pallet");
    const double length = Uniform(1.0, 1.25), width = Uniform(0.75, 0.85);
    Part(id, center, yaw, 0, 0, {length, width, 0.14}, 0, cv::Vec3b(60, 110, 150));  // Wood.
    const double goods_height = Uniform(0.15, 0.75);
    Part(id,
         center,
         yaw,
         0,
         0,
         {length * Uniform(0.8, 1.0), width * Uniform(0.85, 1.0), goods_height},
         0.14,
         Colour(50, 230));
  }

  void Human(const Eigen::Vector2d& center, double yaw) {
    const int id = NewObject("human");
    const double height = Uniform(1.5, 1.95), width = Uniform(0.4, 0.6);
    const cv::Vec3b trousers = Colour(30, 120), shirt = Colour(40, 240);
    Part(id, center, yaw, 0, 0, {0.25, width * 0.7, height * 0.47}, 0, trousers);
    Part(id, center, yaw, 0, 0, {0.28, width, height * 0.38}, height * 0.47, shirt);
    Part(
        id, center, yaw, 0, 0, {0.2, 0.18, height * 0.15}, height * 0.85, cv::Vec3b(120, 150, 200));
  }

  void Forklift(const Eigen::Vector2d& center, double yaw) {
    const int id = NewObject("forklift");
    const cv::Vec3b paint = std::uniform_int_distribution<int>(0, 1)(random_) == 0
                                ? cv::Vec3b(20, 200, 240)   // Yellow.
                                : cv::Vec3b(30, 110, 230);  // Orange.
    const double length = Uniform(1.5, 2.0), width = Uniform(0.95, 1.2);
    Part(id, center, yaw, 0, 0, {length, width, Uniform(1.1, 1.4)}, 0.05, paint);
    Part(id,
         center,
         yaw,
         -length / 2 + 0.35,
         0,
         {0.6, width * 0.9, 0.08},
         2.0,
         cv::Vec3b(40, 40, 40));  // Overhead guard.
    const double mast_height = Uniform(2.0, 2.5);
    Part(id,
         center,
         yaw,
         length / 2 + 0.1,
         0,
         {0.15, width * 0.8, mast_height},
         0.05,
         cv::Vec3b(50, 50, 50));
    for (const double side : {-0.25, 0.25}) {
      Part(id,
           center,
           yaw,
           length / 2 + 0.6,
           side * width,
           {0.9, 0.1, 0.05},
           0.08,
           cv::Vec3b(35, 35, 35));
    }
  }

  // Racks along both sides of the aisle and a wall at its end: scenery, not labelled.
  void Aisle() {
    const double half_width = Uniform(3.0, 3.6);
    for (const double side : {-1.0, 1.0}) {
      for (double x = 0.5; x < 14; x += 2.8) {
        SceneBox rack;
        rack.center_xy_m = Eigen::Vector2d(x + 1.35, side * (half_width + 0.5));
        rack.size_m = Eigen::Vector3d(2.7, 1.0, Uniform(2.5, 4.0));
        rack.colour_bgr = Colour(60, 200);
        scene_.boxes.push_back(rack);
      }
    }
    SceneBox wall;
    wall.center_xy_m = Eigen::Vector2d(16, 0);
    wall.size_m = Eigen::Vector3d(0.3, 20, 6);
    wall.colour_bgr = cv::Vec3b(170, 170, 165);
    scene_.boxes.push_back(wall);
  }

 private:
  SyntheticScene& scene_;
  std::mt19937_64& random_;
};

// Nearest floor-plane distance of a box's footprint to the vehicle origin.
double FootprintDistance(const Box3d& box) {
  const double dx = std::max({box.min.x(), 0.0, -box.max.x()});
  const double dy = std::max({box.min.y(), 0.0, -box.max.y()});
  return std::hypot(dx, dy);
}

double FootprintGap(const Box3d& a, const Box3d& b) {
  const double gap_x = std::max(b.min.x() - a.max.x(), a.min.x() - b.max.x());
  const double gap_y = std::max(b.min.y() - a.max.y(), a.min.y() - b.max.y());
  return std::max(gap_x, gap_y);
}

SyntheticScene MakeFrameScene(const SynthOptions& options,
                              const Calibration& calibration,
                              bool empty,
                              std::mt19937_64& random) {
  SyntheticScene scene;
  scene.floor_bgr = cv::Vec3b(95, 105, 110);
  SceneBuilder builder(scene, random);
  builder.Aisle();
  if (empty) return scene;
  const int wanted = std::uniform_int_distribution<int>(1, options.max_objects)(random);
  const double half_fov = std::atan((calibration.depth.width / 2.0) / calibration.depth.fx);
  std::vector<Box3d> placed;
  for (int attempt = 0; attempt < 200 && static_cast<int>(placed.size()) < wanted; ++attempt) {
    SyntheticScene candidate;
    SceneBuilder candidate_builder(candidate, random);
    const double distance = builder.Uniform(options.min_distance_m, options.max_distance_m);
    const double angle = builder.Uniform(-half_fov + 0.1, half_fov - 0.1);
    const Eigen::Vector2d center(distance * std::cos(angle), distance * std::sin(angle));
    const double yaw = builder.Uniform(-kPi, kPi);
    const int kind = std::uniform_int_distribution<int>(0, 2)(random);
    if (kind == 0) candidate_builder.Pallet(center, yaw);
    if (kind == 1) candidate_builder.Human(center, yaw);
    if (kind == 2) candidate_builder.Forklift(center, yaw);
    const Box3d bounds = candidate.ObjectBounds(0);
    if (FootprintDistance(bounds) < options.min_distance_m - 0.3) continue;
    bool apart = true;
    for (const Box3d& other : placed) apart = apart && FootprintGap(bounds, other) >= 0.7;
    // Keep clear of the racks too, so objects are not joined to them.
    if (!apart || std::max(-bounds.min.y(), bounds.max.y()) > 2.6) continue;
    const int id = static_cast<int>(scene.objects.size());
    scene.objects.push_back(candidate.objects[0]);
    for (SceneBox box : candidate.boxes) {
      box.object = id;
      scene.boxes.push_back(box);
    }
    placed.push_back(bounds);
  }
  return scene;
}

// An object of a drive: its parts around its own origin, and where it is when.
struct MovingObject {
  std::string class_name;
  std::vector<SceneBox> parts;                         // Centred at the origin, heading +x.
  Eigen::Vector2d start = Eigen::Vector2d::Zero();     // World position until move_from_s.
  Eigen::Vector2d velocity = Eigen::Vector2d::Zero();  // While moving, m/s.
  double move_from_s = 0;                              // Drive time it starts moving...
  double move_until_s = 0;                             // ...and stops.
  double heading_rad = 0;

  Eigen::Vector2d PositionAt(double t) const {
    return start + velocity * (std::clamp(t, move_from_s, move_until_s) - move_from_s);
  }

  // Appends the parts at drive time t as object `index` of `scene`, shifted by -offset_x (the
  // truck's position, for the vehicle frame; 0 for the world frame).
  void AddTo(SyntheticScene& scene, int index, double t, double offset_x) const {
    const Eigen::Vector2d position = PositionAt(t);
    const double c = std::cos(heading_rad), s = std::sin(heading_rad);
    for (SceneBox box : parts) {
      const Eigen::Vector2d local = box.center_xy_m;
      box.center_xy_m =
          position + Eigen::Vector2d(c * local.x() - s * local.y(), s * local.x() + c * local.y());
      box.center_xy_m.x() -= offset_x;
      box.yaw_rad += heading_rad;
      box.object = index;
      scene.boxes.push_back(box);
    }
    if (static_cast<int>(scene.objects.size()) <= index) scene.objects.resize(index + 1);
    scene.objects[static_cast<size_t>(index)].class_name = class_name;
  }

  Box3d WorldBoundsAt(double t) const {
    SyntheticScene scene;
    AddTo(scene, 0, t, 0);
    return scene.ObjectBounds(0);
  }
};

// The parts of one object of `kind` (0 pallet, 1 human, 2 forklift) at the origin.
MovingObject MakeObjectParts(int kind, std::mt19937_64& random) {
  SyntheticScene scene;
  SceneBuilder builder(scene, random);
  if (kind == 0) builder.Pallet(Eigen::Vector2d::Zero(), 0);
  if (kind == 1) builder.Human(Eigen::Vector2d::Zero(), 0);
  if (kind == 2) builder.Forklift(Eigen::Vector2d::Zero(), 0);
  MovingObject object;
  object.class_name = scene.objects.at(0).class_name;
  object.parts = scene.boxes;
  return object;
}

// One drive of `woc synth --motion` (see synthetic_warehouse.h).
class MotionWorld {
 public:
  MotionWorld(const SynthOptions& options, uint64_t seed) : random_(seed) {
    speed_mps_ = Uniform(options.min_speed_mps, options.max_speed_mps);
    const int driving = options.frames - options.empty_frames;
    for (int k = 0; k < driving; ++k) times_.push_back(k / options.frame_rate_hz);
    drive_s_ = times_.empty() ? 0 : times_.back();
    MakeAisle();
    if (times_.empty()) return;
    if (options.max_objects >= 2) PlaceCrossingPair();
    for (int k = 0; static_cast<int>(objects_.size()) < options.max_objects && k < 3 * 20; ++k) {
      PlaceOne(k % 3);
    }
  }

  double speed_mps() const { return speed_mps_; }
  const std::vector<MovingObject>& objects() const { return objects_; }
  double TruckX(double t) const { return speed_mps_ * t; }

  // The scene in the vehicle frame at drive time t; objects only when `with_objects`.
  SyntheticScene SceneAt(double t, bool with_objects) const {
    SyntheticScene scene;
    scene.floor_bgr = cv::Vec3b(95, 105, 110);
    const double truck_x = TruckX(t);
    for (SceneBox box : scenery_) {
      box.center_xy_m.x() -= truck_x;
      // Beyond the sensor's range or behind it a box only costs ray-casting time.
      if (box.center_xy_m.x() < -4 || box.center_xy_m.x() > 14) continue;
      scene.boxes.push_back(box);
    }
    if (!with_objects) return scene;
    for (size_t o = 0; o < objects_.size(); ++o) {
      objects_[o].AddTo(scene, static_cast<int>(o), t, truck_x);
    }
    return scene;
  }

 private:
  double Uniform(double low, double high) {
    return std::uniform_real_distribution<double>(low, high)(random_);
  }
  double Side() { return std::uniform_int_distribution<int>(0, 1)(random_) == 0 ? -1.0 : 1.0; }

  void MakeAisle() {
    SyntheticScene scene;
    SceneBuilder builder(scene, random_);
    const double half_width = Uniform(3.0, 3.6);
    const double end_x = TruckX(drive_s_) + 16;
    for (const double side : {-1.0, 1.0}) {
      for (double x = -6; x < end_x; x += 2.8) {
        SceneBox rack;
        rack.center_xy_m = Eigen::Vector2d(x + 1.35, side * (half_width + 0.5));
        rack.size_m = Eigen::Vector3d(2.7, 1.0, Uniform(2.5, 4.0));
        rack.colour_bgr = builder.Colour(60, 200);
        scenery_.push_back(rack);
      }
    }
    SceneBox wall;
    wall.center_xy_m = Eigen::Vector2d(end_x + 2, 0);
    wall.size_m = Eigen::Vector3d(0.3, 20, 6);
    wall.colour_bgr = cv::Vec3b(170, 170, 165);
    scenery_.push_back(wall);
  }

  // Whether `candidate` keeps clear of the racks, the truck and the objects placed so far at
  // every frame of the drive.
  bool Fits(const MovingObject& candidate) const {
    for (const double t : times_) {
      const Box3d bounds = candidate.WorldBoundsAt(t);
      if (std::max(-bounds.min.y(), bounds.max.y()) > 2.6) return false;
      const double truck_x = TruckX(t);
      Box3d truck;
      truck.min = Eigen::Vector3d(truck_x - 2.5, -0.9, 0);
      truck.max = Eigen::Vector3d(truck_x + 1.2, 0.9, 2);
      if (FootprintGap(bounds, truck) < 0) return false;
      for (const MovingObject& other : objects_) {
        if (FootprintGap(bounds, other.WorldBoundsAt(t)) < 0.5) return false;
      }
    }
    return true;
  }

  // Two people crossing the path the same way, the farther one faster, so that it overtakes
  // the nearer one in the image and is hidden behind it for a while. Of up to 50 random pairs
  // that fit, the first whose farther person is hidden (by bearing) for 0.2-0.6 s in one run,
  // and seen in range before and after, is taken; else the last that fit.
  void PlaceCrossingPair() {
    std::optional<std::pair<MovingObject, MovingObject>> fallback;
    for (int attempt = 0; attempt < 50; ++attempt) {
      const double meet_s = Uniform(0.35, 0.65) * drive_s_;
      // Near enough for both to be labelled (5 m), far enough for the nearer one to leave the
      // path before the truck reaches it.
      const double near_ahead = Uniform(3.0, 3.4), far_ahead = near_ahead + Uniform(0.9, 1.2);
      const double direction = Side(), near_speed = Uniform(1.0, 1.3);
      const double far_speed = far_ahead * (near_speed / near_ahead + Uniform(0.05, 0.12));
      MovingObject near = Crossing(TruckX(meet_s) + near_ahead, meet_s, direction, near_speed);
      MovingObject far = Crossing(TruckX(meet_s) + far_ahead, meet_s, direction, far_speed);
      if (!Fits(near)) continue;
      objects_.push_back(near);
      const bool fits = Fits(far);
      objects_.pop_back();
      if (!fits) continue;
      const bool hidden_a_while = HidesOnceAWhile(near, far);
      fallback.emplace(std::move(near), std::move(far));
      if (hidden_a_while) break;
    }
    if (!fallback) return;
    objects_.push_back(std::move(fallback->first));
    objects_.push_back(std::move(fallback->second));
  }

  // The angles (left of the truck's heading positive) that an object's footprint covers.
  std::pair<double, double> BearingsAt(const MovingObject& object, double t) const {
    const Box3d bounds = object.WorldBoundsAt(t);
    double low = kPi, high = -kPi;
    for (int corner = 0; corner < 4; ++corner) {
      const Eigen::Vector3d p = bounds.Corner(corner);
      const double bearing = std::atan2(p.y(), p.x() - TruckX(t));
      low = std::min(low, bearing);
      high = std::max(high, bearing);
    }
    return {low, high};
  }

  // Whether `near` hides `far` (by bearing) in one run of frames lasting 0.2-0.6 s, with
  // `far` in view and within 5 m in a frame before and after.
  bool HidesOnceAWhile(const MovingObject& near, const MovingObject& far) const {
    const double half_fov = 0.5;  // Radians: a little inside the camera's 31 degrees.
    int runs = 0, hidden = 0, seen_before = 0, seen_after = 0;
    bool was_hidden = false;
    for (const double t : times_) {
      const auto [near_low, near_high] = BearingsAt(near, t);
      const auto [far_low, far_high] = BearingsAt(far, t);
      const bool covered = near_low <= far_low && far_high <= near_high;
      const Eigen::Vector2d offset = far.PositionAt(t) - Eigen::Vector2d(TruckX(t), 0);
      const bool in_view = !covered && offset.x() > 1.8 && offset.norm() < 5 &&
                           far_low > -half_fov && far_high < half_fov;
      if (covered) ++hidden;
      if (covered && !was_hidden) ++runs;
      if (in_view) ++(runs == 0 ? seen_before : seen_after);
      was_hidden = covered;
    }
    const double hidden_s = hidden * (times_.size() > 1 ? times_[1] - times_[0] : 0);
    return runs == 1 && hidden_s >= 0.2 - 1e-9 && hidden_s <= 0.6 + 1e-9 && seen_before > 0 &&
           seen_after > 0;
  }

  // A person crossing the path at x, from side -direction to side +direction at `speed`, at
  // y = 0 at drive time meet_s, standing by the racks before and after.
  MovingObject Crossing(double x, double meet_s, double direction, double speed) {
    MovingObject person = MakeObjectParts(1, random_);
    const double half_span = 2.1;
    person.start = Eigen::Vector2d(x, -direction * half_span);
    person.velocity = Eigen::Vector2d(0, direction * speed);
    person.move_from_s = meet_s - half_span / speed;
    person.move_until_s = meet_s + half_span / speed;
    person.heading_rad = direction * kPi / 2;
    return person;
  }

  void PlaceOne(int kind) {
    const double ahead_x = TruckX(drive_s_);
    MovingObject object = MakeObjectParts(kind == 1 ? 2 : (kind == 2 ? 1 : 0), random_);
    if (kind == 0) {  // A pallet beside the path.
      object.start = Eigen::Vector2d(Uniform(3, ahead_x + 5), Side() * Uniform(1.3, 2.0));
      object.heading_rad = Uniform(-kPi, kPi);
    } else if (kind == 1) {  // A forklift driving along the aisle.
      const double direction = Side();
      object.start = Eigen::Vector2d(Uniform(3, ahead_x + 7), Side() * Uniform(1.5, 1.9));
      object.velocity = Eigen::Vector2d(direction * Uniform(1.0, 2.0), 0);
      object.move_until_s = drive_s_;
      object.heading_rad = direction > 0 ? 0 : kPi;
    } else {  // A person walking from the racks to the edge of the path, then waiting.
      const double side = Side();
      object.start = Eigen::Vector2d(Uniform(3, ahead_x + 5), side * 2.1);
      const Eigen::Vector2d target(object.start.x() + Uniform(-0.8, 0.8), side * Uniform(1.1, 1.4));
      const double speed = Uniform(0.8, 1.4);
      const Eigen::Vector2d way = target - object.start;
      object.velocity = way.normalized() * speed;
      object.move_from_s = Uniform(0, std::max(0.0, drive_s_ - 1));
      object.move_until_s = object.move_from_s + way.norm() / speed;
      object.heading_rad = std::atan2(way.y(), way.x());
    }
    if (Fits(object)) objects_.push_back(std::move(object));
  }

  std::mt19937_64 random_;
  double speed_mps_ = 0;
  std::vector<double> times_;  // Drive time of each frame with objects.
  double drive_s_ = 0;         // The last of them.
  std::vector<SceneBox> scenery_;
  std::vector<MovingObject> objects_;
};

// Missing returns: at depth edges and on dark surfaces, as structured-light sensors lose them.
void DropReadings(const SyntheticScene& scene,
                  const Calibration& calibration,
                  const SynthOptions& options,
                  std::mt19937_64& random,
                  RenderedFrame& frame) {
  std::uniform_real_distribution<double> unit(0, 1);
  const int jump = static_cast<int>(0.1 * calibration.depth_scale_per_m);
  const cv::Mat original = frame.depth.clone();
  for (int v = 0; v < original.rows; ++v) {
    for (int u = 0; u < original.cols; ++u) {
      const int d = original.at<uint16_t>(v, u);
      if (d == 0) continue;
      bool edge = false;
      if (u + 1 < original.cols) edge |= std::abs(original.at<uint16_t>(v, u + 1) - d) > jump;
      if (v + 1 < original.rows) edge |= std::abs(original.at<uint16_t>(v + 1, u) - d) > jump;
      const int box = frame.box.at<int32_t>(v, u);
      const cv::Vec3b colour =
          box >= 0 ? scene.boxes[static_cast<size_t>(box)].colour_bgr : scene.floor_bgr;
      const double luma = 0.114 * colour[0] + 0.587 * colour[1] + 0.299 * colour[2];
      const double edge_draw = unit(random);
      const double dark_draw = unit(random);
      if ((edge && edge_draw < options.edge_dropout) ||
          (luma < 40 && dark_draw < options.dark_dropout)) {
        frame.depth.at<uint16_t>(v, u) = 0;
        frame.object.at<int32_t>(v, u) = -1;
      }
    }
  }
}

// Per scene object the window and depth range of the depth pixels that see it, and in `seen`
// their count: a label's RGB box is what an annotator draws, the object's visible extent, not
// its 3-D box's projection (which reaches past the object by the box's depth).
std::vector<DepthWindow> VisibleWindows(const SyntheticScene& scene,
                                        const RenderedFrame& frame,
                                        const Calibration& calibration,
                                        std::vector<int>& seen) {
  std::vector<DepthWindow> windows(scene.objects.size());
  seen.assign(scene.objects.size(), 0);
  const double metres_per_unit = 1.0 / calibration.depth_scale_per_m;
  for (int v = 0; v < frame.object.rows; ++v) {
    for (int u = 0; u < frame.object.cols; ++u) {
      const int id = frame.object.at<int32_t>(v, u);
      const uint16_t raw = frame.depth.at<uint16_t>(v, u);
      if (id < 0 || raw == 0) continue;
      const double depth = raw * metres_per_unit;
      DepthWindow& window = windows[static_cast<size_t>(id)];
      if (seen[static_cast<size_t>(id)]++ == 0) {
        window = DepthWindow{cv::Rect(u, v, 1, 1), depth, depth};
        continue;
      }
      window.pixels |= cv::Rect(u, v, 1, 1);
      window.near_m = std::min(window.near_m, depth);
      window.far_m = std::max(window.far_m, depth);
    }
  }
  return windows;
}

// The labels of one rendered frame, writing their crops. With `object_ids` each label's id is
// its scene object's index + 1 (a drive's objects keep their index in every frame).
std::vector<LabelledObject> LabelFrame(OutputFolder& out,
                                       const std::string& name,
                                       const SyntheticScene& scene,
                                       const RenderedFrame& frame,
                                       const Calibration& calibration,
                                       const SynthOptions& options,
                                       bool object_ids,
                                       SynthSummary& summary) {
  std::vector<int> seen;
  const std::vector<DepthWindow> windows = VisibleWindows(scene, frame, calibration, seen);
  std::vector<LabelledObject> frame_labels;
  for (size_t o = 0; o < scene.objects.size(); ++o) {
    const Box3d bounds = scene.ObjectBounds(static_cast<int>(o));
    const Roi roi = ProjectDepthWindowToRgb(windows[o], calibration);
    if (FootprintDistance(bounds) > options.label_range_m || seen[o] < options.min_label_pixels ||
        !roi.visible) {
      ++summary.unlabelled_objects;
      continue;
    }
    LabelledObject label;
    label.class_name = scene.objects[o].class_name;
    label.box_vehicle = bounds;
    label.box_rgb = cv::Rect2d(roi.rect);
    if (object_ids) label.object = static_cast<int64_t>(o) + 1;
    ++summary.labels[label.class_name];
    if (options.crops) {
      const int margin_x = roi.rect.width / 10, margin_y = roi.rect.height / 10;
      const cv::Rect padded = cv::Rect(roi.rect.x - margin_x,
                                       roi.rect.y - margin_y,
                                       roi.rect.width + 2 * margin_x,
                                       roi.rect.height + 2 * margin_y) &
                              cv::Rect(0, 0, frame.rgb.cols, frame.rgb.rows);
      WritePng(out.Claim("crops/" + label.class_name + "/" + name + "_" +
                         std::to_string(frame_labels.size()) + ".png"),
               frame.rgb(padded));
      ++summary.crops[label.class_name];
    }
    frame_labels.push_back(std::move(label));
  }
  return frame_labels;
}

// Frames in which an object is not labelled between two frames in which it is.
size_t CountGapFrames(const std::vector<std::vector<LabelledObject>>& labels) {
  std::map<int64_t, std::vector<size_t>> frames_of;
  for (size_t i = 0; i < labels.size(); ++i) {
    for (const LabelledObject& label : labels[i]) {
      if (label.object) frames_of[*label.object].push_back(i);
    }
  }
  size_t gaps = 0;
  for (const auto& [object, frames] : frames_of) {
    gaps += frames.back() - frames.front() + 1 - frames.size();
  }
  return gaps;
}

std::string FrameName(int i) {
  std::ostringstream name;
  name << std::setw(5) << std::setfill('0') << i;
  return name.str();
}

}  // namespace

void SynthOptions::Check() const {
  RequireOption(frames >= 1 && frames <= kMaxSynthFrames,
                "frames",
                "1 to " + std::to_string(kMaxSynthFrames),
                frames);
  RequireOption(empty_frames >= 0 && empty_frames <= frames,
                "empty_frames",
                "0 to the number of frames (" + std::to_string(frames) + ")",
                empty_frames);
  RequireOption(max_objects >= 1 && max_objects <= 20, "max_objects", "1 to 20", max_objects);
  RequireOption(camera_height_m > 0.2 && camera_height_m < 5,
                "camera_height_m",
                "a height in (0.2, 5) m",
                camera_height_m);
  RequireOption(pitch_down_deg >= 0 && pitch_down_deg < 60,
                "pitch_down_deg",
                "an angle in [0, 60) degrees",
                pitch_down_deg);
  RequireOption(min_distance_m > 0.5 && min_distance_m < max_distance_m,
                "min_distance_m",
                "a distance in (0.5, " + NumberText(max_distance_m) + ") m",
                min_distance_m);
  RequireOption(sigma_per_m2 >= 0 && sigma_per_m2 < 0.1,
                "sigma_per_m2",
                "a sigma in [0, 0.1) m per squared metre of depth",
                sigma_per_m2);
  RequireOption(
      edge_dropout >= 0 && edge_dropout <= 1, "edge_dropout", "a chance in [0, 1]", edge_dropout);
  RequireOption(
      dark_dropout >= 0 && dark_dropout <= 1, "dark_dropout", "a chance in [0, 1]", dark_dropout);
  RequireOption(label_range_m > 0, "label_range_m", "a distance > 0 m", label_range_m);
  RequireOption(min_label_pixels >= 1, "min_label_pixels", "at least 1", min_label_pixels);
  RequireOption(std::isfinite(frame_rate_hz) && frame_rate_hz >= 1 && frame_rate_hz <= 1000,
                "frame_rate_hz",
                "a rate in [1, 1000] Hz",
                frame_rate_hz);
  RequireOption(min_speed_mps >= 0 && min_speed_mps <= 5,
                "min_speed_mps",
                "a speed in [0, 5] m/s",
                min_speed_mps);
  RequireOption(max_speed_mps >= min_speed_mps && max_speed_mps <= 5,
                "max_speed_mps",
                "a speed in [min_speed_mps (" + NumberText(min_speed_mps) + "), 5] m/s",
                max_speed_mps);
}

std::string SynthSummary::BriefReport() const {
  std::ostringstream out;
  out << "synth: " << frames << " frame(s); labelled";
  for (const auto& [name, count] : labels) out << ' ' << name << '=' << count;
  out << "; " << unlabelled_objects << " placed object(s) out of range or hidden; crops";
  for (const auto& [name, count] : crops) out << ' ' << name << '=' << count;
  if (motion) {
    out << "\ndrive at " << NumberText(truck_speed_mps) << " m/s; objects";
    for (const auto& [name, count] : objects) out << ' ' << name << '=' << count;
    out << "; " << gap_frames << " frame(s) in which an object seen before and after was not "
        << "labelled (hidden or out of range)";
  }
  out << "\nrecording: " << (fs::path(out_dir) / "recording").string() << "\n";
  return out.str();
}

nlohmann::json SynthSummary::ToJson() const {
  nlohmann::json json = {{"out_dir", Utf8ForJson(out_dir)},
                         {"frames", frames},
                         {"labels", labels},
                         {"crops", crops},
                         {"unlabelled_objects", unlabelled_objects},
                         {"seconds", seconds}};
  if (motion) {
    json["motion"] = {
        {"truck_speed_mps", truck_speed_mps}, {"objects", objects}, {"gap_frames", gap_frames}};
  }
  return json;
}

SynthSummary WriteSyntheticWarehouse(const fs::path& out_dir,
                                     const SynthOptions& options,
                                     ProgressReporter* progress,
                                     const CancellationToken* cancel) {
  options.Check();
  OutputFolderOptions where;
  where.command = "synth";
  where.force = options.force;
  where.expected_files = {"summary.json", "recording/calibration.json", "recording/labels.json"};
  OutputFolder out(out_dir, std::move(where));
  const internal::Stopwatch elapsed;
  const fs::path recording = out.path() / "recording";
  const Calibration calibration =
      MakeTruckCalibration(options.camera_height_m, options.pitch_down_deg);
  SynthSummary summary;
  summary.out_dir = out_dir.string();
  std::optional<MotionWorld> world;
  if (options.motion) {
    // A generator of its own: the frames' generators stay those of the static warehouse.
    world.emplace(options, options.seed * 1000003ULL + 0x5eedULL * 7919ULL);
    summary.motion = true;
    summary.truck_speed_mps = world->speed_mps();
    for (const MovingObject& object : world->objects()) ++summary.objects[object.class_name];
  }
  std::vector<RecordingFrame> frames;
  std::vector<std::vector<LabelledObject>> labels;
  std::vector<RecordingPose> poses;
  if (progress) progress->Start("synth frames", static_cast<size_t>(options.frames));
  for (int i = 0; i < options.frames; ++i) {
    if (cancel) cancel->ThrowIfCancelled("the frames written so far are kept");
    // One generator per frame, so frame i does not depend on how many draws frame i-1 made.
    std::mt19937_64 random(options.seed * 1000003ULL + static_cast<uint64_t>(i));
    const bool empty = i < options.empty_frames;
    RecordingFrame entry;
    entry.rgb_timestamp_s = 1.0 + i / options.frame_rate_hz;
    entry.depth_timestamp_s = entry.rgb_timestamp_s + 0.001;
    SyntheticScene scene;
    if (world) {
      const double drive_s = empty ? 0 : (i - options.empty_frames) / options.frame_rate_hz;
      scene = world->SceneAt(drive_s, !empty);
      RigidTransform world_from_vehicle;
      world_from_vehicle.translation.x() = world->TruckX(drive_s);
      poses.push_back(
          {entry.rgb_timestamp_s, world_from_vehicle * calibration.vehicle_from_camera, 0});
    } else {
      scene = MakeFrameScene(options, calibration, empty, random);
    }
    DepthNoiseModel noise;
    noise.sigma_per_m2 = options.sigma_per_m2;
    noise.seed = random();
    RenderedFrame frame = RenderScene(scene, calibration, noise);
    DropReadings(scene, calibration, options, random, frame);

    const std::string name = FrameName(i);
    entry.rgb_path = "rgb/" + name + ".png";
    entry.depth_path = "depth/" + name + ".png";
    WritePng(out.Claim("recording/" + entry.rgb_path), frame.rgb);
    WritePng(out.Claim("recording/" + entry.depth_path), frame.depth);
    frames.push_back(entry);
    labels.push_back(
        LabelFrame(out, name, scene, frame, calibration, options, world.has_value(), summary));
    ++summary.frames;
    if (progress) progress->Advance();
  }
  if (progress) progress->Finish();
  for (const char* list : {"rgb.txt", "depth.txt", "associations.txt"}) {
    out.Claim(std::string("recording/") + list);
  }
  WriteRecordingLists(recording, frames);
  WriteFileAtomically(out.Claim("recording/labels.json"),
                      LabelsToJson(frames, labels).dump(2) + "\n");
  if (world) {
    WriteTrajectory(out.Claim("recording/groundtruth.txt"), poses);
    summary.gap_frames = CountGapFrames(labels);
  }
  SaveCalibration(calibration, out.Claim("recording/calibration.json"));
  summary.seconds = elapsed.Seconds();
  nlohmann::json json = summary.ToJson();
  json.erase("seconds");  // Keeps summary.json identical for identical seeds.
  WriteFileAtomically(out.Claim("summary.json"), json.dump(2) + "\n");
  out.Finish();
  return summary;
}

}  // namespace woc
