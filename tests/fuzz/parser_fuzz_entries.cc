#include "parser_fuzz_entries.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <optional>
#include <string>
#include <string_view>

#include "woc/runtime/camera.h"
#include "woc/runtime/error.h"
#include "woc/runtime/json_input.h"
#include "woc/runtime/model_bundle.h"
#include "woc/runtime/model_description.h"
#include "woc/runtime/sha256.h"
#include "woc/runtime/size_filter.h"
#include "woc/toolkit/dataset_build.h"
#include "woc/toolkit/fetch.h"
#include "woc/toolkit/image_check.h"
#include "woc/toolkit/image_dataset.h"
#include "woc/toolkit/importers.h"
#include "woc/toolkit/manifest.h"
#include "woc/toolkit/recording.h"

namespace woc::fuzz {
namespace {

std::string_view AsText(const uint8_t* data, size_t size) {
  return {reinterpret_cast<const char*>(data), size};
}

bool HasWhitespace(std::string_view text) {
  return std::any_of(text.begin(), text.end(), [](char c) {
    return std::isspace(static_cast<unsigned char>(c)) != 0;
  });
}

bool IsLowerHex(std::string_view text) {
  return IsSha256Hex(text) &&
         std::none_of(text.begin(), text.end(), [](char c) { return c >= 'A' && c <= 'F'; });
}

// Parses a bundle; what parses must serialize and parse back to the same classifier. Only the
// first parse may throw (InputError).
void CheckModelBundle(std::string_view manifest, std::string_view weights) {
  std::optional<ModelBundle> bundle;
  try {
    bundle = ParseModelBundle(manifest, weights, "fuzz");
  } catch (const InputError&) {
    return;
  }
  const SerializedModelBundle again = SerializeModelBundle(*bundle);
  const ModelBundle copy = ParseModelBundle(again.manifest, again.weights, "fuzz");
  const LinearClassifier& a = bundle->classifier;
  const LinearClassifier& b = copy.classifier;
  WOC_CHECK(a.class_names() == b.class_names() && a.scheme() == b.scheme() &&
                a.dimension() == b.dimension() && a.weights() == b.weights() &&
                a.bias() == b.bias() && a.has_probabilities() == b.has_probabilities() &&
                copy.feature.layer == bundle->feature.layer &&
                copy.size_table.ranges().size() == bundle->size_table.ranges().size() &&
                copy.feature_int8.has_value() == bundle->feature_int8.has_value() &&
                (!copy.feature_int8 || CanonicalText(*copy.feature_int8) ==
                                           CanonicalText(*bundle->feature_int8)),
            "model bundle changed in a serialize/parse round trip");
}

}  // namespace

void FuzzManifestRecord(const uint8_t* data, size_t size) {
  try {
    const ManifestRecord record = ParseManifestRecord(AsText(data, size), "fuzz", 1);
    // What parses must survive a round trip unchanged.
    const ManifestRecord again = ParseManifestRecord(FormatManifestRecord(record), "fuzz", 1);
    WOC_CHECK(again.id == record.id && again.boxes == record.boxes && again.url == record.url,
              "manifest record changed in a format/parse round trip");
  } catch (const InputError&) {
  }
}

void FuzzInriaAnnotation(const uint8_t* data, size_t size) {
  try {
    const InriaAnnotation annotation = ParseInriaAnnotation(AsText(data, size), "fuzz");
    for (const PixelBox& box : annotation.boxes) {
      WOC_CHECK(box.width() > 0 && box.height() > 0, "empty INRIA box accepted");
    }
  } catch (const InputError&) {
  }
}

void FuzzVocAnnotation(const uint8_t* data, size_t size) {
  try {
    const VocAnnotation annotation = ParseVocAnnotation(AsText(data, size), "fuzz");
    for (const VocObject& object : annotation.objects) {
      WOC_CHECK(object.box.width() > 0 && object.box.height() > 0, "empty VOC box accepted");
    }
  } catch (const InputError&) {
  }
}

void FuzzBingResponse(const uint8_t* data, size_t size) {
  try {
    std::vector<ImportSkip> skipped;
    ParseBingResponse(AsText(data, size), "fuzz", &skipped);
  } catch (const InputError&) {
  }
}

void FuzzDatasetIndex(const uint8_t* data, size_t size) {
  try {
    const std::vector<DatasetIndexRecord> records = ParseDatasetIndex(AsText(data, size), "fuzz");
    for (size_t i = 0; i < records.size(); ++i) {
      const DatasetIndexRecord& record = records[i];
      WOC_CHECK(!record.id.empty() && !record.class_name.empty() && !record.path.empty() &&
                    record.path.front() != '/' && IsLowerHex(record.sha256),
                "invalid index record accepted");
      WOC_CHECK(i == 0 || record.line > records[i - 1].line, "index records out of line order");
    }
  } catch (const InputError&) {
  }
}

void FuzzModelDescription(const uint8_t* data, size_t size) {
  try {
    const ModelDescription description = ParseModelDescription(AsText(data, size), "fuzz");
    WOC_CHECK(!description.variants.empty() && !description.layers.empty(),
              "description without a variant or layer accepted");
    WOC_CHECK(description.Layer("").name == description.default_layer, "default layer missing");
    for (const ModelVariant& variant : description.variants) {
      WOC_CHECK(variant.File(ModelFileRole::kWeights) != nullptr, "variant without weights");
      WOC_CHECK(variant.blobs.size() == description.layers.size(), "variant misses a blob");
      WOC_CHECK(variant.input_width > 0 && variant.input_height > 0, "empty network input");
    }
  } catch (const InputError&) {
  }
}

void FuzzCalibration(const uint8_t* data, size_t size) {
  std::optional<Calibration> calibration;
  try {
    calibration = ParseCalibration(AsText(data, size), "fuzz");
  } catch (const InputError&) {
    return;
  }
  // What parses must be written and read back unchanged (SaveCalibration's form).
  const Calibration again = ParseCalibration(calibration->ToJson().dump(), "fuzz");
  WOC_CHECK(again.depth.fx == calibration->depth.fx && again.rgb.width == calibration->rgb.width &&
                again.depth.height == calibration->depth.height &&
                again.depth_scale_per_m == calibration->depth_scale_per_m &&
                again.vehicle_from_camera.rotation == calibration->vehicle_from_camera.rotation &&
                again.ground_plane.has_value() == calibration->ground_plane.has_value(),
            "calibration changed in a write/parse round trip");
}

void FuzzRecordingLabels(const uint8_t* data, size_t size) {
  std::vector<RecordingFrame> frames(3);
  for (size_t i = 0; i < frames.size(); ++i) {
    frames[i].rgb_path = "rgb/000" + std::to_string(i + 1) + ".png";
    frames[i].depth_path = "depth/000" + std::to_string(i + 1) + ".png";
  }
  std::vector<std::vector<LabelledObject>> labels;
  try {
    labels = ParseLabels(AsText(data, size), "fuzz", frames);
  } catch (const InputError&) {
    return;
  }
  WOC_CHECK(labels.size() == frames.size(), "one label list per frame");
  for (const std::vector<LabelledObject>& frame : labels) {
    for (const LabelledObject& label : frame) {
      WOC_CHECK(!label.class_name.empty() && (label.box_rgb || label.box_vehicle),
                "label without a class or box accepted");
      WOC_CHECK(!label.box_rgb || (label.box_rgb->width > 0 && label.box_rgb->height > 0),
                "empty RGB box accepted");
      WOC_CHECK(!label.box_vehicle ||
                    (label.box_vehicle->min.array() < label.box_vehicle->max.array()).all(),
                "empty vehicle box accepted");
    }
  }
  // What parses must be written (LabelsToJson) and read back with the same objects.
  const std::vector<std::vector<LabelledObject>> again =
      ParseLabels(LabelsToJson(frames, labels).dump(), "fuzz", frames);
  for (size_t i = 0; i < labels.size(); ++i) {
    WOC_CHECK(again[i].size() == labels[i].size(), "labels changed in a write/parse round trip");
  }
}

void FuzzRecordingLists(const uint8_t* data, size_t size) {
  const std::string_view text = AsText(data, size);
  try {
    const std::vector<RecordingListEntry> entries = ParseTimestampList(text, "fuzz");
    for (size_t i = 0; i < entries.size(); ++i) {
      WOC_CHECK(!entries[i].path.empty() && !HasWhitespace(entries[i].path) &&
                    std::isfinite(entries[i].timestamp_s),
                "invalid list entry accepted");
      WOC_CHECK(i == 0 || entries[i].timestamp_s > entries[i - 1].timestamp_s,
                "timestamps out of order accepted");
    }
  } catch (const InputError&) {
  }
  try {
    const std::vector<RecordingAssociation> entries = ParseAssociations(text, "fuzz");
    for (size_t i = 0; i < entries.size(); ++i) {
      WOC_CHECK(!entries[i].rgb.path.empty() && !entries[i].depth.path.empty() &&
                    std::isfinite(entries[i].depth.timestamp_s),
                "invalid association accepted");
      WOC_CHECK(i == 0 || entries[i].rgb.timestamp_s > entries[i - 1].rgb.timestamp_s,
                "timestamps out of order accepted");
    }
  } catch (const InputError&) {
  }
}

void FuzzSizeTable(const uint8_t* data, size_t size) {
  std::optional<SizeTable> table;
  try {
    table = ParseSizeTable(AsText(data, size), "fuzz");
  } catch (const InputError&) {
    return;
  }
  const SizeTable again = ParseSizeTable(table->ToJson().dump(), "fuzz");
  WOC_CHECK(again.ranges().size() == table->ranges().size(),
            "size table changed in a write/parse round trip");
  for (const SizeRange& range : table->ranges()) {
    const SizeRange* other = again.Find(range.class_name);
    WOC_CHECK(other != nullptr && other->min_width_m == range.min_width_m &&
                  other->max_height_m == range.max_height_m,
              "size range changed in a write/parse round trip");
  }
}

void FuzzModelBundle(const uint8_t* data, size_t size) {
  const std::string_view input = AsText(data, size);
  const size_t magic = input.find(std::string_view("WOCLINW", 7));
  const std::string_view manifest = input.substr(0, magic);
  const std::string_view weights =
      magic == std::string_view::npos ? std::string_view() : input.substr(magic);
  CheckModelBundle(manifest, weights);

  std::string matching;
  try {
    nlohmann::json root = ParseJson(manifest, {});
    if (!root.is_object() || !root.contains("weights") || !root["weights"].is_object()) return;
    root["weights"]["sha256"] = Sha256Hex(weights);
    root["weights"]["bytes"] = weights.size();
    matching = root.dump();
  } catch (const InputError&) {
    return;  // Not JSON, or too deep: the first parse covered it.
  }
  CheckModelBundle(matching, weights);
}

void FuzzRejects(const uint8_t* data, size_t size) {
  try {
    for (const RejectEntry& entry : ParseRejects(AsText(data, size), "fuzz")) {
      WOC_CHECK(!entry.id.empty() && !HasWhitespace(entry.id) && entry.line > 0,
                "invalid reject id accepted");
      // The dataset builder converts the crop number of "ID~N" with std::stoul.
      if (const size_t tilde = entry.id.find('~'); tilde != std::string::npos) {
        (void)std::stoul(entry.id.substr(tilde + 1));
      }
    }
  } catch (const InputError&) {
  }
}

void FuzzDownloadCacheIndex(const uint8_t* data, size_t size) {
  size_t skipped = 0;
  const auto entries = DownloadCache::ParseUrlMap(AsText(data, size), &skipped);
  for (const auto& [url, entry] : entries) {
    WOC_CHECK(!url.empty() && IsLowerHex(entry.sha256) && entry.bytes >= 0,
              "invalid cache entry accepted");
    (void)CacheBlobPath("cache", entry.sha256);  // WOC_CHECKs the hash.
  }
}

void FuzzImageHeader(const uint8_t* data, size_t size) {
  // Small enough that a fuzzer's run decodes quickly; large enough for the seeds.
  constexpr int64_t kMaxPixels = 64 * 64;
  const std::string_view bytes = AsText(data, size);
  const ImageProbe probe = ProbeImageWithin(bytes, kMaxPixels);
  WOC_CHECK(probe.failure || (probe.header.width > 0 && probe.header.height > 0 &&
                              probe.header.width <= kMaxPixels / probe.header.height),
            "a header over the pixel limit passed the probe");
  for (const int flags : {cv::IMREAD_COLOR, cv::IMREAD_UNCHANGED}) {
    const DecodedImage decoded = DecodeImageWithin(bytes, kMaxPixels, flags);
    WOC_CHECK(decoded.ok() != decoded.image.empty(), "an image and a failure, or neither");
    WOC_CHECK(!probe.failure || !decoded.ok(), "decoded what the probe refused");
    if (decoded.ok()) {
      WOC_CHECK(static_cast<int64_t>(decoded.image.total()) <= kMaxPixels,
                "decoded more pixels than the limit allows");
    }
  }
}

}  // namespace woc::fuzz
