#include "woc/synthetic/synthetic_scene.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

#include "woc/runtime/base/error.h"

namespace woc {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kInfinity = std::numeric_limits<double>::infinity();

struct Hit {
  double t = kInfinity;
  int box = -1;  // -1 floor, -2 nothing.
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();
};

struct PreparedBox {
  Eigen::Vector2d center;
  double cos_yaw = 1;
  double sin_yaw = 0;
  Eigen::Vector3d half;
  double base_z = 0;
};

// The nearest surface along origin + t * direction, t > 0.
Hit CastRay(const SyntheticScene& scene,
            const std::vector<PreparedBox>& boxes,
            const Eigen::Vector3d& origin,
            const Eigen::Vector3d& direction) {
  Hit hit;
  hit.box = -2;
  if (scene.floor && direction.z() < 0 && origin.z() > 0) {
    hit.t = -origin.z() / direction.z();
    hit.box = -1;
  }
  for (size_t b = 0; b < boxes.size(); ++b) {
    const PreparedBox& box = boxes[b];
    // Into the box's frame: rotate by -yaw about its centre, z measured from its middle.
    const double ox = origin.x() - box.center.x();
    const double oy = origin.y() - box.center.y();
    const Eigen::Vector3d o(box.cos_yaw * ox + box.sin_yaw * oy,
                            -box.sin_yaw * ox + box.cos_yaw * oy,
                            origin.z() - box.base_z - box.half.z());
    const Eigen::Vector3d d(box.cos_yaw * direction.x() + box.sin_yaw * direction.y(),
                            -box.sin_yaw * direction.x() + box.cos_yaw * direction.y(),
                            direction.z());
    double t_near = -kInfinity;
    double t_far = kInfinity;
    int axis_near = 0;
    double sign_near = 1;
    bool missed = false;
    for (int axis = 0; axis < 3 && !missed; ++axis) {
      if (std::abs(d[axis]) < 1e-12) {
        if (std::abs(o[axis]) > box.half[axis]) missed = true;
        continue;
      }
      double t0 = (-box.half[axis] - o[axis]) / d[axis];
      double t1 = (box.half[axis] - o[axis]) / d[axis];
      double sign = -1;  // Entering through the face on the negative side.
      if (t0 > t1) {
        std::swap(t0, t1);
        sign = 1;
      }
      if (t0 > t_near) {
        t_near = t0;
        axis_near = axis;
        sign_near = sign;
      }
      t_far = std::min(t_far, t1);
      if (t_near > t_far) missed = true;
    }
    if (missed || t_far <= 0 || t_near <= 0 || t_near >= hit.t) continue;
    hit.t = t_near;
    hit.box = static_cast<int>(b);
    Eigen::Vector3d local_normal = Eigen::Vector3d::Zero();
    local_normal[axis_near] = sign_near;
    hit.normal = Eigen::Vector3d(box.cos_yaw * local_normal.x() - box.sin_yaw * local_normal.y(),
                                 box.sin_yaw * local_normal.x() + box.cos_yaw * local_normal.y(),
                                 local_normal.z());
  }
  return hit;
}

std::vector<PreparedBox> Prepare(const SyntheticScene& scene) {
  std::vector<PreparedBox> boxes;
  for (const SceneBox& box : scene.boxes) {
    boxes.push_back({box.center_xy_m,
                     std::cos(box.yaw_rad),
                     std::sin(box.yaw_rad),
                     box.size_m / 2,
                     box.base_z_m});
  }
  return boxes;
}

}  // namespace

int SyntheticScene::AddObject(const std::string& class_name, SceneBox box) {
  objects.push_back({class_name});
  box.object = static_cast<int>(objects.size()) - 1;
  boxes.push_back(box);
  return box.object;
}

Box3d SyntheticScene::ObjectBounds(int object) const {
  Box3d bounds;
  bool first = true;
  for (const SceneBox& box : boxes) {
    if (box.object != object) continue;
    const double c = std::cos(box.yaw_rad);
    const double s = std::sin(box.yaw_rad);
    for (int i = 0; i < 4; ++i) {
      const double lx = ((i & 1) ? 0.5 : -0.5) * box.size_m.x();
      const double ly = ((i & 2) ? 0.5 : -0.5) * box.size_m.y();
      const Eigen::Vector3d low(box.center_xy_m.x() + c * lx - s * ly,
                                box.center_xy_m.y() + s * lx + c * ly,
                                box.base_z_m);
      const Eigen::Vector3d high(low.x(), low.y(), box.base_z_m + box.size_m.z());
      if (first) {
        bounds.min = low;
        bounds.max = high;
        first = false;
      }
      bounds.min = bounds.min.cwiseMin(low);
      bounds.max = bounds.max.cwiseMax(high);
    }
  }
  WOC_CHECK(!first, "object without boxes");
  return bounds;
}

