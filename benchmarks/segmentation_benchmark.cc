// Milliseconds per 640x480 frame for the segmentation stage (the paper's Table 4, first row), on
// a crowded, noisy scene of ten objects within 1.5-5 m, against a baseline measured in the same
// run: the same points clustered the way PCL's EuclideanClusterExtraction does it, by a 3-D
// radius search (r_c) over the voxel centroids. Run: build/benchmarks/segmentation_benchmark
#include <Eigen/Geometry>
#include <algorithm>
#include <benchmark/benchmark.h>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <nanoflann.hpp>
#include <opencv2/imgcodecs.hpp>
#include <unordered_map>

#include "benchmark_support.h"

#include "woc/runtime/geometry/camera.h"
#include "woc/runtime/perception/depth_segmentation.h"
#include "woc/runtime/perception/floor_tracking.h"
#include "woc/synthetic/synthetic_scene.h"

namespace woc {
namespace {

struct Fixture {
  CrowdedScene crowded = MakeCrowdedScene(3);
  cv::Mat depth;
  Fixture() {
    DepthNoiseModel noise;
    noise.sigma_per_m2 = 0.0016;  // Kinect-like: 4 cm at 5 m.
    noise.seed = 5;
    depth = RenderScene(crowded.scene, crowded.calibration, noise).depth;
  }
};

const Fixture& GetFixture() {
  static const Fixture fixture;
  return fixture;
}

struct Cloud {
  std::vector<Eigen::Vector3f> points;
  size_t kdtree_get_point_count() const { return points.size(); }
  float kdtree_get_pt(size_t i, size_t dim) const { return points[i][static_cast<int>(dim)]; }
  template <class BoundingBox>
  bool kdtree_get_bbox(BoundingBox&) const {
    return false;
  }
};
using Tree3d =
    nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, Cloud, float, uint32_t>,
                                        Cloud,
                                        3,
                                        uint32_t>;

// The usual library route: voxel-grid centroids, then Euclidean clustering by 3-D radius search
// (PCL's VoxelGrid + EuclideanClusterExtraction). Returns the clusters of >= min_points voxels.
size_t BaselineClusters(const std::vector<Eigen::Vector3f>& points,
                        const SegmentationOptions& options) {
  const float inverse_voxel = static_cast<float>(1.0 / options.voxel_size_m);
  std::unordered_map<uint64_t, std::pair<Eigen::Vector3f, uint32_t>> voxels;
  voxels.reserve(points.size() / 4);
  for (const Eigen::Vector3f& p : points) {
    const auto key = [&](float v) {
      return static_cast<uint64_t>(static_cast<int64_t>(std::floor(v * inverse_voxel)) + (1 << 20));
    };
    const uint64_t id = key(p.x()) | (key(p.y()) << 21) | (key(p.z()) << 42);
    auto& [sum, count] = voxels[id];
    if (count == 0) sum.setZero();
    sum += p;
    ++count;
  }
  Cloud cloud;
  cloud.points.reserve(voxels.size());
  for (const auto& [id, entry] : voxels) {
    cloud.points.push_back(entry.first / static_cast<float>(entry.second));
  }
  Tree3d tree(3, cloud, nanoflann::KDTreeSingleIndexAdaptorParams(16));
  const float radius2 = static_cast<float>(options.cluster_radius_m * options.cluster_radius_m);
  std::vector<int> labels(cloud.points.size(), -1);
  std::vector<std::pair<uint32_t, float>> neighbours;
  std::vector<uint32_t> queue;
  size_t clusters = 0;
  for (size_t seed = 0; seed < cloud.points.size(); ++seed) {
    if (labels[seed] >= 0) continue;
    const int label = static_cast<int>(seed);
    labels[seed] = label;
    queue.assign(1, static_cast<uint32_t>(seed));
    size_t size = 0;
    while (!queue.empty()) {
      const uint32_t current = queue.back();
      queue.pop_back();
      ++size;
      tree.radiusSearch(
          cloud.points[current].data(), radius2, neighbours, nanoflann::SearchParams(32, 0, false));
      for (const auto& [neighbour, distance2] : neighbours) {
        if (labels[neighbour] < 0) {
          labels[neighbour] = label;
          queue.push_back(neighbour);
        }
      }
    }
    if (size >= static_cast<size_t>(options.min_cluster_points)) ++clusters;
  }
  return clusters;
}

// woc's segmentation: depth frame to clusters, plane check included.
void BM_Segmentation(benchmark::State& state) {
  const Fixture& fixture = GetFixture();
  DepthSegmenter segmenter(fixture.crowded.calibration);
  size_t clusters = 0, points = 0;
  for (auto _ : state) {
    const SegmentationResult result = segmenter.Segment(fixture.depth);
    clusters = result.clusters.size();
    points = result.stats.kept_points;
    benchmark::DoNotOptimize(clusters);
  }
  state.counters["clusters"] = static_cast<double>(clusters);
  state.counters["points"] = static_cast<double>(points);
}
BENCHMARK(BM_Segmentation)->Unit(benchmark::kMillisecond)->MinTime(1.0);

// The segmentation for rooms (SceneSegmentation: cells joined through the depth image) on the
// same frame.
void BM_SceneSegmentation(benchmark::State& state) {
  const Fixture& fixture = GetFixture();
  DepthSegmenter segmenter(fixture.crowded.calibration, SceneSegmentation());
  size_t clusters = 0;
  for (auto _ : state) {
    const SegmentationResult result = segmenter.Segment(fixture.depth);
    clusters = result.clusters.size();
    benchmark::DoNotOptimize(clusters);
  }
  state.counters["clusters"] = static_cast<double>(clusters);
}
BENCHMARK(BM_SceneSegmentation)->Unit(benchmark::kMillisecond)->MinTime(1.0);

// The real recording (../shared/realdata/rgbd/bonn-crowd, 84 depth frames of a furnished lab)
// with the floor its teach-in finds (woc calibrate: normal [-0.029, -0.959, -0.282], 1.437 m),
// each segmentation over every frame in turn. Skipped without ../shared.
struct RealFrames {
  Calibration calibration;
  std::vector<cv::Mat> depth;
  RealFrames() {
    const std::filesystem::path folder = bench::SharedDir() / "realdata/rgbd/bonn-crowd";
    if (!std::filesystem::is_directory(folder)) return;
    calibration = LoadCalibration(folder / "calibration.json");
    GroundPlane floor;
    floor.normal = Eigen::Vector3d(-0.029, -0.959, -0.282).normalized();
    floor.offset_m = 1.437;
    calibration.vehicle_from_camera = VehicleFromCameraForPlane(floor);
    calibration.has_vehicle_frame = true;
    std::vector<std::filesystem::path> files;
    for (const auto& entry : std::filesystem::directory_iterator(folder / "depth")) {
      files.push_back(entry.path());
    }
    std::sort(files.begin(), files.end());
    for (const auto& file : files) depth.push_back(cv::imread(file.string(), cv::IMREAD_UNCHANGED));
  }
};

void BM_RealRecording(benchmark::State& state) {
  static const RealFrames frames;
  if (frames.depth.empty()) {
    state.SkipWithError("../shared/realdata/rgbd/bonn-crowd is absent");
    return;
  }
  const bool scene = state.range(0) == 1;
  DepthSegmenter segmenter(frames.calibration, scene ? SceneSegmentation() : SegmentationOptions());
  size_t frame = 0, clusters = 0;
  for (auto _ : state) {
    const SegmentationResult result =
        segmenter.Segment(frames.depth[frame++ % frames.depth.size()]);
    clusters += result.clusters.size();
  }
  state.SetLabel(scene ? "scene" : "paper");
  state.counters["clusters"] =
      benchmark::Counter(static_cast<double>(clusters), benchmark::Counter::kAvgIterations);
}
BENCHMARK(BM_RealRecording)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->MinTime(1.0);

// A hand-held camera: every frame a new vehicle frame (here two, 2 degrees apart, taken in
// turn), so each Segment first turns every pixel's ray (DepthSegmenter::SetVehicleFrame).
void BM_SegmentationMovingFloor(benchmark::State& state) {
  const Fixture& fixture = GetFixture();
  const Calibration& calibration = fixture.crowded.calibration;
  DepthSegmenter segmenter(calibration);
  RigidTransform tilted = calibration.vehicle_from_camera;
  tilted.rotation = Eigen::AngleAxisd(2 * 3.14159265358979323846 / 180, Eigen::Vector3d::UnitY()) *
                    tilted.rotation;
  size_t frame = 0;
  for (auto _ : state) {
    segmenter.SetVehicleFrame(frame++ % 2 == 0 ? tilted : calibration.vehicle_from_camera);
    const SegmentationResult result = segmenter.Segment(fixture.depth);
    benchmark::DoNotOptimize(result.clusters.size());
  }
}
BENCHMARK(BM_SegmentationMovingFloor)->Unit(benchmark::kMillisecond)->MinTime(1.0);

// The per-frame floor refit of a camera without poses (FloorTracker::Refit).
void BM_FloorRefit(benchmark::State& state) {
  const Fixture& fixture = GetFixture();
  FloorTracker tracker(fixture.crowded.calibration);
  for (auto _ : state) {
    const FloorEstimate estimate = tracker.Refit(fixture.depth);
    benchmark::DoNotOptimize(estimate.refit_inliers);
  }
}
BENCHMARK(BM_FloorRefit)->Unit(benchmark::kMillisecond)->MinTime(1.0);

// The baseline: the same back-projection and filtering, then 3-D clustering over voxels.
void BM_BaselineRadius3d(benchmark::State& state) {
  const Fixture& fixture = GetFixture();
  DepthSegmenter segmenter(fixture.crowded.calibration);
  size_t clusters = 0;
  for (auto _ : state) {
    const std::vector<Eigen::Vector3f> points = segmenter.ObstaclePoints(fixture.depth);
    clusters = BaselineClusters(points, segmenter.options());
    benchmark::DoNotOptimize(clusters);
  }
  state.counters["clusters"] = static_cast<double>(clusters);
}
BENCHMARK(BM_BaselineRadius3d)->Unit(benchmark::kMillisecond)->MinTime(1.0);

// CPU time, not wall time: the machine is shared.
void PrintTable(const bench::RunRecorder& runs) {
  const double ours = runs.CpuSeconds("BM_Segmentation").value_or(0.0) * 1000.0;
  const double baseline = runs.CpuSeconds("BM_BaselineRadius3d").value_or(0.0) * 1000.0;
  if (ours <= 0 || baseline <= 0) return;  // Filtered out: no table.
  std::printf(
      "\nTable 4 layout (CPU ms per 640x480 frame, crowded scene of ten objects, 1 thread)\n");
  std::printf(
      "%-28s %12s %12s %22s %10s\n", "stage", "paper", "woc", "baseline 3-D radius", "ratio");
  std::printf("%-28s %12.2f %12.2f %22.2f %9.1fx\n",
              "segmentation",
              47.26,
              ours,
              baseline,
              baseline / ours);
  std::printf("clusters found: woc %.0f, baseline %.0f (ten objects placed)\n",
              runs.Counter("BM_Segmentation", "clusters").value_or(0.0),
              runs.Counter("BM_BaselineRadius3d", "clusters").value_or(0.0));
  std::printf(
      "(feature extraction, classification and total rows come with the classifier "
      "benchmark)\n");
}

}  // namespace
}  // namespace woc

int main(int argc, char** argv) { return woc::bench::RunBenchmarks(argc, argv, woc::PrintTable); }
