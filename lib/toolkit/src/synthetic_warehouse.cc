#include "woc/toolkit/synthetic_warehouse.h"

#include <cmath>
#include <iomanip>
#include <opencv2/imgcodecs.hpp>
#include <random>
#include <sstream>

#include "woc/internal/stopwatch.h"
#include "woc/runtime/error.h"
#include "woc/runtime/json_input.h"
#include "woc/runtime/roi.h"
#include "woc/toolkit/atomic_file.h"
#include "woc/toolkit/recording.h"
#include "woc/synthetic/synthetic_scene.h"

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
}

std::string SynthSummary::BriefReport() const {
  std::ostringstream out;
  out << "synth: " << frames << " frame(s); labelled";
  for (const auto& [name, count] : labels) out << ' ' << name << '=' << count;
  out << "; " << unlabelled_objects << " placed object(s) out of range or hidden; crops";
  for (const auto& [name, count] : crops) out << ' ' << name << '=' << count;
  out << "\nrecording: " << (fs::path(out_dir) / "recording").string() << "\n";
  return out.str();
}

nlohmann::json SynthSummary::ToJson() const {
  return {{"out_dir", Utf8ForJson(out_dir)},
          {"frames", frames},
          {"labels", labels},
          {"crops", crops},
          {"unlabelled_objects", unlabelled_objects},
          {"seconds", seconds}};
}

SynthSummary WriteSyntheticWarehouse(const fs::path& out_dir,
                                     const SynthOptions& options,
                                     ProgressReporter* progress,
                                     const CancellationToken* cancel) {
  options.Check();
  const internal::Stopwatch elapsed;
  const fs::path recording = out_dir / "recording";
  fs::create_directories(recording / "rgb");
  fs::create_directories(recording / "depth");
  const Calibration calibration =
      MakeTruckCalibration(options.camera_height_m, options.pitch_down_deg);
  SynthSummary summary;
  summary.out_dir = out_dir.string();
  std::vector<RecordingFrame> frames;
  std::vector<std::vector<LabelledObject>> labels;
  if (progress) progress->Start("synth frames", static_cast<size_t>(options.frames));
  for (int i = 0; i < options.frames; ++i) {
    if (cancel) cancel->ThrowIfCancelled("the frames written so far are kept");
    // One generator per frame, so frame i does not depend on how many draws frame i-1 made.
    std::mt19937_64 random(options.seed * 1000003ULL + static_cast<uint64_t>(i));
    const SyntheticScene scene =
        MakeFrameScene(options, calibration, i < options.empty_frames, random);
    DepthNoiseModel noise;
    noise.sigma_per_m2 = options.sigma_per_m2;
    noise.seed = random();
    RenderedFrame frame = RenderScene(scene, calibration, noise);
    DropReadings(scene, calibration, options, random, frame);

    RecordingFrame entry;
    const std::string name = FrameName(i);
    entry.rgb_timestamp_s = 1.0 + i / 30.0;
    entry.depth_timestamp_s = entry.rgb_timestamp_s + 0.001;
    entry.rgb_path = "rgb/" + name + ".png";
    entry.depth_path = "depth/" + name + ".png";
    WritePng(recording / entry.rgb_path, frame.rgb);
    WritePng(recording / entry.depth_path, frame.depth);
    frames.push_back(entry);

    std::vector<int> seen(scene.objects.size(), 0);
    for (int v = 0; v < frame.object.rows; ++v) {
      for (int u = 0; u < frame.object.cols; ++u) {
        const int id = frame.object.at<int32_t>(v, u);
        if (id >= 0) ++seen[static_cast<size_t>(id)];
      }
    }
    std::vector<LabelledObject> frame_labels;
    for (size_t o = 0; o < scene.objects.size(); ++o) {
      const Box3d bounds = scene.ObjectBounds(static_cast<int>(o));
      const Roi roi = ProjectBoxToRgb(bounds, calibration);
      if (FootprintDistance(bounds) > options.label_range_m || seen[o] < options.min_label_pixels ||
          !roi.visible) {
        ++summary.unlabelled_objects;
        continue;
      }
      LabelledObject label;
      label.class_name = scene.objects[o].class_name;
      label.box_vehicle = bounds;
      label.box_rgb = cv::Rect2d(roi.rect);
      ++summary.labels[label.class_name];
      if (options.crops) {
        const int margin_x = roi.rect.width / 10, margin_y = roi.rect.height / 10;
        const cv::Rect padded = cv::Rect(roi.rect.x - margin_x,
                                         roi.rect.y - margin_y,
                                         roi.rect.width + 2 * margin_x,
                                         roi.rect.height + 2 * margin_y) &
                                cv::Rect(0, 0, frame.rgb.cols, frame.rgb.rows);
        WritePng(out_dir / "crops" / label.class_name /
                     (name + "_" + std::to_string(frame_labels.size()) + ".png"),
                 frame.rgb(padded));
        ++summary.crops[label.class_name];
      }
      frame_labels.push_back(std::move(label));
    }
    labels.push_back(std::move(frame_labels));
    ++summary.frames;
    if (progress) progress->Advance();
  }
  if (progress) progress->Finish();
  WriteRecordingLists(recording, frames);
  WriteFileAtomically(recording / "labels.json", LabelsToJson(frames, labels).dump(2) + "\n");
  SaveCalibration(calibration, recording / "calibration.json");
  summary.seconds = elapsed.Seconds();
  nlohmann::json json = summary.ToJson();
  json.erase("seconds");  // Keeps summary.json identical for identical seeds.
  WriteFileAtomically(out_dir / "summary.json", json.dump(2) + "\n");
  return summary;
}

}  // namespace woc
