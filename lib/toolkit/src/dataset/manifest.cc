#include "woc/toolkit/dataset/manifest.h"

#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <type_traits>

#include "woc/internal/json_object_reader.h"
#include "woc/runtime/base/error.h"
#include "woc/runtime/base/file_reading.h"
#include "woc/runtime/base/json_input.h"
#include "woc/runtime/base/sha256.h"
#include "woc/toolkit/support/atomic_file.h"

namespace woc {
namespace {

// One record's object, read through ObjectReader (typed values, no key but these) with errors
// worded as the manifest's always were: "<file>:<line>: record '<id>': '<key>': <reason>".
class RecordReader {
 public:
  RecordReader(const nlohmann::json& object, const ErrorContext& where)
      : where(where), reader_(Open(object, where)) {}

  // The string `key`, "" when absent.
  std::string String(const char* key) const {
    return Read([&] { return reader_.String(key, false); });
  }
  // The boolean `key`, false when absent.
  bool Boolean(const char* key) const {
    return reader_.Has(key) && Read([&] { return reader_.Boolean(key); });
  }
  // The array `key`, nullptr when absent.
  const nlohmann::json* Array(const char* key) const {
    return reader_.Has(key) ? &Read([&]() -> const nlohmann::json& { return reader_.Array(key); })
                            : nullptr;
  }

  ErrorContext where;  // The file and line, and once the id is known, the record.

 private:
  static internal::ObjectReader Open(const nlohmann::json& object, const ErrorContext& where) {
    static const std::vector<std::string> kKeys = {"id",
                                                   "class",
                                                   "source",
                                                   "url",
                                                   "path",
                                                   "archive",
                                                   "member",
                                                   "boxes",
                                                   "split",
                                                   "sha256",
                                                   "license",
                                                   "attribution",
                                                   "rejected",
                                                   "reject_reason"};
    if (!object.is_object()) {
      throw InputError(ExpectedFound("a JSON object", object.type_name()), where);
    }
    try {
      return internal::ObjectReader(object, where, kKeys);
    } catch (const InputError& error) {  // The one error a closed reader of an object gives.
      std::string valid;
      for (const std::string& key : kKeys) valid += (valid.empty() ? "" : ", ") + key;
      throw InputError("unknown key '" + error.context().record + "' (valid keys: " + valid + ")",
                       where);
    }
  }

  template <class Get>
  std::invoke_result_t<Get> Read(Get&& get) const {
    try {
      return get();
    } catch (const InputError& error) {
      throw InputError("'" + error.context().record + "': " + error.reason(), where);
    }
  }

