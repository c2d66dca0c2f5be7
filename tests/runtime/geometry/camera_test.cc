#include "woc/runtime/geometry/camera.h"

#include <cmath>
#include <gtest/gtest.h>
#include <opencv2/calib3d.hpp>

#include "error_message.h"
#include "test_support.h"

#include "woc/runtime/base/error.h"

namespace woc {
namespace {

constexpr double kPi = 3.14159265358979323846;

CameraIntrinsics MakeIntrinsics() {
  CameraIntrinsics camera{500, 400, 320, 240, 640, 480, {}};
  return camera;
}

// Camera 1.2 m above the floor looking straight ahead along vehicle x.
Calibration LevelCalibration() {
  Calibration calibration;
  calibration.depth = MakeIntrinsics();
  calibration.rgb = MakeIntrinsics();
  calibration.rgb.fx = 525;
  calibration.rgb.fy = 525;
  calibration.rgb.cx = 319.5;
  calibration.rgb.cy = 239.5;
  calibration.rgb_from_depth.translation = Eigen::Vector3d(-0.025, 0, 0);
  // Columns: camera right = -y, camera down = -z, optical axis = +x of the vehicle.
  calibration.vehicle_from_camera.rotation << 0, 0, 1, -1, 0, 0, 0, -1, 0;
  calibration.vehicle_from_camera.translation = Eigen::Vector3d(0, 0, 1.2);
  return calibration;
}

TEST(CameraTest, ProjectsAKnownPointOntoTheHandComputedPixel) {
  const CameraIntrinsics camera = MakeIntrinsics();
  // u = 500 * 0.5 / 2 + 320 = 445, v = 400 * -0.2 / 2 + 240 = 200.
  const auto pixel = camera.Project(Eigen::Vector3d(0.5, -0.2, 2.0));
  ASSERT_TRUE(pixel.has_value());
  EXPECT_NEAR(pixel->x(), 445.0, 1e-9);
  EXPECT_NEAR(pixel->y(), 200.0, 1e-9);
  EXPECT_FALSE(camera.Project(Eigen::Vector3d(0, 0, -1)).has_value());
  EXPECT_FALSE(camera.Project(Eigen::Vector3d(1, 0, 0)).has_value());

  const Eigen::Vector3d back = camera.BackProject(445, 200, 2.0);
  EXPECT_NEAR((back - Eigen::Vector3d(0.5, -0.2, 2.0)).norm(), 0, 1e-12);
}

TEST(CameraTest, VehiclePointLandsOnTheExpectedRgbPixel) {
  const Calibration calibration = LevelCalibration();
  // Vehicle (4, 0.5, 1.2): 4 m ahead, 0.5 m left, at camera height. In the depth camera:
  // x = -0.5, y = 0, z = 4; in the RGB camera x = -0.525. u = 525 * -0.525 / 4 + 319.5 =
  // 250.59375, v = 239.5.
  const RigidTransform rgb_from_vehicle =
      calibration.rgb_from_depth * calibration.vehicle_from_camera.Inverse();
  const auto pixel = calibration.rgb.Project(rgb_from_vehicle * Eigen::Vector3d(4, 0.5, 1.2));
  ASSERT_TRUE(pixel.has_value());
  EXPECT_NEAR(pixel->x(), 250.59375, 1e-9);
  EXPECT_NEAR(pixel->y(), 239.5, 1e-9);
}

TEST(CameraTest, DistortionMatchesOpenCv) {
  CameraIntrinsics camera = MakeIntrinsics();
  camera.distortion = {-0.2, 0.05, 0.001, -0.002, 0.01};
  const std::vector<cv::Point3d> points = {{0.3, -0.2, 1.5}, {-0.8, 0.5, 2.0}, {0.0, 0.0, 3.0}};
  std::vector<cv::Point2d> expected;
  cv::projectPoints(points,
                    cv::Vec3d(0, 0, 0),
                    cv::Vec3d(0, 0, 0),
                    cv::Mat(camera.CameraMatrix()),
                    camera.DistortionCoefficients(),
                    expected);
  for (size_t i = 0; i < points.size(); ++i) {
    const auto pixel = camera.Project(Eigen::Vector3d(points[i].x, points[i].y, points[i].z));
    ASSERT_TRUE(pixel.has_value());
    EXPECT_NEAR(pixel->x(), expected[i].x, 1e-6);
    EXPECT_NEAR(pixel->y(), expected[i].y, 1e-6);
  }
  // The undistorted rays invert the projection.
  const cv::Mat rays = camera.UndistortedRays();
  const auto pixel = camera.Project(Eigen::Vector3d(0.3, -0.2, 1.5));
  const cv::Vec2f ray = rays.at<cv::Vec2f>(static_cast<int>(std::round(pixel->y())),
                                           static_cast<int>(std::round(pixel->x())));
  EXPECT_NEAR(ray[0], 0.2, 0.003);
  EXPECT_NEAR(ray[1], -0.2 / 1.5, 0.003);
}

TEST(CameraTest, TransformsComposeAndInvert) {
  RigidTransform a;
  a.rotation = Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  a.translation = Eigen::Vector3d(1, -2, 0.5);
  const Eigen::Vector3d p(0.2, 0.4, -1.0);
  EXPECT_NEAR(((a.Inverse() * a) * p - p).norm(), 0, 1e-12);
  EXPECT_NEAR((a.Inverse() * (a * p) - p).norm(), 0, 1e-12);
}

TEST(CameraTest, VehicleFrameFromAPlaneHasTheFloorAtZeroBelowTheCamera) {
  GroundPlane plane;
  const double pitch = 20 * kPi / 180;
  // A camera 1.5 m up, pitched down 20 degrees: "up" in camera coordinates.
  plane.normal = Eigen::Vector3d(0, -std::cos(pitch), -std::sin(pitch));
  plane.offset_m = 1.5;
  const RigidTransform vehicle_from_camera = VehicleFromCameraForPlane(plane);
  EXPECT_NEAR((vehicle_from_camera.translation - Eigen::Vector3d(0, 0, 1.5)).norm(), 0, 1e-12);
  // A floor point of the camera frame lands at z = 0; the optical axis points forward and down.
  const Eigen::Vector3d floor_point_camera = Eigen::Vector3d(0.3, 0.2, 3.0);
  const double distance = plane.SignedDistance(floor_point_camera);
  const Eigen::Vector3d on_floor = floor_point_camera - distance * plane.normal;
  EXPECT_NEAR((vehicle_from_camera * on_floor).z(), 0, 1e-12);
  const Eigen::Vector3d axis = vehicle_from_camera.rotation * Eigen::Vector3d(0, 0, 1);
  EXPECT_NEAR(axis.y(), 0, 1e-12);
  EXPECT_NEAR(std::asin(-axis.z()), pitch, 1e-12);
  const GroundPlane back = PlaneFromVehicleFrame(vehicle_from_camera);
  EXPECT_NEAR((back.normal - plane.normal).norm(), 0, 1e-12);
  EXPECT_NEAR(back.offset_m, 1.5, 1e-12);

  plane.normal = Eigen::Vector3d(0, 0, -1);  // Looking straight down: no forward direction.
  EXPECT_THROW(VehicleFromCameraForPlane(plane), InputError);
}

TEST(CameraTest, CalibrationJsonRoundTrips) {
  testing::TemporaryDirectory dir;
  Calibration calibration = LevelCalibration();
  calibration.depth.distortion = {0.1, -0.01, 0, 0, 0.001};
  calibration.depth_scale_per_m = 5000;
  GroundPlane plane = PlaneFromVehicleFrame(calibration.vehicle_from_camera);
  plane.inlier_share = 0.9;
  plane.frames = 4;
  calibration.ground_plane = plane;
  testing::WriteTextFile(dir / "calibration.json", calibration.ToJson().dump(2));
  const Calibration loaded = LoadCalibration(dir / "calibration.json");
  EXPECT_EQ(loaded.depth.fx, 500);
  EXPECT_EQ(loaded.depth.distortion.k3, 0.001);
  EXPECT_EQ(loaded.rgb.cx, 319.5);
  EXPECT_EQ(loaded.depth_scale_per_m, 5000);
  EXPECT_EQ(loaded.rgb_from_depth.translation.x(), -0.025);
  ASSERT_TRUE(loaded.ground_plane.has_value());
  EXPECT_EQ(loaded.ground_plane->frames, 4);
  EXPECT_NEAR(
      (loaded.vehicle_from_camera.rotation - calibration.vehicle_from_camera.rotation).norm(),
      0,
      1e-15);
}

// What a user knows before the teach-in: intrinsics, no vehicle frame. It loads, is written
// back without a vehicle frame, and fails Check() (what the depth stage and SaveCalibration call)
// with a message that says to run the teach-in; a ground plane without a vehicle frame is refused.
TEST(CameraTest, IntrinsicsOnlyCalibrationLoadsButHasNoVehicleFrame) {
  nlohmann::json json = LevelCalibration().ToJson();
  json.erase("vehicle_from_camera");
  const Calibration loaded = ParseCalibration(json.dump(), "calibration.json");
  EXPECT_FALSE(loaded.has_vehicle_frame);
  EXPECT_EQ(loaded.depth.fx, 500);
  EXPECT_FALSE(loaded.ToJson().contains("vehicle_from_camera"));
  EXPECT_NO_THROW(loaded.CheckIntrinsics("calibration.json"));
  EXPECT_EQ(testing::ErrorMessage([&] { loaded.Check("calibration.json"); }),
            "calibration.json: vehicle_from_camera: expected a vehicle frame (the camera's pose "
            "above the floor, which a teach-in of the floor finds), found intrinsics only");
  EXPECT_TRUE(LevelCalibration().has_vehicle_frame);
  EXPECT_TRUE(ParseCalibration(LevelCalibration().ToJson().dump(), "c").has_vehicle_frame);

  json["ground_plane"] = {{"normal", {0, -1, 0}}, {"offset_m", 1.2}};
  EXPECT_EQ(testing::ErrorMessage([&] { ParseCalibration(json.dump(), "calibration.json"); }),
            "calibration.json: vehicle_from_camera: expected a vehicle_from_camera with the ground "
            "plane it defines, found a ground plane without one");
}

TEST(CameraTest, BadCalibrationsNameTheFileAndKey) {
  testing::TemporaryDirectory dir;
  const auto path = dir / "calibration.json";
  const nlohmann::json good = LevelCalibration().ToJson();
  struct Case {
    std::string what;
    nlohmann::json json;
    std::string key;
  };
  std::vector<Case> cases;
  {
    nlohmann::json j = good;
    j["depth"]["fx"] = 0;
    cases.push_back({"fx <= 0", j, "depth.fx"});
  }
  {
    nlohmann::json j = good;
    j["rgb"].erase("height");
    cases.push_back({"missing size", j, "rgb.height"});
  }
  {
    nlohmann::json j = good;
    j["rgb"]["width"] = -640;
    cases.push_back({"negative size", j, "rgb.width"});
  }
  {
    nlohmann::json j = good;
    j["vehicle_from_camera"]["rotation"][0] = {1.0, 0.1, 0.0};
    cases.push_back({"rotation not orthonormal", j, "vehicle_from_camera.rotation"});
  }
  {
    nlohmann::json j = good;
    j["rgb_from_depth"]["rotation"] = {{-1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
    cases.push_back({"reflection", j, "rgb_from_depth.rotation"});
  }
  {
    nlohmann::json j = good;
    j["depth_scale_per_m"] = 0;
    cases.push_back({"depth scale 0", j, "depth_scale_per_m"});
  }
  {
    nlohmann::json j = good;
    j["depth"]["distortion"] = {0.1, 0.2};
    cases.push_back({"short distortion", j, "depth.distortion"});
  }
  {
    nlohmann::json j = good;
    j.erase("rgb_from_depth");
    cases.push_back({"missing extrinsic", j, "rgb_from_depth"});
  }
  {
    nlohmann::json j = good;
    j["ground_plane"] = {{"normal", {0, 0, 1}}, {"offset_m", 1.2}};
    cases.push_back({"plane disagrees with vehicle frame", j, "ground_plane"});
  }
  // Implausible intrinsics (issue 10, D2 and D3): each once crashed woc detect / calibrate.
  for (const int side : {65536, 100000}) {
    nlohmann::json j = good;
    j["depth"]["width"] = side;
    j["depth"]["height"] = side;
    cases.push_back({"image side " + std::to_string(side), j, "depth.width"});
  }
  {
    nlohmann::json j = good;
    j["depth"]["width"] = 16000;
    j["depth"]["height"] = 16000;
    j["depth"]["fx"] = 8000;
    j["depth"]["fy"] = 8000;
    cases.push_back({"256 M pixels", j, "depth.width"});
  }
  for (const double fx : {1e-100, 1.0, 1e6}) {
    nlohmann::json j = good;
    j["depth"]["fx"] = fx;
    cases.push_back({"fx " + std::to_string(fx), j, "depth.fx"});
  }
  {
    nlohmann::json j = good;
    j["rgb"]["fy"] = 1e-300;
    cases.push_back({"tiny fy", j, "rgb.fy"});
  }
  {
    nlohmann::json j = good;
    j["depth"]["cx"] = 1e12;
    cases.push_back({"principal point far away", j, "depth.cx"});
  }
  for (const Case& c : cases) {
    testing::WriteTextFile(path, c.json.dump());
    try {
      LoadCalibration(path);
      ADD_FAILURE() << "no error for " << c.what;
    } catch (const InputError& error) {
      const std::string what = error.what();
      EXPECT_NE(what.find("calibration.json"), std::string::npos) << c.what << ": " << what;
      EXPECT_EQ(error.context().record, c.key) << c.what << ": " << what;
    }
  }
  testing::WriteTextFile(path, "{\"depth\": ");
  EXPECT_THROW(LoadCalibration(path), InputError);
  {
    // The value is quoted the way a user wrote it, not as "0.000000".
    nlohmann::json j = good;
    j["depth"]["fx"] = 1e-100;
    const std::string message = testing::ErrorMessage([&] { ParseCalibration(j.dump(), "c"); });
    EXPECT_NE(message.find("found 1e-100"), std::string::npos) << message;
    EXPECT_NE(message.find("field of view"), std::string::npos) << message;
  }
  EXPECT_THROW(LoadCalibration(dir / "absent.json"), IoError);
}

// Regressions: a number beyond double made nlohmann throw out_of_range, which escaped as a
// non-InputError; an integer beyond int wrapped silently (4294967297 pixels became 1).
TEST(CameraTest, NumbersOutOfRangeAreInputErrorsNamingTheFileAndKey) {
  testing::TemporaryDirectory dir;
  const auto path = dir / "calibration.json";
  const std::string good = LevelCalibration().ToJson().dump();
  EXPECT_EQ(ParseCalibration(good, "text").depth.fx, LevelCalibration().depth.fx);

  std::string huge = good;
  const std::string scale = "\"depth_scale_per_m\":1000.0";
  ASSERT_NE(huge.find(scale), std::string::npos) << huge;
  huge.replace(huge.find(scale), scale.size(), "\"depth_scale_per_m\":1e999");
  testing::WriteTextFile(path, huge);
  try {
    LoadCalibration(path);
    ADD_FAILURE() << "no error for 1e999";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("calibration.json"), std::string::npos)
        << error.what();
    EXPECT_NE(std::string(error.what()).find("not valid JSON"), std::string::npos) << error.what();
  }

  for (const int64_t width : {int64_t{4294967297}, int64_t{2147483648}, int64_t{-2147483649}}) {
    nlohmann::json j = LevelCalibration().ToJson();
    j["depth"]["width"] = width;
    testing::WriteTextFile(path, j.dump());
    try {
      LoadCalibration(path);
      ADD_FAILURE() << "no error for width " << width;
    } catch (const InputError& error) {
      EXPECT_EQ(error.context().file, path.string());
      EXPECT_EQ(error.context().record, "depth.width") << error.what();
      EXPECT_NE(error.reason().find(std::to_string(width)), std::string::npos) << error.what();
    }
  }
}

}  // namespace
}  // namespace woc
