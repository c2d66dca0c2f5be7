// Camera geometry: pinhole intrinsics with OpenCV's distortion model, rigid transforms between
// named frames, and the calibration of an RGB-D camera on a vehicle (calibration.json).
//
// Frames used throughout woc:
//  * depth camera ("camera"): x right, y down, z along the optical axis, metres;
//  * RGB camera ("rgb"): the same convention for the colour camera;
//  * vehicle: z up (the floor's normal), the floor at z = 0, the origin on the floor below the
//    depth camera, x forward (the optical axis projected onto the floor), y to the left.
// A transform named a_from_b maps coordinates in frame b to frame a: p_a = a_from_b * p_b.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <string_view>

namespace woc {

// OpenCV's radial-tangential (Brown-Conrady) coefficients, in the order k1 k2 p1 p2 k3.
struct Distortion {
  double k1 = 0;
  double k2 = 0;
  double p1 = 0;
  double p2 = 0;
  double k3 = 0;

  bool IsZero() const { return k1 == 0 && k2 == 0 && p1 == 0 && p2 == 0 && k3 == 0; }
};

// Pinhole intrinsics in pixels. Pixel (u, v) = (0, 0) is the centre of the top-left pixel.
struct CameraIntrinsics {
  // Plausible limits, checked by Check() before any per-pixel memory is spent.
  static constexpr int kMaxImageSide = 16384;             // Pixels, width and height each.
  static constexpr int64_t kMaxImagePixels = 50'000'000;  // width * height (an 8K frame is 33 M).
  static constexpr double kMinFocalPerSide = 0.044;       // fx / width: 170 degree field of view.
  static constexpr double kMaxFocalPerSide = 57.3;        // fx / width: 1 degree field of view.

  double fx = 0;
  double fy = 0;
  double cx = 0;
  double cy = 0;
  int width = 0;  // Image size in pixels.
  int height = 0;
  Distortion distortion;

  // Throws InputError naming `source` and the key ("<record>.fx" ...) for a size outside 1 to
  // kMaxImageSide or above kMaxImagePixels in all, a focal length outside kMinFocalPerSide to
  // kMaxFocalPerSide times the image side (fx with the width, fy with the height), a principal
  // point more than one image size beyond the image, or a non-finite value.
  void Check(const std::string& source, const std::string& record) const;

  cv::Matx33d CameraMatrix() const;
  // {k1, k2, p1, p2, k3}, OpenCV's order.
  cv::Mat DistortionCoefficients() const;

  // The pixel a camera-frame point projects to, distortion applied; nullopt when the point is
  // not in front of the camera (z <= 0). The pixel may lie outside the image.
  std::optional<Eigen::Vector2d> Project(const Eigen::Vector3d& point_camera) const;

  // The camera-frame point at depth `depth_m` (its z) seen at an undistorted pixel. Depth
  // images are normally registered and undistorted already; for distorted ones see
  // UndistortedRays.
  Eigen::Vector3d BackProject(double u, double v, double depth_m) const;

  // Per pixel the ray (x/z, y/z) of the point seen there, distortion removed with OpenCV:
  // a height x width CV_32FC2 image. Multiply by a depth to get the point. Throws InputError
  // when the intrinsics fail Check().
  cv::Mat UndistortedRays() const;
};

// A rotation followed by a translation: p_a = rotation * p_b + translation.
struct RigidTransform {
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  static RigidTransform Identity() { return {}; }

  Eigen::Vector3d operator*(const Eigen::Vector3d& point) const {
    return rotation * point + translation;
  }
  // Composition: (a_from_b * b_from_c) maps c to a.
  RigidTransform operator*(const RigidTransform& other) const;
  RigidTransform Inverse() const;

  // Throws InputError naming `source` and `record` when the rotation is not orthonormal with
  // determinant +1 (tolerance 1e-6) or a value is not finite.
  void Check(const std::string& source, const std::string& record) const;

  // {"rotation": [[r00, r01, r02], [..], [..]], "translation_m": [x, y, z]}.
  nlohmann::json ToJson() const;
  static RigidTransform FromJson(const nlohmann::json& json,
                                 const std::string& source,
                                 const std::string& record);
};

// An axis-aligned box, e.g. an obstacle in the vehicle frame (metres).
struct Box3d {
  Eigen::Vector3d min = Eigen::Vector3d::Zero();
  Eigen::Vector3d max = Eigen::Vector3d::Zero();

