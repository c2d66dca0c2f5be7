#include "parser_fuzz_entries.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/json_input.h"
#include "woc/runtime/base/sha256.h"
#include "woc/runtime/classification/model_bundle.h"
#include "woc/runtime/features/model_description.h"
#include "woc/runtime/geometry/camera.h"
#include "woc/runtime/perception/size_filter.h"
#include "woc/toolkit/dataset/dataset_build.h"
#include "woc/toolkit/dataset/fetch.h"
#include "woc/toolkit/dataset/image_dataset.h"
#include "woc/toolkit/dataset/importers.h"
#include "woc/toolkit/dataset/manifest.h"
#include "woc/toolkit/detection/recording.h"
#include "woc/toolkit/support/csv_reader.h"
#include "woc/toolkit/support/image_check.h"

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

// The start of what a writer made, for a message: enough to see which field went wrong.
std::string Excerpt(std::string_view text) {
  constexpr size_t kLength = 300;
  return text.size() <= kLength ? std::string(text) : std::string(text.substr(0, kLength)) + "...";
}

// Writes what the parser accepted. A writer that refuses it is as much a bug as a parser that
// refuses what the writer made.
template <typename Value, typename Write>
auto WriteParsed(const std::string& format, const Value& value, const Write& write) {
  std::optional<decltype(write(value))> written;
  std::string refusal;
  try {
    written.emplace(write(value));
  } catch (const std::exception& error) {
    refusal = error.what();
  }
  WOC_CHECK(refusal.empty(), format + " that parsed could not be written (" + refusal + ")");
  return std::move(*written);
}

// Parses what woc itself wrote. Unlike the first parse of fuzz input, nothing may be refused
// here: a refusal means the writer made what the parser does not accept.
template <typename Value, typename Written, typename Parse>
Value ParseWritten(const std::string& format,
                   const Written& written,
                   std::string_view excerpt,
                   const Parse& parse) {
  std::optional<Value> again;
  std::string refusal;
  try {
    again.emplace(parse(written));
  } catch (const std::exception& error) {
    refusal = error.what();
  }
  WOC_CHECK(refusal.empty(),
            format + " written by woc was refused when read back (" + refusal +
                "); written: " + Excerpt(excerpt));
  return std::move(*again);
}

// Reports the first field that a write/parse round trip changed.
class RoundTrip {
 public:
  RoundTrip(std::string format, std::string written)
      : format_(std::move(format)), written_(std::move(written)) {}

  void Same(bool same, const std::string& field) const {
    WOC_CHECK(same,
              format_ + " changed in a write/parse round trip: " + field +
                  " differs; written: " + Excerpt(written_));
  }

 private:
  std::string format_;
  std::string written_;
};

void CompareIntrinsics(const RoundTrip& trip,
                       const std::string& name,
                       const CameraIntrinsics& a,
                       const CameraIntrinsics& b) {
  trip.Same(a.fx == b.fx && a.fy == b.fy && a.cx == b.cx && a.cy == b.cy, name + " focal/centre");
  trip.Same(a.width == b.width && a.height == b.height, name + " size");
  trip.Same(a.distortion.k1 == b.distortion.k1 && a.distortion.k2 == b.distortion.k2 &&
                a.distortion.p1 == b.distortion.p1 && a.distortion.p2 == b.distortion.p2 &&
                a.distortion.k3 == b.distortion.k3,
            name + " distortion");
}

void CompareTransforms(const RoundTrip& trip,
                       const std::string& name,
                       const RigidTransform& a,
                       const RigidTransform& b) {
  trip.Same(a.rotation == b.rotation, name + " rotation");
  trip.Same(a.translation == b.translation, name + " translation");
}

// By class: the JSON form is an object, so the order of the ranges is not kept.
void CompareSizeRanges(const RoundTrip& trip, const SizeTable& a, const SizeTable& b) {
  trip.Same(a.ranges().size() == b.ranges().size(), "the number of size ranges");
  for (const SizeRange& range : a.ranges()) {
    const SizeRange* other = b.Find(range.class_name);
    trip.Same(other != nullptr, "size range '" + range.class_name + "'");
    trip.Same(other->min_width_m == range.min_width_m && other->max_width_m == range.max_width_m &&
                  other->min_height_m == range.min_height_m &&
                  other->max_height_m == range.max_height_m,
              "size range '" + range.class_name + "'");
  }
}

// Parses a bundle; what parses goes through CheckModelBundleRoundTrip. Only this parse may throw
// (InputError).
void CheckModelBundle(std::string_view manifest, std::string_view weights) {
  std::optional<ModelBundle> bundle;
  try {
    bundle = ParseModelBundle(manifest, weights, "fuzz");
  } catch (const InputError&) {
    return;
  }
  CheckModelBundleRoundTrip(*bundle, SerializeModelBundle);
}

}  // namespace

