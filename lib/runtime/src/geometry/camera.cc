#include "woc/runtime/geometry/camera.h"

#include <Eigen/LU>
#include <cmath>
#include <fstream>
#include <limits>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <tuple>
#include <vector>

#include "woc/internal/json_object_reader.h"
#include "woc/runtime/base/error.h"
#include "woc/runtime/base/file_reading.h"
#include "woc/runtime/base/json_input.h"

namespace woc {
namespace {

constexpr double kPi = 3.14159265358979323846;

std::string Join(const std::string& record, const std::string& key) {
  return record.empty() ? key : record + "." + key;
}

Eigen::Vector3d ParseVector3(const nlohmann::json& value,
                             const std::string& source,
                             const std::string& record) {
  if (!value.is_array() || value.size() != 3) {
    throw InputError(ExpectedFound("[x, y, z]", DescribeJson(value)), {source, 0, record});
  }
  Eigen::Vector3d result;
  for (int i = 0; i < 3; ++i) {
    if (!value[i].is_number()) {
      throw InputError(ExpectedFound("[x, y, z] of numbers", DescribeJson(value)), {source, 0, record});
    }
    result[i] = value[i].get<double>();
  }
  return result;
}

nlohmann::json IntrinsicsToJson(const CameraIntrinsics& camera) {
  nlohmann::json json = {{"fx", camera.fx},
                         {"fy", camera.fy},
                         {"cx", camera.cx},
                         {"cy", camera.cy},
                         {"width", camera.width},
                         {"height", camera.height}};
  const Distortion& d = camera.distortion;
  json["distortion"] = {d.k1, d.k2, d.p1, d.p2, d.k3};
  return json;
}

// The int member `name`, refused outside int's range (get<int>() would wrap 4294967297 to 1).
int IntMember(const internal::ObjectReader& reader, const std::string& name) {
  return static_cast<int>(
      reader.Integer(name, std::numeric_limits<int>::min(), std::numeric_limits<int>::max()));
}

CameraIntrinsics IntrinsicsFromJson(const internal::ObjectReader& reader) {
  CameraIntrinsics camera;
  camera.fx = reader.Number("fx");
  camera.fy = reader.Number("fy");
  camera.cx = reader.Number("cx");
  camera.cy = reader.Number("cy");
  camera.width = IntMember(reader, "width");
  camera.height = IntMember(reader, "height");
  if (reader.Has("distortion")) {
    const nlohmann::json& values = reader.Required("distortion");
    const std::string key = reader.Child("distortion");
    if (!values.is_array() || values.size() != 5) {
      reader.Fail(key, ExpectedFound("[k1, k2, p1, p2, k3]", DescribeJson(values)));
    }
    double k[5];
    for (int i = 0; i < 5; ++i) {
      if (!values[i].is_number()) {
        reader.Fail(key, ExpectedFound("five numbers", DescribeJson(values)));
      }
      k[i] = values[i].get<double>();
    }
    camera.distortion = {k[0], k[1], k[2], k[3], k[4]};
  }
  camera.Check(reader.source(), reader.key());
  return camera;
}

}  // namespace

void CameraIntrinsics::Check(const std::string& source, const std::string& record) const {
  const auto fail = [&](const std::string& key, const std::string& expected, double found) {
    throw InputError(ExpectedFound(expected, NumberText(found)), {source, 0, Join(record, key)});
  };
  // Sizes first, in 64 bits: the focal and centre limits below are relative to them.
  const std::pair<const char*, int> size[] = {{"width", width}, {"height", height}};
  for (const auto& [key, value] : size) {
    if (value <= 0 || value > kMaxImageSide) {
      fail(key, "an image size of 1 to " + std::to_string(kMaxImageSide) + " pixels", value);
    }
  }
  const int64_t pixels = int64_t{width} * height;
  if (pixels > kMaxImagePixels) {
    throw InputError(ExpectedFound("at most " + std::to_string(kMaxImagePixels) + " pixels",
                                   std::to_string(width) + " x " + std::to_string(height) + " = " +
                                       std::to_string(pixels)),
                     {source, 0, Join(record, "width")});
  }
  // A focal length outside these bounds is a field of view below 1 degree or above 170 degrees:
  // no RGB-D sensor has one, and rays from it overflow floats downstream.
  const std::tuple<const char*, double, int> focal[] = {{"fx", fx, width}, {"fy", fy, height}};
  for (const auto& [key, value, side] : focal) {
    const double low = kMinFocalPerSide * side, high = kMaxFocalPerSide * side;
    if (!(value >= low && value <= high)) {
      fail(key,
           "a focal length of " + NumberText(low) + " to " + NumberText(high) +
               " pixels (a field of view of 1 to 170 degrees)",
           value);
    }
  }
  const std::tuple<const char*, double, int> centre[] = {{"cx", cx, width}, {"cy", cy, height}};
  for (const auto& [key, value, side] : centre) {
    // The principal point lies near the image centre; one image size beyond an edge is generous.
    if (!(value >= -side && value <= 2.0 * side)) {
      fail(key, "a principal point within " + NumberText(-side) + " to " + NumberText(2.0 * side),
           value);
    }
  }
  const double coefficients[] = {
      distortion.k1, distortion.k2, distortion.p1, distortion.p2, distortion.k3};
  for (const double value : coefficients) {
    if (!std::isfinite(value)) fail("distortion", "finite distortion coefficients", value);
  }
}

cv::Matx33d CameraIntrinsics::CameraMatrix() const {
  return cv::Matx33d(fx, 0, cx, 0, fy, cy, 0, 0, 1);
}

cv::Mat CameraIntrinsics::DistortionCoefficients() const {
  return (cv::Mat_<double>(1, 5) << distortion.k1,
          distortion.k2,
          distortion.p1,
          distortion.p2,
          distortion.k3);
}

std::optional<Eigen::Vector2d> CameraIntrinsics::Project(const Eigen::Vector3d& point) const {
  if (!(point.z() > 0)) return std::nullopt;
  double x = point.x() / point.z();
  double y = point.y() / point.z();
  if (!distortion.IsZero()) {
    // The same model as cv::projectPoints, written out to avoid its per-call overhead.
    const Distortion& d = distortion;
    const double r2 = x * x + y * y;
    const double radial = 1 + r2 * (d.k1 + r2 * (d.k2 + r2 * d.k3));
    const double xd = x * radial + 2 * d.p1 * x * y + d.p2 * (r2 + 2 * x * x);
    const double yd = y * radial + d.p1 * (r2 + 2 * y * y) + 2 * d.p2 * x * y;
    x = xd;
    y = yd;
  }
  return Eigen::Vector2d(fx * x + cx, fy * y + cy);
}

Eigen::Vector3d CameraIntrinsics::BackProject(double u, double v, double depth_m) const {
  return Eigen::Vector3d((u - cx) / fx * depth_m, (v - cy) / fy * depth_m, depth_m);
}

cv::Mat CameraIntrinsics::UndistortedRays() const {
  // The limits of Check() keep height * width within an int and the memory bounded.
  Check("camera intrinsics", "");
  cv::Mat pixels(height * width, 1, CV_32FC2);
  for (int v = 0; v < height; ++v) {
    for (int u = 0; u < width; ++u) {
      pixels.at<cv::Vec2f>(v * width + u) = cv::Vec2f(static_cast<float>(u), static_cast<float>(v));
    }
  }
  cv::Mat rays;
  if (distortion.IsZero()) {
    rays.create(height * width, 1, CV_32FC2);
    for (int i = 0; i < height * width; ++i) {
      const cv::Vec2f p = pixels.at<cv::Vec2f>(i);
      rays.at<cv::Vec2f>(i) =
          cv::Vec2f(static_cast<float>((p[0] - cx) / fx), static_cast<float>((p[1] - cy) / fy));
    }
  } else {
    cv::undistortPoints(pixels, rays, cv::Mat(CameraMatrix()), DistortionCoefficients());
  }
  return rays.reshape(2, height);
}

RigidTransform RigidTransform::operator*(const RigidTransform& other) const {
  RigidTransform result;
  result.rotation = rotation * other.rotation;
  result.translation = rotation * other.translation + translation;
  return result;
}

RigidTransform RigidTransform::Inverse() const {
  RigidTransform result;
  result.rotation = rotation.transpose();
  result.translation = -(result.rotation * translation);
  return result;
}

void RigidTransform::Check(const std::string& source, const std::string& record) const {
  if (!rotation.allFinite() || !translation.allFinite()) {
    throw InputError(ExpectedFound("finite numbers", "NaN or infinity"), {source, 0, record});
  }
  const double orthogonality =
      (rotation * rotation.transpose() - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  const double determinant = rotation.determinant();
  if (orthogonality > 1e-6 || std::abs(determinant - 1) > 1e-6) {
    std::ostringstream found;
    found << "max |R R^T - I| = " << orthogonality << ", det = " << determinant;
    throw InputError(ExpectedFound("an orthonormal rotation with determinant +1", found.str()),
                     {source, 0, Join(record, "rotation")});
  }
}

nlohmann::json RigidTransform::ToJson() const {
  nlohmann::json rows = nlohmann::json::array();
  for (int r = 0; r < 3; ++r) rows.push_back({rotation(r, 0), rotation(r, 1), rotation(r, 2)});
  return {{"rotation", rows},
          {"translation_m", {translation.x(), translation.y(), translation.z()}}};
}

RigidTransform RigidTransform::FromJson(const nlohmann::json& json,
                                        const std::string& source,
                                        const std::string& record) {
  const internal::ObjectReader reader(json, {source, 0, record});
  RigidTransform transform;
  const nlohmann::json& rows = reader.Required("rotation");
  const std::string rotation_key = reader.Child("rotation");
  if (!rows.is_array() || rows.size() != 3) {
    throw InputError(ExpectedFound("3 rows of 3 numbers", DescribeJson(rows)), {source, 0, rotation_key});
  }
  for (int r = 0; r < 3; ++r) {
    transform.rotation.row(r) = ParseVector3(rows[r], source, rotation_key).transpose();
  }
  transform.translation = ParseVector3(reader.Required("translation_m"), source,
                                       reader.Child("translation_m"));
  transform.Check(source, record);
  return transform;
}

void Calibration::Check(const std::string& source) const {
  if (!has_vehicle_frame) {
    throw InputError(ExpectedFound("a vehicle frame (the camera's pose above the floor, which a "
                                   "teach-in of the floor finds)",
                                   "intrinsics only"),
                     {source, 0, "vehicle_from_camera"});
  }
  CheckIntrinsics(source);
}

void Calibration::CheckIntrinsics(const std::string& source) const {
  depth.Check(source, "depth");
  rgb.Check(source, "rgb");
  rgb_from_depth.Check(source, "rgb_from_depth");
  vehicle_from_camera.Check(source, "vehicle_from_camera");
  if (!std::isfinite(depth_scale_per_m) || depth_scale_per_m <= 0) {
    throw InputError(ExpectedFound("depth units per metre > 0", std::to_string(depth_scale_per_m)),
                     {source, 0, "depth_scale_per_m"});
  }
  if (ground_plane && !has_vehicle_frame) {
    throw InputError(ExpectedFound("a vehicle_from_camera with the ground plane it defines",
                                   "a ground plane without one"),
                     {source, 0, "vehicle_from_camera"});
  }
  if (ground_plane) {
    const GroundPlane& plane = *ground_plane;
    if (!plane.normal.allFinite() || std::abs(plane.normal.norm() - 1) > 1e-6 ||
        !std::isfinite(plane.offset_m)) {
      throw InputError(ExpectedFound("a unit normal and a finite offset", "other values"),
                       {source, 0, "ground_plane"});
    }
    const GroundPlane expected = PlaneFromVehicleFrame(vehicle_from_camera);
    const double angle_deg =
        std::acos(std::clamp(plane.normal.dot(expected.normal), -1.0, 1.0)) * 180 / kPi;
    const double offset_error_m = std::abs(plane.offset_m - expected.offset_m);
    if (angle_deg > 0.5 || offset_error_m > 0.01) {
      std::ostringstream found;
      found << angle_deg << " degrees and " << offset_error_m << " m apart";
      throw InputError(
          ExpectedFound("the ground plane to be z = 0 of vehicle_from_camera", found.str()),
          {source, 0, "ground_plane"});
    }
  }
}

nlohmann::json Calibration::ToJson() const {
  nlohmann::json json = {{"depth", IntrinsicsToJson(depth)},
                         {"rgb", IntrinsicsToJson(rgb)},
                         {"rgb_from_depth", rgb_from_depth.ToJson()},
                         {"depth_scale_per_m", depth_scale_per_m}};
  if (has_vehicle_frame) json["vehicle_from_camera"] = vehicle_from_camera.ToJson();
  if (ground_plane) {
    const GroundPlane& plane = *ground_plane;
    json["ground_plane"] = {{"normal", {plane.normal.x(), plane.normal.y(), plane.normal.z()}},
                            {"offset_m", plane.offset_m},
                            {"inlier_share", plane.inlier_share},
                            {"frames", plane.frames}};
  }
  return json;
}

Calibration Calibration::FromJson(const nlohmann::json& json, const std::string& source) {
  const internal::ObjectReader reader(json, {source});
  Calibration calibration;
  calibration.depth = IntrinsicsFromJson(reader.Object("depth"));
  calibration.rgb = IntrinsicsFromJson(reader.Object("rgb"));
  calibration.rgb_from_depth =
      RigidTransform::FromJson(reader.Required("rgb_from_depth"), source, "rgb_from_depth");
  calibration.depth_scale_per_m = reader.Number("depth_scale_per_m");
  // Intrinsics only is what a user knows before the teach-in, which writes the vehicle frame.
  calibration.has_vehicle_frame = reader.Has("vehicle_from_camera");
  if (calibration.has_vehicle_frame) {
    calibration.vehicle_from_camera = RigidTransform::FromJson(
        reader.Required("vehicle_from_camera"), source, "vehicle_from_camera");
  }
  if (reader.Has("ground_plane") && !reader.Required("ground_plane").is_null()) {
    const internal::ObjectReader ground = reader.Object("ground_plane");
    GroundPlane plane;
    plane.normal = ParseVector3(ground.Required("normal"), source, ground.Child("normal"));
    plane.offset_m = ground.Number("offset_m");
    if (ground.Has("inlier_share")) plane.inlier_share = ground.Number("inlier_share");
    if (ground.Has("frames")) plane.frames = IntMember(ground, "frames");
    calibration.ground_plane = plane;
  }
  calibration.CheckIntrinsics(source);
  return calibration;
}

Calibration ParseCalibration(std::string_view json_text, const std::string& source) {
  return Calibration::FromJson(ParseJson(json_text, {source}), source);
}

Calibration LoadCalibration(const std::filesystem::path& path) {
  return ParseCalibration(ReadFile(path, kMaxSettingsFileBytes), path.string());
}

RigidTransform VehicleFromCameraForPlane(const GroundPlane& plane) {
  const Eigen::Vector3d up = plane.normal;
  if (!up.allFinite() || std::abs(up.norm() - 1) > 1e-6) {
    throw InputError(
        ExpectedFound("a unit plane normal", "a normal of length " + std::to_string(up.norm())),
        {"", 0, "ground_plane.normal"});
  }
  const Eigen::Vector3d optical_axis(0, 0, 1);
  Eigen::Vector3d forward = optical_axis - optical_axis.dot(up) * up;
  if (forward.norm() < std::sin(kPi / 180)) {
    throw InputError(ExpectedFound("a camera that does not look straight along the floor normal",
                                   "an optical axis within 1 degree of the normal"),
                     {"", 0, "ground_plane"});
  }
  forward.normalize();
  const Eigen::Vector3d left = up.cross(forward);
  RigidTransform vehicle_from_camera;
  vehicle_from_camera.rotation.row(0) = forward.transpose();
  vehicle_from_camera.rotation.row(1) = left.transpose();
  vehicle_from_camera.rotation.row(2) = up.transpose();
  // The camera centre sits offset_m above its foot on the floor, which is the origin.
  vehicle_from_camera.translation = Eigen::Vector3d(0, 0, plane.offset_m);
  return vehicle_from_camera;
}

GroundPlane PlaneFromVehicleFrame(const RigidTransform& vehicle_from_camera) {
  // z_vehicle = r2 . p + t_z, so the floor z = 0 is the plane with normal r2 and offset t_z.
  GroundPlane plane;
  plane.normal = vehicle_from_camera.rotation.row(2).transpose();
  plane.offset_m = vehicle_from_camera.translation.z();
  return plane;
}

}  // namespace woc
