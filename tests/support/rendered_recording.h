// Recording folders for tests of the commands and stages that read them: one rendered from a
// synthetic scene (rgb/, depth/, rgb.txt, depth.txt, associations.txt, calibration.json), or a
// writable copy of a real one.
// Header-only: it needs woc::synthetic and woc::toolkit, which every test that includes it links.
#pragma once

#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "test_support.h"
#include "woc/runtime/geometry/camera.h"
#include "woc/synthetic/synthetic_scene.h"
#include "woc/toolkit/detection/recording.h"

namespace woc::testing {

// `frame_count` frames of `scene` seen by a camera posed as in `truth`, frame i with depth noise
// seed `first_seed + i` at `first_timestamp_s + 0.1 i` seconds; calibration.json holds
// `calibration_json`. Returns the path of calibration.json.
inline std::filesystem::path WriteRenderedRecording(const std::filesystem::path& folder,
                                                    const SyntheticScene& scene,
                                                    const Calibration& truth,
                                                    const nlohmann::json& calibration_json,
                                                    uint64_t first_seed,
                                                    double first_timestamp_s,
                                                    int frame_count = 2) {
  std::filesystem::create_directories(folder / "rgb");
  std::filesystem::create_directories(folder / "depth");
  std::vector<RecordingFrame> frames;
  for (int i = 0; i < frame_count; ++i) {
    DepthNoiseModel noise;
    noise.seed = first_seed + static_cast<uint64_t>(i);
    const RenderedFrame frame = RenderScene(scene, truth, noise);
    RecordingFrame entry;
    entry.rgb_timestamp_s = first_timestamp_s + 0.1 * i;
    entry.depth_timestamp_s = entry.rgb_timestamp_s;
    entry.rgb_path = "rgb/" + std::to_string(i) + ".png";
    entry.depth_path = "depth/" + std::to_string(i) + ".png";
    cv::imwrite((folder / entry.rgb_path).string(), frame.rgb);
    cv::imwrite((folder / entry.depth_path).string(), frame.depth);
    frames.push_back(entry);
  }
  WriteRecordingLists(folder, frames);
  WriteTextFile(folder / "calibration.json", calibration_json.dump(2) + "\n");
  return folder / "calibration.json";
}

// ../shared/realdata/rgbd/bonn-crowd, the real recording, when it is there; otherwise nullopt
// with `why` saying what is missing, for GTEST_SKIP() << why.
inline std::optional<std::filesystem::path> RealRecordingDir(std::string& why) {
  const std::optional<std::filesystem::path> real = RealDataDir();
  if (!real) {
    why = RealDataMissingMessage();
    return std::nullopt;
  }
  const std::filesystem::path folder = *real / "rgbd/bonn-crowd";
  if (!std::filesystem::is_directory(folder)) {
    why = folder.string() + " is absent; skipped";
    return std::nullopt;
  }
  return folder;
}

// Copies a recording's lists, calibration.json, labels.json (when there) and image folders into
// `folder` (created), so a test can let a command rewrite calibration.json without touching a
// read-only original such as
// ../shared/realdata/rgbd/bonn-crowd. Returns `folder`.
inline std::filesystem::path CopyRecording(const std::filesystem::path& source,
                                           const std::filesystem::path& folder) {
  std::filesystem::create_directories(folder);
  for (const char* name : {"calibration.json", "rgb.txt", "depth.txt"}) {
    std::filesystem::copy_file(source / name, folder / name);
  }
  if (std::filesystem::exists(source / "labels.json")) {
    std::filesystem::copy_file(source / "labels.json", folder / "labels.json");
  }
  std::filesystem::copy(source / "rgb", folder / "rgb");
  std::filesystem::copy(source / "depth", folder / "depth");
  return folder;
}

}  // namespace woc::testing