  internal::ObjectReader reader_;
};

PixelBox ParseBox(const nlohmann::json& value, size_t index, const ErrorContext& where) {
  const std::string name = "boxes[" + std::to_string(index) + "]";
  if (!value.is_array() || value.size() != 4) {
    throw InputError(name + ": " + ExpectedFound("[x_min, y_min, x_max, y_max]", DescribeJson(value)),
                     where);
  }
  int coordinates[4];
  for (int i = 0; i < 4; ++i) {
    if (!value[i].is_number_integer()) {
      throw InputError(name + ": " + ExpectedFound("integer pixel coordinates", DescribeJson(value)),
                       where);
    }
    const int64_t coordinate = value[i].get<int64_t>();
    if (coordinate < 0 || coordinate > 1'000'000) {
      throw InputError(name + ": " + ExpectedFound("coordinates in 0..1000000", DescribeJson(value)),
                       where);
    }
    coordinates[i] = static_cast<int>(coordinate);
  }
  const PixelBox box{coordinates[0], coordinates[1], coordinates[2], coordinates[3]};
  if (box.width() <= 0 || box.height() <= 0) {
    throw InputError(name + ": " + ExpectedFound("x_min < x_max and y_min < y_max", DescribeJson(value)),
                     where);
  }
  return box;
}

void CheckUrl(const std::string& url, const ErrorContext& where) {
  const auto colon = url.find("://");
  const std::string scheme = colon == std::string::npos ? "" : url.substr(0, colon);
  if (scheme != "http" && scheme != "https" && scheme != "file") {
    throw InputError("'url': " + ExpectedFound("an http, https or file URL", "'" + url + "'"),
                     where);
  }
  if (colon + 3 >= url.size()) throw InputError("'url' has nothing after the scheme", where);
}

}  // namespace

std::string_view ToString(ImageSource source) {
  switch (source) {
    case ImageSource::kImageNet:
      return "imagenet";
    case ImageSource::kInria:
      return "inria";
    case ImageSource::kBing:
      return "bing";
    case ImageSource::kLocal:
      return "local";
    case ImageSource::kWeb:
      return "web";
  }
  return "unknown";
}

ImageSource ParseImageSource(std::string_view text) {
  constexpr ImageSource kAll[] = {ImageSource::kImageNet, ImageSource::kInria, ImageSource::kBing,
                                  ImageSource::kLocal, ImageSource::kWeb};
  for (const ImageSource source : kAll) {
    if (ToString(source) == text) return source;
  }
  throw InputError(ExpectedFound("a source of imagenet, inria, bing, local or web",
                                 "'" + std::string(text) + "'"));
}

ManifestRecord ParseManifestRecord(std::string_view json_line, const std::string& source,
                                   int line) {
  const nlohmann::json object = ParseJson(json_line, ErrorContext(source, line));
  RecordReader fields(object, ErrorContext(source, line));
  ErrorContext& where = fields.where;

  ManifestRecord record;
  record.line = line;
  record.id = fields.String("id");
  if (!IsSafeName(record.id)) {
    throw InputError("'id': " + ExpectedFound("1-128 characters of A-Z a-z 0-9 . _ - not "
                                              "starting with '.'",
                                              "'" + record.id + "'"),
                     where);
  }
  where.record = "record '" + record.id + "'";
  record.class_name = fields.String("class");
  if (record.class_name.empty()) throw InputError("'class' is missing or empty", where);
  if (!IsSafeName(record.class_name)) {
    throw InputError("'class': " + ExpectedFound("a name of A-Z a-z 0-9 . _ -",
                                                 "'" + record.class_name + "'"),
                     where);
  }
  const std::string source_name = fields.String("source");
  try {
    record.source = ParseImageSource(source_name);
  } catch (const InputError& error) {
    throw InputError("'source': " + error.reason(), where);
  }

  record.url = fields.String("url");
  record.path = fields.String("path");
  record.archive = fields.String("archive");
  record.member = fields.String("member");
  const int places = !record.url.empty() + !record.path.empty() + !record.archive.empty();
  if (places != 1) {
    throw InputError(ExpectedFound("exactly one of 'url', 'path' or 'archive'",
                                   std::to_string(places)),
                     where);
  }
  if (!record.url.empty()) CheckUrl(record.url, where);
  if (!record.archive.empty() && record.member.empty()) {
    throw InputError("'archive' needs a 'member'", where);
  }
  if (record.archive.empty() && !record.member.empty()) {
    throw InputError("'member' without an 'archive'", where);
  }

  if (const nlohmann::json* boxes = fields.Array("boxes")) {
    for (size_t i = 0; i < boxes->size(); ++i) {
      record.boxes.push_back(ParseBox((*boxes)[i], i, where));
    }
  }
  record.split = fields.String("split");
  if (!record.split.empty() && record.split != "train" && record.split != "test" &&
      record.split != "validation") {
    throw InputError("'split': " + ExpectedFound("train, test or validation",
                                                 "'" + record.split + "'"),
                     where);
  }
  record.sha256 = fields.String("sha256");
  if (!record.sha256.empty() && !IsSha256Hex(record.sha256)) {
    throw InputError("'sha256': " + ExpectedFound("64 hex digits", "'" + record.sha256 + "'"),
                     where);
  }
  record.license = fields.String("license");
  record.attribution = fields.String("attribution");
  record.rejected = fields.Boolean("rejected");
  record.reject_reason = fields.String("reject_reason");
  if (!record.rejected && !record.reject_reason.empty()) {
    throw InputError("'reject_reason' given but 'rejected' is not true", where);
  }
  return record;
}

std::string FormatManifestRecord(const ManifestRecord& record) {
  nlohmann::ordered_json object;
  object["id"] = record.id;
  object["class"] = record.class_name;
  object["source"] = ToString(record.source);
  const auto put = [&object](const char* key, const std::string& value) {
    if (!value.empty()) object[key] = value;
  };
  put("url", record.url);
  put("path", record.path);
  put("archive", record.archive);
  put("member", record.member);
  if (!record.boxes.empty()) {
    nlohmann::ordered_json boxes = nlohmann::ordered_json::array();
    for (const PixelBox& box : record.boxes) {
      boxes.push_back({box.x_min, box.y_min, box.x_max, box.y_max});
    }
    object["boxes"] = boxes;
  }
  put("split", record.split);
  put("sha256", record.sha256);
  put("license", record.license);
  put("attribution", record.attribution);
  if (record.rejected) object["rejected"] = true;
  put("reject_reason", record.reject_reason);
  return object.dump();
}

Manifest ReadManifest(const std::filesystem::path& path) {
  LineReader in(path);  // Streamed: memory is one line, whatever the file holds.
  Manifest manifest;
  manifest.path = path;
  std::map<std::string, int> first_line_of_id;
  std::string text;
  int line = 0;
  while (in.Next(text)) {
    line = static_cast<int>(in.line_number());
    const auto start = text.find_first_not_of(" \t");
    if (start == std::string::npos || text[start] == '#') continue;
    ManifestRecord record = ParseManifestRecord(text, path.string(), line);
    const auto [it, inserted] = first_line_of_id.emplace(record.id, line);
    if (!inserted) {
      throw InputError("id '" + record.id + "' is used again (first on line " +
                           std::to_string(it->second) + ")",
                       {path.string(), line});
    }
    manifest.records.push_back(std::move(record));
  }
  return manifest;
}

void WriteManifest(const std::filesystem::path& path, const std::vector<ManifestRecord>& records) {
  std::string content;
  for (const ManifestRecord& record : records) content += FormatManifestRecord(record) + "\n";
  WriteFileAtomically(path, content);
}

ManifestCheckSummary SummarizeManifest(const Manifest& manifest) {
  ManifestCheckSummary summary;
  const auto count = [](std::vector<std::pair<std::string, size_t>>& counts,
                        const std::string& key) {
    for (auto& [name, n] : counts) {
      if (name == key) {
        ++n;
        return;
      }
    }
    counts.emplace_back(key, 1);
  };
  for (const ManifestRecord& record : manifest.records) {
    ++summary.records;
    if (record.rejected) ++summary.rejected;
    count(summary.records_per_class, record.class_name);
    count(summary.records_per_source, std::string(ToString(record.source)));
    if (record.license.empty()) ++summary.without_license;
    if (record.sha256.empty()) ++summary.without_sha256;
  }
  return summary;
}

}  // namespace woc
