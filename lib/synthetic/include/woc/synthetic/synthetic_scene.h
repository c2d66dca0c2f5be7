// A ray-cast box world for generated RGB-D frames: a floor and boxes standing on it (rotated
// about the vertical), seen by a calibrated camera. Tests, benchmarks and the synthetic
// warehouse use it; everything is deterministic from the seed.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "woc/runtime/geometry/camera.h"

namespace woc {

// A box in the vehicle frame: its footprint centred at center_xy_m, turned by yaw_rad about z,
// from base_z_m up to base_z_m + size_m.z().
struct SceneBox {
  Eigen::Vector2d center_xy_m = Eigen::Vector2d::Zero();
  double yaw_rad = 0;
  Eigen::Vector3d size_m = Eigen::Vector3d(0.5, 0.5, 1.0);  // Length (x), width (y), height (z).
  double base_z_m = 0;
  cv::Vec3b colour_bgr = cv::Vec3b(128, 128, 128);
  int object = -1;  // Index of the object the box is part of; -1 for scenery.
};

// An object made of boxes (a forklift: body, mast, forks) with its class for the labels.
struct SceneObject {
  std::string class_name;
};

struct SyntheticScene {
  std::vector<SceneBox> boxes;
  std::vector<SceneObject> objects;
  cv::Vec3b floor_bgr = cv::Vec3b(90, 100, 110);
  bool floor = true;  // Render the floor plane z = 0.

  // Adds an object of one box; returns its index.
  int AddObject(const std::string& class_name, SceneBox box);
  // The vehicle-frame axis-aligned box around all parts of object i.
  Box3d ObjectBounds(int object) const;
};

struct DepthNoiseModel {
  double sigma_per_m2 = 0.0015;  // Depth noise standard deviation = sigma_per_m2 * depth^2.
  double dropout = 0.0;          // Share of readings lost at random (set to 0).
  double max_depth_m = 8.0;      // Farther surfaces give no reading.
  uint64_t seed = 1;
};

struct RenderedFrame {
  cv::Mat rgb;     // CV_8UC3 of the calibration's RGB size.
  cv::Mat depth;   // CV_16UC1 of its depth size, in depth units (calibration.depth_scale_per_m).
  cv::Mat object;  // CV_32SC1 of the depth size: the object seen per depth pixel, -1 floor or none.
  cv::Mat box;     // CV_32SC1 of the depth size: the box seen per pixel, -1 floor, -2 nothing.
};

// Ray-casts the scene: the depth image from the depth camera (vehicle_from_camera), the RGB
// image from the RGB camera (rgb_from_depth), shaded by surface orientation.
RenderedFrame RenderScene(const SyntheticScene& scene,
                          const Calibration& calibration,
                          const DepthNoiseModel& noise = {});

// A VGA RGB-D camera on a truck: both cameras 640x480 (fx = fy = 525), RGB 2.5 cm to the right
// of the depth camera, `height_m` above the floor and pitched down by `pitch_down_deg`, depth
// scale 1000 units per metre. Its vehicle_from_camera and ground plane are exact.
Calibration MakeTruckCalibration(double height_m = 1.2, double pitch_down_deg = 15);

// A crowded scene for tests and benchmarks: ten objects (two people whose footprints are 0.6 m
// apart straight ahead at 2.2 m, a forklift, and pallets and people placed at random) with
// footprints between 1.5 and 5 m from the vehicle origin and at least 0.6 m apart, seen by a
// wide-angle VGA camera (fx = fy = 335, about 87 x 71 degrees) 1.2 m up, pitched down 10
// degrees: ten such objects do not fit into a Kinect's narrower view within 5 m. Objects may
// hide each other partly or reach out of view.
struct CrowdedScene {
  SyntheticScene scene;
  Calibration calibration;
};
CrowdedScene MakeCrowdedScene(uint64_t seed);

}  // namespace woc
