// Manifests: the list of public images a dataset is built from, one JSON object per line
// (JSON Lines). Documented with its JSON Schema in manifests/README.md and
// manifests/manifest.schema.json.
//
//   {"id": "imagenet-n03384352_1042", "class": "forklift", "source": "imagenet",
//    "url": "http://farm1.static.flickr.com/...jpg", "boxes": [[12, 40, 380, 300]],
//    "license": "ImageNet terms of access (research, non-commercial)",
//    "attribution": "ImageNet synset n03384352"}
//
// Every record names exactly one place to get the image: `url` (http, https or file), `path`
// (a local file, relative to the manifest's folder unless absolute), or `archive` + `member`
// (a member of a local tar file).
#pragma once

#include <array>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "woc/runtime/base/names.h"  // IsSafeName: the rule for ids and class names.

namespace woc {

// Where an image comes from: the paper's three public sources (ImageNet, the INRIA person
// dataset, Bing image search), a local file or archive, or kWeb: an image at a public web
// address that is none of the paper's sources (e.g. a dataset export published on GitHub).
enum class ImageSource { kImageNet, kInria, kBing, kLocal, kWeb };

// "imagenet", "inria", "bing", "local", "web".
std::string_view ToString(ImageSource source);
// Throws InputError listing the valid names.
ImageSource ParseImageSource(std::string_view text);

// A box in image pixels: x_min, y_min inclusive, x_max, y_max exclusive, 0-based.
struct PixelBox {
  int x_min = 0;
  int y_min = 0;
  int x_max = 0;
  int y_max = 0;

  int width() const { return x_max - x_min; }
  int height() const { return y_max - y_min; }
  bool operator==(const PixelBox& other) const = default;
};

struct ManifestRecord {
  std::string id;          // Unique, [A-Za-z0-9._-], 1-128 characters, not starting with '.'.
  std::string class_name;  // e.g. "forklift".
  ImageSource source = ImageSource::kLocal;
  std::string url;         // Where to download it (http, https, file).
  std::string path;        // Or a local file.
  std::string archive;     // Or a member of a local tar archive...
  std::string member;      // ...with this name.
  std::vector<PixelBox> boxes;  // Crop boxes; empty = the whole image.
  std::string split;       // "train", "test", "validation" or "" (the builder decides).
  std::string sha256;      // Content hash once known (64 hex digits) or "".
  std::string license;     // What is known of the image's licence.
  std::string attribution; // Author, page or dataset to credit.
  bool rejected = false;   // A person rejected it on review...
  std::string reject_reason;  // ...for this reason.
  int line = 0;            // Line in the manifest it was read from (0 when made in memory).
};

// Parses one manifest line. `source` and `line` name it in errors. Throws InputError for
// malformed JSON, unknown keys, missing or wrong-typed fields, unsafe ids, bad boxes, URLs with
// a scheme other than http, https or file, and records naming no place or more than one.
ManifestRecord ParseManifestRecord(std::string_view json_line, const std::string& source,
                                   int line);

// The record as one line of JSON (no newline); fields left empty are omitted.
std::string FormatManifestRecord(const ManifestRecord& record);

struct Manifest {
  std::filesystem::path path;  // File it was read from.
  std::vector<ManifestRecord> records;
};

// Reads a JSON Lines manifest: blank lines and lines starting with '#' are skipped. Throws
// InputError naming the file and line for the first bad record, and for an id used twice.
Manifest ReadManifest(const std::filesystem::path& path);

// Writes records as JSON Lines, atomically.
void WriteManifest(const std::filesystem::path& path, const std::vector<ManifestRecord>& records);

// What `woc dataset check` reports about a manifest that parsed.
struct ManifestCheckSummary {
  size_t records = 0;
  size_t rejected = 0;
  std::vector<std::pair<std::string, size_t>> records_per_class;   // In first-seen order.
  std::vector<std::pair<std::string, size_t>> records_per_source;  // In first-seen order.
  size_t without_license = 0;
  size_t without_sha256 = 0;
};

ManifestCheckSummary SummarizeManifest(const Manifest& manifest);

}  // namespace woc