RenderedFrame RenderScene(const SyntheticScene& scene,
                          const Calibration& calibration,
                          const DepthNoiseModel& noise) {
  const std::vector<PreparedBox> boxes = Prepare(scene);
  RenderedFrame frame;
  std::mt19937_64 random(noise.seed);
  std::normal_distribution<double> gaussian(0.0, 1.0);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);

  const CameraIntrinsics& depth_camera = calibration.depth;
  const RigidTransform& vehicle_from_camera = calibration.vehicle_from_camera;
  frame.depth = cv::Mat::zeros(depth_camera.height, depth_camera.width, CV_16UC1);
  frame.object = cv::Mat(depth_camera.height, depth_camera.width, CV_32SC1, cv::Scalar(-1));
  frame.box = cv::Mat(depth_camera.height, depth_camera.width, CV_32SC1, cv::Scalar(-2));
  const cv::Mat depth_rays = depth_camera.UndistortedRays();
  const double max_units = std::numeric_limits<uint16_t>::max();
  for (int v = 0; v < depth_camera.height; ++v) {
    for (int u = 0; u < depth_camera.width; ++u) {
      const cv::Vec2f ray = depth_rays.at<cv::Vec2f>(v, u);
      const Eigen::Vector3d direction =
          vehicle_from_camera.rotation * Eigen::Vector3d(ray[0], ray[1], 1);
      const Hit hit = CastRay(scene, boxes, vehicle_from_camera.translation, direction);
      frame.box.at<int32_t>(v, u) = hit.box;
      // Draw the random numbers for every pixel so the noise does not depend on the scene.
      const double n = gaussian(random);
      const double drop = uniform(random);
      if (hit.box == -2 || hit.t > noise.max_depth_m || drop < noise.dropout) continue;
      const double depth_m = hit.t + n * noise.sigma_per_m2 * hit.t * hit.t;
      const double units = std::round(depth_m * calibration.depth_scale_per_m);
      if (units <= 0 || units > max_units) continue;
      frame.depth.at<uint16_t>(v, u) = static_cast<uint16_t>(units);
      frame.object.at<int32_t>(v, u) = hit.box >= 0 ? scene.boxes[hit.box].object : -1;
    }
  }

  const CameraIntrinsics& rgb_camera = calibration.rgb;
  const RigidTransform vehicle_from_rgb =
      vehicle_from_camera * calibration.rgb_from_depth.Inverse();
  frame.rgb = cv::Mat(rgb_camera.height, rgb_camera.width, CV_8UC3, cv::Scalar(40, 40, 40));
  const cv::Mat rgb_rays = rgb_camera.UndistortedRays();
  const Eigen::Vector3d light = Eigen::Vector3d(0.3, 0.5, 0.8).normalized();
  for (int v = 0; v < rgb_camera.height; ++v) {
    for (int u = 0; u < rgb_camera.width; ++u) {
      const cv::Vec2f ray = rgb_rays.at<cv::Vec2f>(v, u);
      const Eigen::Vector3d direction =
          vehicle_from_rgb.rotation * Eigen::Vector3d(ray[0], ray[1], 1);
      const Hit hit = CastRay(scene, boxes, vehicle_from_rgb.translation, direction);
      if (hit.box == -2) continue;
      const cv::Vec3b base = hit.box >= 0 ? scene.boxes[hit.box].colour_bgr : scene.floor_bgr;
      const double shade = 0.55 + 0.45 * std::abs(hit.normal.dot(light));
      // Fade with distance a little so far surfaces look hazier, as in a hall.
      const double fade = std::clamp(1.0 - 0.03 * hit.t, 0.6, 1.0);
      cv::Vec3b& pixel = frame.rgb.at<cv::Vec3b>(v, u);
      for (int c = 0; c < 3; ++c) {
        pixel[c] = cv::saturate_cast<uint8_t>(base[c] * shade * fade);
      }
    }
  }
  return frame;
}

Calibration MakeTruckCalibration(double height_m, double pitch_down_deg) {
  Calibration calibration;
  CameraIntrinsics camera{525, 525, 319.5, 239.5, 640, 480, {}};
  calibration.depth = camera;
  calibration.rgb = camera;
  calibration.rgb_from_depth.translation = Eigen::Vector3d(-0.025, 0, 0);
  calibration.depth_scale_per_m = 1000;
  const double pitch = pitch_down_deg * kPi / 180;
  // Columns: the camera's x (right), y (down) and z (optical axis) in the vehicle frame.
  const Eigen::Vector3d right(0, -1, 0);
  const Eigen::Vector3d forward(std::cos(pitch), 0, -std::sin(pitch));
  const Eigen::Vector3d down = forward.cross(right);
  calibration.vehicle_from_camera.rotation.col(0) = right;
  calibration.vehicle_from_camera.rotation.col(1) = down;
  calibration.vehicle_from_camera.rotation.col(2) = forward;
  calibration.vehicle_from_camera.translation = Eigen::Vector3d(0, 0, height_m);
  GroundPlane plane = PlaneFromVehicleFrame(calibration.vehicle_from_camera);
  plane.inlier_share = 1;
  calibration.ground_plane = plane;
  return calibration;
}

