// `woc calibrate` then `woc detect` on the real RGB-D recording (../shared/realdata/rgbd/
// bonn-crowd: a hand-held camera in a furnished lab, people walking next to desks, walls and each
// other), from its intrinsics-only calibration.json, with each segmentation. Skips when
// ../shared/realdata is absent.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "rendered_recording.h"
#include "test_support.h"

#include "woc/runtime/base/file_reading.h"

namespace woc {
namespace {

namespace fs = std::filesystem;

// The human row of `woc detect`'s summary.json against the recording's labels.
struct HumanFigures {
  double recall = 0;
  double mean_iou = 0;
};

HumanFigures Detect(const fs::path& recording, const fs::path& out, const std::string& profile) {
  const auto result = testing::RunWoc({"detect",
                                       recording.string(),
                                       "--out",
                                       out.string(),
                                       "--match-iou",
                                       "0.5",
                                       "--no-annotated",
                                       "--no-crops",
                                       "--segmentation",
                                       profile,
                                       "-q"});
  EXPECT_EQ(result.exit_code, 0) << result.err;
  const auto summary = nlohmann::json::parse(ReadFile(out / "summary.json"));
  const auto& evaluation = summary.at("evaluation");
  return {evaluation.at("per_class").at("human").at("recall").get<double>(),
          evaluation.at("mean_iou").get<double>()};
}

TEST(RealRecordingTest, SceneSegmentationFindsMostPeopleWhereThePapersMergesThem) {
  std::string why;
  const std::optional<fs::path> found = testing::RealRecordingDir(why);
  if (!found) GTEST_SKIP() << why;
  const fs::path& source = *found;
  testing::TemporaryDirectory dir;
  const fs::path copy = testing::CopyRecording(source, dir / "bonn-crowd");
  const auto calibrate = testing::RunWoc({"calibrate", copy.string(), "-q"});
  ASSERT_EQ(calibrate.exit_code, 0) << calibrate.err;

  const HumanFigures scene = Detect(copy, dir / "scene", "scene");
  const HumanFigures paper = Detect(copy, dir / "paper", "paper");
  // 119 labelled people; the paper's clustering finds about 1 in 10, merged with the room, the
  // scene segmentation 101 (0.85) when this test was written.
  EXPECT_GE(scene.recall, 0.8);
  EXPECT_LT(paper.recall, 0.3);
  EXPECT_GT(scene.mean_iou, 0.65) << "windows from the obstacles' own pixels";
}

}  // namespace
}  // namespace woc
