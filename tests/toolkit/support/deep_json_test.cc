// Every JSON reader of woc refuses 100,000 levels of nesting with an InputError that names the
// file, where once each crashed on the stack (issue 10, D1). A value deep inside a valid
// document is what an error message would quote, so that is where the nesting goes.
#include <functional>
#include <gtest/gtest.h>
#include <string>
#include <vector>

#include "error_message.h"

#include "woc/runtime/classification/model_bundle.h"
#include "woc/runtime/features/model_description.h"
#include "woc/runtime/geometry/camera.h"
#include "woc/runtime/perception/size_filter.h"
#include "woc/toolkit/dataset/fetch.h"
#include "woc/toolkit/dataset/image_dataset.h"
#include "woc/toolkit/dataset/importers.h"
#include "woc/toolkit/dataset/manifest.h"
#include "woc/toolkit/detection/recording.h"

namespace woc {
namespace {

const std::string& Deep() {
  static const std::string text = std::string(100000, '[') + std::string(100000, ']');
  return text;
}

// `prefix` + deep + `suffix`, and the deep value alone.
std::vector<std::string> Inputs(const std::string& prefix, const std::string& suffix) {
  return {prefix + Deep() + suffix, Deep()};
}

struct Reader {
  std::string name;
  std::string prefix, suffix;
  std::function<void(const std::string&)> parse;
  std::string file;  // What the error must name.
};

TEST(DeepJsonTest, EveryReaderRefusesDeepNestingNamingTheFile) {
  std::vector<RecordingFrame> frames(1);
  frames[0].rgb_path = "rgb/1.png";
  frames[0].depth_path = "depth/1.png";
  const std::vector<Reader> readers = {
      {"calibration",
       R"({"depth": {"fx": )",
       "}}",
       [](const std::string& t) { ParseCalibration(t, "calibration.json"); },
       "calibration.json"},
      {"size table",
       R"({"human": )",
       "}",
       [](const std::string& t) { ParseSizeTable(t, "sizes.json"); },
       "sizes.json"},
      {"bundle manifest",
       R"({"format": )",
       "}",
       [](const std::string& t) { ParseModelBundle(t, "", "bundle"); },
       "bundle/manifest.json"},
      {"model description",
       R"({"name": )",
       "}",
       [](const std::string& t) { ParseModelDescription(t, "models/x.json"); },
       "models/x.json"},
      {"manifest record",
       R"({"id": "a", "class": "human", "boxes": )",
       "}",
       [](const std::string& t) { ParseManifestRecord(t, "m.jsonl", 7); },
       "m.jsonl:7"},
      {"labels",
       R"({"frames": [{"rgb": )",
       "}]}",
       [&frames](const std::string& t) { ParseLabels(t, "labels.json", frames); },
       "labels.json"},
      {"dataset index",
       R"({"id": )",
       "}",
       [](const std::string& t) { ParseDatasetIndex(t, "index.jsonl"); },
       "index.jsonl:1"},
      {"bing response",
       R"({"value": )",
       "}",
       [](const std::string& t) { ParseBingResponse(t, "bing.json", nullptr); },
       "bing.json"},
  };
  for (const Reader& reader : readers) {
    for (const std::string& input : Inputs(reader.prefix, reader.suffix)) {
      const std::string message = testing::ErrorMessage([&] { reader.parse(input); });
      EXPECT_NE(message.find(reader.file), std::string::npos) << reader.name << ": " << message;
      EXPECT_NE(message.find("nested deeper than 64 levels"), std::string::npos)
          << reader.name << ": " << message;
    }
  }
}

TEST(DeepJsonTest, TheDownloadCacheSkipsADeepLineAndKeepsTheRest) {
  const std::string good =
      R"({"url": "http://a/b.jpg", "sha256": ")" + std::string(64, 'a') + R"(", "bytes": 3})";
  size_t skipped = 0;
  const auto map = DownloadCache::ParseUrlMap(good + "\n" + Deep() + "\n", &skipped);
  EXPECT_EQ(map.size(), 1u);
  EXPECT_EQ(skipped, 1u);
}

}  // namespace
}  // namespace woc