namespace {

SceneBox MakeBox(double x, double y, double length, double width, double height, double yaw) {
  SceneBox box;
  box.center_xy_m = Eigen::Vector2d(x, y);
  box.size_m = Eigen::Vector3d(length, width, height);
  box.yaw_rad = yaw;
  return box;
}

// Floor-plane gap between two boxes' footprints (negative when they overlap).
double FootprintGap(const Box3d& a, const Box3d& b) {
  const double gap_x = std::max(b.min.x() - a.max.x(), a.min.x() - b.max.x());
  const double gap_y = std::max(b.min.y() - a.max.y(), a.min.y() - b.max.y());
  return std::max(gap_x, gap_y);
}

}  // namespace

CrowdedScene MakeCrowdedScene(uint64_t seed) {
  Calibration calibration = MakeTruckCalibration(1.2, 10);
  for (CameraIntrinsics* camera : {&calibration.depth, &calibration.rgb}) {
    camera->fx = 335;
    camera->fy = 335;
  }
  std::mt19937_64 random(seed);
  std::uniform_real_distribution<double> unit(0, 1);
  auto uniform = [&](double low, double high) { return low + (high - low) * unit(random); };
  const double half_fov = std::atan(320.0 / 335.0);
  // Rejection sampling; a layout that gets stuck starts over.
  for (int restart = 0; restart < 1000; ++restart) {
    CrowdedScene crowded;
    crowded.calibration = calibration;
    SyntheticScene& scene = crowded.scene;
    scene.AddObject("human", MakeBox(2.2, 0.55, 0.3, 0.5, 1.75, 0));
    scene.AddObject("human", MakeBox(2.2, -0.55, 0.3, 0.5, 1.8, 0));
    for (int attempt = 0; attempt < 300 && scene.objects.size() < 10; ++attempt) {
      const int kind = scene.objects.size() == 2 ? 2 : static_cast<int>(unit(random) * 2);
      const double x = uniform(1.6, 4.7);
      const double y = uniform(-1, 1) * (x * std::tan(half_fov));
      const double yaw = uniform(-0.3, 0.3);
      std::string name;
      std::vector<SceneBox> boxes;
      if (kind == 0) {
        name = "pallet";
        boxes.push_back(
            MakeBox(x, y, uniform(0.6, 1.0), uniform(0.8, 1.2), uniform(0.3, 0.9), yaw));
      } else if (kind == 1) {
        name = "human";
        boxes.push_back(MakeBox(x, y, 0.3, uniform(0.4, 0.55), uniform(1.5, 1.95), yaw));
      } else {
        name = "forklift";
        const double c = std::cos(yaw), s = std::sin(yaw);
        boxes.push_back(MakeBox(x, y, 1.5, 1.0, 1.3, yaw));                         // Body.
        boxes.push_back(MakeBox(x - 0.83 * c, y - 0.83 * s, 0.15, 0.9, 2.2, yaw));  // Mast.
      }
      SyntheticScene probe;
      const int probe_id = probe.AddObject(name, boxes[0]);
      for (size_t b = 1; b < boxes.size(); ++b) {
        boxes[b].object = probe_id;
        probe.boxes.push_back(boxes[b]);
      }
      const Box3d bounds = probe.ObjectBounds(probe_id);
      const double far_y = std::max(-bounds.min.y(), bounds.max.y());
      if (bounds.min.x() < 1.5 || std::hypot(bounds.max.x(), far_y) > 5.0) continue;
      bool apart = true;
      for (int o = 0; o < static_cast<int>(scene.objects.size()) && apart; ++o) {
        apart = FootprintGap(bounds, scene.ObjectBounds(o)) >= 0.6;
      }
      if (!apart) continue;
      const int id = scene.AddObject(name, boxes[0]);
      for (size_t b = 1; b < boxes.size(); ++b) {
        boxes[b].object = id;
        scene.boxes.push_back(boxes[b]);
      }
    }
    if (scene.objects.size() == 10) return crowded;
  }
  WOC_CHECK(false, "no crowded layout found");
  return {};
}

}  // namespace woc