  Eigen::Vector3d Size() const { return max - min; }
  Eigen::Vector3d Center() const { return (min + max) / 2; }
  // Corner i has x from max when bit 0 of i is set, y when bit 1 is, z when bit 2 is.
  Eigen::Vector3d Corner(int i) const {
    return Eigen::Vector3d(
        (i & 1) ? max.x() : min.x(), (i & 2) ? max.y() : min.y(), (i & 4) ? max.z() : min.z());
  }
};

// The floor as a plane n . p + offset = 0 in the depth camera frame; `normal` is a unit vector
// pointing up (towards the camera, so the camera's height above the floor is offset_m).
struct GroundPlane {
  Eigen::Vector3d normal = Eigen::Vector3d(0, -1, 0);
  double offset_m = 0;
  double inlier_share = 0;  // Share of teach-in points within the inlier threshold.
  int frames = 0;           // Frames the teach-in used.

  double SignedDistance(const Eigen::Vector3d& point_camera) const {
    return normal.dot(point_camera) + offset_m;
  }
};

// Everything woc needs to know about the sensor of one recording or vehicle.
struct Calibration {
  CameraIntrinsics depth;              // Intrinsics of the depth image.
  CameraIntrinsics rgb;                // Intrinsics of the RGB image.
  RigidTransform rgb_from_depth;       // Depth camera frame -> RGB camera frame.
  double depth_scale_per_m = 1000;     // Depth units per metre (TUM 5000, most sensors 1000).
  RigidTransform vehicle_from_camera;  // Depth camera frame -> vehicle frame (floor at z = 0).
  // False when calibration.json gave no vehicle_from_camera (intrinsics only, before the
  // teach-in): vehicle_from_camera is then the identity and means nothing.
  bool has_vehicle_frame = true;
  std::optional<GroundPlane> ground_plane;  // The taught-in floor, in the depth camera frame.

  // Throws InputError naming `source` and the key for invalid intrinsics or transforms, a depth
  // scale <= 0, a ground plane that disagrees with vehicle_from_camera (the plane must be
  // z = 0 of the vehicle frame within 1 cm and 0.5 degrees), or no vehicle frame
  // (has_vehicle_frame false: the message says to run `woc calibrate`).
  void Check(const std::string& source) const;
  // The same checks, except that a calibration without a vehicle frame (and so without a
  // ground plane) passes: what the teach-in starts from.
  void CheckIntrinsics(const std::string& source) const;

  // The JSON form of calibration.json:
  // {"depth": {"fx":..,"fy":..,"cx":..,"cy":..,"width":..,"height":..,
  //            "distortion": [k1, k2, p1, p2, k3]},
  //  "rgb": {...}, "rgb_from_depth": {"rotation": .., "translation_m": ..},
  //  "depth_scale_per_m": 1000, "vehicle_from_camera": {...},
  //  "ground_plane": {"normal": [..], "offset_m": .., "inlier_share": .., "frames": ..}}
  // "distortion" and "ground_plane" are optional; so is "vehicle_from_camera" (without it,
  // has_vehicle_frame is false and "ground_plane" must be absent too).
  nlohmann::json ToJson() const;
  // Parses ToJson()'s form and checks it with CheckIntrinsics; errors name `source` and the
  // key. A calibration read without a vehicle frame fails Check(), so whatever needs the
  // vehicle frame (the depth segmentation, SaveCalibration) refuses it.
  static Calibration FromJson(const nlohmann::json& json, const std::string& source);
};

// Parses and checks the text of calibration.json; InputError naming `source` and the key when
// it is malformed or invalid, never another exception.
Calibration ParseCalibration(std::string_view json_text, const std::string& source);

// Reads and checks calibration.json (ParseCalibration). Throws IoError when the file cannot be
// read, InputError naming the file and key when it is malformed or invalid.
Calibration LoadCalibration(const std::filesystem::path& path);

// The vehicle frame of a camera looking at `plane` (in the camera frame): z = the plane's
// normal, origin = the camera centre's foot on the plane, x = the optical axis projected onto the
// plane. Throws InputError when the optical axis is within 1 degree of the normal (no forward
// direction) or the normal is not a unit vector.
RigidTransform VehicleFromCameraForPlane(const GroundPlane& plane);

// The ground plane expressed in the camera frame of `vehicle_from_camera` (the vehicle's z = 0).
GroundPlane PlaneFromVehicleFrame(const RigidTransform& vehicle_from_camera);

}  // namespace woc
