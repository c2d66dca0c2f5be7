// Entry points shared by the libFuzzer targets (tests/fuzz/*_fuzzer.cc, built with clang by
// scripts/fuzz.sh) and the mutation property test that ctest runs with any compiler. Each one
// feeds bytes to a parser and accepts only two outcomes: a result, or woc::InputError. Anything
// else (another exception, a crash, a sanitizer report) is a bug. Where a parser has a writer,
// what parses must also survive a write and a second parse: only the first parse of fuzz input
// may be refused, so any exception from the second one, or a value that changed, fails loudly
// with InternalError (which a fuzzer reports as a crash).
//
// Seed inputs are in tests/fuzz/corpus/<target>/, <target> being the name in the comment.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "woc/runtime/classification/model_bundle.h"
#include "woc/runtime/geometry/camera.h"
#include "woc/runtime/perception/size_filter.h"
#include "woc/toolkit/dataset/manifest.h"
#include "woc/toolkit/detection/recording.h"

namespace woc::fuzz {

void FuzzManifestRecord(const uint8_t* data, size_t size);   // manifest: one manifest line.
void FuzzInriaAnnotation(const uint8_t* data, size_t size);  // inria: an INRIA annotation.
void FuzzVocAnnotation(const uint8_t* data, size_t size);    // voc: a VOC XML annotation.
void FuzzBingResponse(const uint8_t* data, size_t size);     // bing: a Bing search response.

// dataset_index: the text of a dataset's index.jsonl (ParseDatasetIndex).
void FuzzDatasetIndex(const uint8_t* data, size_t size);
// csv: a CSV file with a header row, such as a groups file (ParseCsv). What parses is written
// back with FormatCsvRecord, and must parse again to the same header and rows.
void FuzzCsv(const uint8_t* data, size_t size);
// model_description: a models/<name>.json (ParseModelDescription).
void FuzzModelDescription(const uint8_t* data, size_t size);
// calibration: a recording's calibration.json (ParseCalibration).
void FuzzCalibration(const uint8_t* data, size_t size);
// labels: a recording's labels.json (ParseLabels) for the frames whose RGB images are
// rgb/0001.png, rgb/0002.png and rgb/0003.png.
void FuzzRecordingLabels(const uint8_t* data, size_t size);
// recording_lists: the same bytes as rgb.txt / depth.txt (ParseTimestampList), as
// groundtruth.txt (ParseTrajectory) and as associations.txt (ParseAssociations).
void FuzzRecordingLists(const uint8_t* data, size_t size);
// size_table: a size table JSON file (ParseSizeTable).
void FuzzSizeTable(const uint8_t* data, size_t size);
// model_bundle: a bundle's manifest.json followed directly by its weights.bin (split where the
// weights' magic "WOCLINW" first appears; no magic = no weights). Parsed as given, then once
// more with the manifest's weights.sha256 and weights.bytes set to match the weights, so that
// mutated weights get past the digest check into the decoder.
void FuzzModelBundle(const uint8_t* data, size_t size);
// rejects: a dataset rejects file (ParseRejects).
void FuzzRejects(const uint8_t* data, size_t size);
// url_map: the download cache's urls.jsonl (DownloadCache::ParseUrlMap, which skips bad lines
// and must never throw at all).
void FuzzDownloadCacheIndex(const uint8_t* data, size_t size);
// image_header: an image file's bytes (ProbeImageWithin and DecodeImageWithin with a small
// pixel limit, which must never throw): nothing the probe refuses decodes, and whatever decodes
// is within the limit, so no header can make a reader decode more pixels than it allows.
void FuzzImageHeader(const uint8_t* data, size_t size);

// The round-trip checks the entries above run on what they parsed, with woc's writer passed in
// (FormatManifestRecord, Calibration::ToJson().dump(), SizeTable::ToJson().dump(), LabelsToJson
// for `frames`, SerializeModelBundle). Each writes the value with `write`, parses the result
// again and compares every field the format carries. Throws InternalError naming the format
// when the writer or the second parse throws anything (with its message and the start of the
// text) or when a field differs; tests pass a broken writer to see that it is caught.
void CheckManifestRecordRoundTrip(const ManifestRecord& record,
                                  const std::function<std::string(const ManifestRecord&)>& write);
void CheckCalibrationRoundTrip(const Calibration& calibration,
                               const std::function<std::string(const Calibration&)>& write);
void CheckSizeTableRoundTrip(const SizeTable& table,
                             const std::function<std::string(const SizeTable&)>& write);
using FrameLabels = std::vector<std::vector<LabelledObject>>;
void CheckLabelsRoundTrip(const std::vector<RecordingFrame>& frames,
                          const FrameLabels& labels,
                          const std::function<std::string(const FrameLabels&)>& write);
void CheckModelBundleRoundTrip(
    const ModelBundle& bundle,
    const std::function<SerializedModelBundle(const ModelBundle&)>& write);

}  // namespace woc::fuzz
