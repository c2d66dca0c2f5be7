// A recording folder (rgb/, depth/, rgb.txt, depth.txt, associations.txt, calibration.json)
// rendered from a synthetic scene, for tests of the commands and stages that read recordings.
// Header-only: it needs woc::synthetic and woc::toolkit, which every test that includes it links.
#pragma once

#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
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

}  // namespace woc::testing