void FuzzManifestRecord(const uint8_t* data, size_t size) {
  std::optional<ManifestRecord> record;
  try {
    record = ParseManifestRecord(AsText(data, size), "fuzz", 1);
  } catch (const InputError&) {
    return;
  }
  CheckManifestRecordRoundTrip(*record, FormatManifestRecord);
}

void FuzzInriaAnnotation(const uint8_t* data, size_t size) {
  std::optional<InriaAnnotation> annotation;
  try {
    annotation = ParseInriaAnnotation(AsText(data, size), "fuzz");
  } catch (const InputError&) {
    return;
  }
  for (const PixelBox& box : annotation->boxes) {
    WOC_CHECK(box.width() > 0 && box.height() > 0, "empty INRIA box accepted");
  }
}

void FuzzVocAnnotation(const uint8_t* data, size_t size) {
  std::optional<VocAnnotation> annotation;
  try {
    annotation = ParseVocAnnotation(AsText(data, size), "fuzz");
  } catch (const InputError&) {
    return;
  }
  for (const VocObject& object : annotation->objects) {
    WOC_CHECK(object.box.width() > 0 && object.box.height() > 0, "empty VOC box accepted");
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
  std::vector<DatasetIndexRecord> records;
  try {
    records = ParseDatasetIndex(AsText(data, size), "fuzz");
  } catch (const InputError&) {
    return;
  }
  for (size_t i = 0; i < records.size(); ++i) {
    const DatasetIndexRecord& record = records[i];
    WOC_CHECK(!record.id.empty() && !record.class_name.empty() && !record.path.empty() &&
                  record.path.front() != '/' && IsLowerHex(record.sha256),
              "invalid index record accepted");
    WOC_CHECK(i == 0 || record.line > records[i - 1].line, "index records out of line order");
  }
}

void FuzzCsv(const uint8_t* data, size_t size) {
  std::optional<CsvTable> table;
  try {
    table = ParseCsv(AsText(data, size), "fuzz");
  } catch (const InputError&) {
    return;
  }
  std::string text = FormatCsvRecord(table->header);
  for (size_t i = 0; i < table->rows.size(); ++i) {
    const CsvRow& row = table->rows[i];
    WOC_CHECK(row.fields.size() == table->header.size(), "CSV row of another width accepted");
    WOC_CHECK(row.line > (i == 0 ? table->header_line : table->rows[i - 1].line),
              "CSV rows out of line order");
    text += FormatCsvRecord(row.fields);
  }
  CsvTable again;
  try {
    again = ParseCsv(text, "written");
  } catch (const Error& error) {
    WOC_CHECK(false,
              std::string("csv: the written table does not parse: ") + error.what() +
                  "; text: " + Excerpt(text));
  }
  WOC_CHECK(again.header == table->header, "csv: the header changed in a round trip");
  WOC_CHECK(again.rows.size() == table->rows.size(), "csv: rows lost in a round trip");
  for (size_t i = 0; i < again.rows.size(); ++i) {
    WOC_CHECK(again.rows[i].fields == table->rows[i].fields,
              "csv: row " + std::to_string(i) + " changed in a round trip");
  }
}

void FuzzModelDescription(const uint8_t* data, size_t size) {
  std::optional<ModelDescription> description;
  try {
    description = ParseModelDescription(AsText(data, size), "fuzz");
  } catch (const InputError&) {
    return;
  }
  WOC_CHECK(!description->variants.empty() && !description->layers.empty(),
            "description without a variant or layer accepted");
  WOC_CHECK(description->Recipe("").name == description->default_layer, "default layer missing");
  for (const FeatureRecipe& recipe : description->recipes) {
    WOC_CHECK(!recipe.parts.empty() && recipe.dimension > 0, "empty recipe accepted");
    for (const RecipePart& part : recipe.parts) {
      WOC_CHECK(description->variants[0].blobs.count(part.layer) == 1,
                "recipe part without a layer");
    }
  }
  for (const ModelVariant& variant : description->variants) {
    WOC_CHECK(variant.File(ModelFileRole::kWeights) != nullptr, "variant without weights");
    WOC_CHECK(variant.blobs.size() == description->layers.size(), "variant misses a blob");
    WOC_CHECK(variant.input_width > 0 && variant.input_height > 0, "empty network input");
  }
}

void FuzzCalibration(const uint8_t* data, size_t size) {
  std::optional<Calibration> calibration;
  try {
    calibration = ParseCalibration(AsText(data, size), "fuzz");
  } catch (const InputError&) {
    return;
  }
  // SaveCalibration's form.
  CheckCalibrationRoundTrip(*calibration,
                            [](const Calibration& value) { return value.ToJson().dump(); });
}

void FuzzRecordingLabels(const uint8_t* data, size_t size) {
  std::vector<RecordingFrame> frames(3);
  for (size_t i = 0; i < frames.size(); ++i) {
    frames[i].rgb_path = "rgb/000" + std::to_string(i + 1) + ".png";
    frames[i].depth_path = "depth/000" + std::to_string(i + 1) + ".png";
  }
  FrameLabels labels;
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
  CheckLabelsRoundTrip(frames, labels, [&frames](const FrameLabels& value) {
    return LabelsToJson(frames, value).dump();
  });
}

void FuzzRecordingLists(const uint8_t* data, size_t size) {
  const std::string_view text = AsText(data, size);
  std::vector<RecordingListEntry> entries;
  try {
    entries = ParseTimestampList(text, "fuzz");
  } catch (const InputError&) {
    entries.clear();
  }
  for (size_t i = 0; i < entries.size(); ++i) {
    WOC_CHECK(!entries[i].path.empty() && !HasWhitespace(entries[i].path) &&
                  std::isfinite(entries[i].timestamp_s),
              "invalid list entry accepted");
    WOC_CHECK(i == 0 || entries[i].timestamp_s > entries[i - 1].timestamp_s,
              "timestamps out of order accepted");
  }
  std::vector<RecordingPose> poses;
  try {
    poses = ParseTrajectory(text, "fuzz");
  } catch (const InputError&) {
    poses.clear();
  }
  for (size_t i = 0; i < poses.size(); ++i) {
    // Check throws InputError for a rotation that is not one: a parser bug here.
    poses[i].world_from_camera.Check("fuzz", "pose");
    WOC_CHECK(i == 0 || poses[i].timestamp_s > poses[i - 1].timestamp_s,
              "pose timestamps out of order accepted");
  }
  std::vector<RecordingAssociation> associations;
  try {
    associations = ParseAssociations(text, "fuzz");
  } catch (const InputError&) {
    return;
  }
  for (size_t i = 0; i < associations.size(); ++i) {
    WOC_CHECK(!associations[i].rgb.path.empty() && !associations[i].depth.path.empty() &&
                  std::isfinite(associations[i].depth.timestamp_s),
              "invalid association accepted");
    WOC_CHECK(i == 0 || associations[i].rgb.timestamp_s > associations[i - 1].rgb.timestamp_s,
              "timestamps out of order accepted");
  }
}

void FuzzSizeTable(const uint8_t* data, size_t size) {
  std::optional<SizeTable> table;
  try {
    table = ParseSizeTable(AsText(data, size), "fuzz");
  } catch (const InputError&) {
    return;
  }
  CheckSizeTableRoundTrip(*table, [](const SizeTable& value) { return value.ToJson().dump(); });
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
  std::vector<RejectEntry> entries;
  try {
    entries = ParseRejects(AsText(data, size), "fuzz");
  } catch (const InputError&) {
    return;
  }
  for (const RejectEntry& entry : entries) {
    WOC_CHECK(!entry.id.empty() && !HasWhitespace(entry.id) && entry.line > 0,
              "invalid reject id accepted");
    // The dataset builder converts the crop number of "ID~N" with std::stoul.
    if (const size_t tilde = entry.id.find('~'); tilde != std::string::npos) {
      (void)std::stoul(entry.id.substr(tilde + 1));
    }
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

void CheckManifestRecordRoundTrip(const ManifestRecord& record,
                                  const std::function<std::string(const ManifestRecord&)>& write) {
  const std::string text = WriteParsed("manifest record", record, write);
  const ManifestRecord again =
      ParseWritten<ManifestRecord>("manifest record", text, text, [](const std::string& written) {
        return ParseManifestRecord(written, "fuzz", 1);
      });
  const RoundTrip trip("manifest record", text);
  trip.Same(again.id == record.id, "id");
  trip.Same(again.class_name == record.class_name, "class");
  trip.Same(again.source == record.source, "source");
  trip.Same(again.url == record.url, "url");
  trip.Same(again.path == record.path, "path");
  trip.Same(again.archive == record.archive && again.member == record.member, "archive member");
  trip.Same(again.boxes == record.boxes, "boxes");
  trip.Same(again.split == record.split, "split");
  trip.Same(again.sha256 == record.sha256, "sha256");
  trip.Same(again.license == record.license, "license");
  trip.Same(again.attribution == record.attribution, "attribution");
  trip.Same(again.rejected == record.rejected && again.reject_reason == record.reject_reason,
            "rejection");
}

void CheckCalibrationRoundTrip(const Calibration& calibration,
                               const std::function<std::string(const Calibration&)>& write) {
  const std::string text = WriteParsed("calibration", calibration, write);
  const Calibration again =
      ParseWritten<Calibration>("calibration", text, text, [](const std::string& written) {
        return ParseCalibration(written, "fuzz");
      });
  const RoundTrip trip("calibration", text);
  CompareIntrinsics(trip, "depth", calibration.depth, again.depth);
  CompareIntrinsics(trip, "rgb", calibration.rgb, again.rgb);
  CompareTransforms(trip, "rgb_from_depth", calibration.rgb_from_depth, again.rgb_from_depth);
  trip.Same(again.depth_scale_per_m == calibration.depth_scale_per_m, "depth_scale_per_m");
  CompareTransforms(
      trip, "vehicle_from_camera", calibration.vehicle_from_camera, again.vehicle_from_camera);
  trip.Same(again.ground_plane.has_value() == calibration.ground_plane.has_value(), "ground_plane");
  if (const auto& plane = calibration.ground_plane) {
    trip.Same(again.ground_plane->normal == plane->normal &&
                  again.ground_plane->offset_m == plane->offset_m,
              "ground_plane normal/offset");
    trip.Same(again.ground_plane->inlier_share == plane->inlier_share &&
                  again.ground_plane->frames == plane->frames,
              "ground_plane inlier_share/frames");
  }
}

void CheckSizeTableRoundTrip(const SizeTable& table,
                             const std::function<std::string(const SizeTable&)>& write) {
  const std::string text = WriteParsed("size table", table, write);
  const SizeTable again =
      ParseWritten<SizeTable>("size table", text, text, [](const std::string& written) {
        return ParseSizeTable(written, "fuzz");
      });
  CompareSizeRanges(RoundTrip("size table", text), table, again);
}

void CheckLabelsRoundTrip(const std::vector<RecordingFrame>& frames,
                          const FrameLabels& labels,
                          const std::function<std::string(const FrameLabels&)>& write) {
  const std::string text = WriteParsed("labels", labels, write);
  const FrameLabels again =
      ParseWritten<FrameLabels>("labels", text, text, [&frames](const std::string& written) {
        return ParseLabels(written, "fuzz", frames);
      });
  const RoundTrip trip("labels", text);
  trip.Same(again.size() == labels.size(), "the number of frames");
  for (size_t f = 0; f < labels.size(); ++f) {
    const std::string frame = "frame " + std::to_string(f);
    trip.Same(again[f].size() == labels[f].size(), "the number of objects of " + frame);
    for (size_t i = 0; i < labels[f].size(); ++i) {
      const LabelledObject& a = labels[f][i];
      const LabelledObject& b = again[f][i];
      const std::string object = frame + " object " + std::to_string(i);
      trip.Same(a.class_name == b.class_name, object + " class");
      trip.Same(a.box_rgb == b.box_rgb, object + " box_rgb");
      trip.Same(a.object == b.object, object + " object id");
      trip.Same(a.box_vehicle.has_value() == b.box_vehicle.has_value() &&
                    (!a.box_vehicle || (a.box_vehicle->min == b.box_vehicle->min &&
                                        a.box_vehicle->max == b.box_vehicle->max)),
                object + " box_vehicle");
    }
  }
}

void CheckModelBundleRoundTrip(
    const ModelBundle& bundle,
    const std::function<SerializedModelBundle(const ModelBundle&)>& write) {
  const SerializedModelBundle again = WriteParsed("model bundle", bundle, write);
  const ModelBundle copy = ParseWritten<ModelBundle>(
      "model bundle", again, again.manifest, [](const SerializedModelBundle& written) {
        return ParseModelBundle(written.manifest, written.weights, "fuzz");
      });
  const RoundTrip trip("model bundle", again.manifest);
  const LinearClassifier& a = bundle.classifier;
  const LinearClassifier& b = copy.classifier;
  trip.Same(a.class_names() == b.class_names(), "class names");
  trip.Same(a.scheme() == b.scheme() && a.dimension() == b.dimension(), "scheme/dimension");
  trip.Same(a.normalizer() == b.normalizer(), "normalisation");
  trip.Same(a.weights() == b.weights() && a.bias() == b.bias(), "weights/bias");
  trip.Same(a.has_probabilities() == b.has_probabilities(), "probabilities");
  trip.Same(copy.feature == bundle.feature, "feature identity");
  trip.Same(copy.feature_engine == bundle.feature_engine, "feature engine");
  trip.Same(copy.feature_int8.has_value() == bundle.feature_int8.has_value() &&
                (!copy.feature_int8 ||
                 CanonicalText(*copy.feature_int8) == CanonicalText(*bundle.feature_int8)),
            "int8 calibration");
  CompareSizeRanges(trip, bundle.size_table, copy.size_table);
  trip.Same(copy.training == bundle.training, "training record");
}

}  // namespace woc::fuzz
