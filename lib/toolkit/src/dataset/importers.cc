#include "woc/toolkit/dataset/importers.h"

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <pugixml.hpp>
#include <set>
#include <sstream>

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/json_input.h"
#include "woc/runtime/base/names.h"
#include "woc/runtime/base/sha256.h"
#include "woc/toolkit/support/atomic_file.h"
#include "woc/toolkit/support/tar_reader.h"

namespace woc {
namespace {

bool HasImageExtension(const std::filesystem::path& path) {
  std::string extension = path.extension().string();
  std::transform(extension.begin(), extension.end(), extension.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  static const std::set<std::string> kExtensions = {".jpg", ".jpeg", ".png", ".bmp",
                                                     ".ppm", ".pgm",  ".tif", ".tiff", ".webp"};
  return kExtensions.count(extension) > 0;
}

constexpr const char* kNotUtf8Reason =
    "file name is not valid UTF-8, which a manifest cannot hold: rename the file";

// Input text as messages quote it: a short, printable JSON string, whatever bytes it holds.
std::string Quoted(std::string_view text, size_t max_chars = 60) {
  return DescribeJson(nlohmann::json(std::string(text.substr(0, 4 * max_chars))), max_chars);
}

// Also for files not written yet: equivalent() needs both to exist, the resolved names do not.
bool IsSameFile(const std::filesystem::path& a, const std::filesystem::path& b) {
  std::error_code error;
  if (std::filesystem::equivalent(a, b, error)) return true;
  const std::filesystem::path real_a = std::filesystem::weakly_canonical(a, error);
  if (error) return false;
  const std::filesystem::path real_b = std::filesystem::weakly_canonical(b, error);
  return !error && real_a == real_b;
}

std::string Location(const std::filesystem::path& file, int line) {
  return file.string() + ":" + std::to_string(line);
}

std::string Trim(std::string_view text) {
  const auto start = text.find_first_not_of(" \t\r\n");
  if (start == std::string_view::npos) return "";
  const auto end = text.find_last_not_of(" \t\r\n");
  return std::string(text.substr(start, end - start + 1));
}

bool IsHttpUrl(std::string_view url) {
  return url.rfind("http://", 0) == 0 || url.rfind("https://", 0) == 0;
}

// Parses a decimal integer that must fill all of `text`.
bool ParseInt(std::string_view text, int* value) {
  const std::string trimmed = Trim(text);
  if (trimmed.empty() || trimmed.size() > 9) return false;
  size_t i = trimmed[0] == '-' ? 1 : 0;
  if (i == trimmed.size()) return false;
  for (size_t k = i; k < trimmed.size(); ++k) {
    if (trimmed[k] < '0' || trimmed[k] > '9') return false;
  }
  *value = std::stoi(trimmed);
  return true;
}

int VocInt(const pugi::xml_node& node, const char* child, const std::string& source,
           const std::string& element) {
  const pugi::xml_node value_node = node.child(child);
  int value = 0;
  if (!value_node || !ParseInt(value_node.child_value(), &value)) {
    throw InputError(element + "/" + child + ": " +
                         ExpectedFound("an integer", Quoted(value_node.child_value())),
                     {source});
  }
  return value;
}

// INRIA's "(261, 109) - (511, 705)".
bool ParseCornerPair(std::string_view text, int corners[4]) {
  const std::string copy(text);
  char trailing = 0;
  const int matched = std::sscanf(copy.c_str(), " (%d , %d ) - (%d , %d ) %c", &corners[0],
                                  &corners[1], &corners[2], &corners[3], &trailing);
  return matched == 4;
}

std::string QuotedValue(std::string_view text) {
  const auto open = text.find('"');
  const auto close = text.rfind('"');
  if (open == std::string_view::npos || close == open) return "";
  return std::string(text.substr(open + 1, close - open - 1));
}

// A record id unique within an import: a collision gets a numeric suffix.
std::string UniqueId(const std::string& base, std::set<std::string>* used) {
  std::string id = base;
  for (int n = 2; !used->insert(id).second; ++n) id = base + "-" + std::to_string(n);
  return id;
}

std::filesystem::path FindVocFile(const std::filesystem::path& boxes_dir, const std::string& wnid,
                                  const std::string& image_name) {
  if (boxes_dir.empty()) return {};
  for (const std::filesystem::path& candidate :
       {boxes_dir / wnid / (image_name + ".xml"), boxes_dir / (image_name + ".xml")}) {
    if (std::filesystem::is_regular_file(candidate)) return candidate;
  }
  return {};
}

// Adds the boxes of `image_name` (ImageNet's WNID_N) from its VOC file, if any. Returns false and
// records a skip when the file exists but is broken.
bool AttachImageNetBoxes(const ImageNetImportOptions& options, const std::string& wnid,
                         const std::string& image_name, ManifestRecord* record,
                         std::vector<ImportSkip>* skipped) {
  const std::filesystem::path voc = FindVocFile(options.boxes_dir, wnid, image_name);
  if (voc.empty()) return true;
  try {
    const VocAnnotation annotation =
        ParseVocAnnotation(ReadFile(voc, kMaxSettingsFileBytes), voc.string());
    for (const VocObject& object : annotation.objects) record->boxes.push_back(object.box);
  } catch (const Error& error) {
    skipped->push_back({voc.string(), error.reason()});
    return false;
  }
  return true;
}

// Completes an ImageNet record whose id and location the importer has set (class, source,
// licence, attribution, boxes) and adds it to `result`; a record whose boxes file is broken, or
// that has no boxes where only boxed images are wanted, is left out.
void AddImageNetRecord(ManifestRecord record,
                       const ImageNetImportOptions& options,
                       const std::string& wnid,
                       const std::string& image_name,
                       ImportResult& result) {
  record.class_name = options.class_name;
  record.source = ImageSource::kImageNet;
  record.license = options.license;
  record.attribution = "ImageNet synset " + wnid + ", image " + image_name;
  if (!AttachImageNetBoxes(options, wnid, image_name, &record, &result.skipped)) return;
  if (options.boxes_only && record.boxes.empty()) return;
  result.records.push_back(std::move(record));
}

bool WnidWanted(const ImageNetImportOptions& options, const std::string& wnid) {
  return options.wnids.empty() ||
         std::find(options.wnids.begin(), options.wnids.end(), wnid) != options.wnids.end();
}

// Splits "n03384352_1042" into the WNID and checks the form.
bool SplitImageNetName(const std::string& name, std::string* wnid) {
  const auto underscore = name.find('_');
  if (underscore == std::string::npos || underscore < 2 || name[0] != 'n') return false;
  for (size_t i = 1; i < underscore; ++i) {
    if (name[i] < '0' || name[i] > '9') return false;
  }
  *wnid = name.substr(0, underscore);
  return IsSafeName(name);
}

}  // namespace

void ImportResult::Append(ImportResult other) {
  records.insert(records.end(), std::make_move_iterator(other.records.begin()),
                 std::make_move_iterator(other.records.end()));
  skipped.insert(skipped.end(), std::make_move_iterator(other.skipped.begin()),
                 std::make_move_iterator(other.skipped.end()));
}

std::string SanitizeIdPart(std::string_view text) {
  std::string id;
  for (const char c : text) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                    c == '.' || c == '_' || c == '-';
    id.push_back(ok ? c : '_');
  }
  while (!id.empty() && id.front() == '.') id.erase(id.begin());
  if (id.size() > 80) id = id.substr(0, 60) + "-" + Sha256Hex(text).substr(0, 16);
  if (id.empty()) id = Sha256Hex(text).substr(0, 16);
  return id;
}

VocAnnotation ParseVocAnnotation(std::string_view xml, const std::string& source) {
  pugi::xml_document document;
  const pugi::xml_parse_result parsed = document.load_buffer(xml.data(), xml.size());
  if (!parsed) {
    throw InputError("not valid XML at byte " + std::to_string(parsed.offset) + ": " +
                         parsed.description(),
                     {source});
  }
  const pugi::xml_node root = document.child("annotation");
  if (!root) throw InputError(ExpectedFound("an <annotation> element", "none"), {source});
  VocAnnotation annotation;
  annotation.filename = Trim(root.child_value("filename"));
  if (const pugi::xml_node size = root.child("size")) {
    annotation.width = VocInt(size, "width", source, "size");
    annotation.height = VocInt(size, "height", source, "size");
    if (annotation.width < 0 || annotation.height < 0) {
      throw InputError("size: negative image size", {source});
    }
  }
  int index = 0;
  for (const pugi::xml_node object : root.children("object")) {
    const std::string element = "object[" + std::to_string(index++) + "]";
    const pugi::xml_node box = object.child("bndbox");
    if (!box) throw InputError(element + ": " + ExpectedFound("a <bndbox>", "none"), {source});
    const int x_min = VocInt(box, "xmin", source, element + "/bndbox");
    const int y_min = VocInt(box, "ymin", source, element + "/bndbox");
    const int x_max = VocInt(box, "xmax", source, element + "/bndbox");
    const int y_max = VocInt(box, "ymax", source, element + "/bndbox");
    // VOC corners are 1-based and inclusive.
    PixelBox pixel_box{std::max(0, x_min - 1), std::max(0, y_min - 1), x_max, y_max};
    if (annotation.width > 0) pixel_box.x_max = std::min(pixel_box.x_max, annotation.width);
    if (annotation.height > 0) pixel_box.y_max = std::min(pixel_box.y_max, annotation.height);
    if (pixel_box.width() <= 0 || pixel_box.height() <= 0) {
      throw InputError(element + ": empty box (" + std::to_string(x_min) + ", " +
                           std::to_string(y_min) + ") - (" + std::to_string(x_max) + ", " +
                           std::to_string(y_max) + ")",
                       {source});
    }
    annotation.objects.push_back({Trim(object.child_value("name")), pixel_box});
  }
  return annotation;
}

InriaAnnotation ParseInriaAnnotation(std::string_view text, const std::string& source) {
  InriaAnnotation annotation;
  std::istringstream lines{std::string(text)};
  std::string line;
  int line_number = 0;
  bool saw_header = false;
  while (std::getline(lines, line)) {
    ++line_number;
    const std::string trimmed = Trim(line);
    if (trimmed.empty()) continue;
    if (trimmed[0] == '#') {
      if (trimmed.find("PASCAL Annotation") != std::string::npos) saw_header = true;
      continue;
    }
    const auto colon = trimmed.find(" : ");
    if (colon == std::string::npos) continue;  // Lines without values carry nothing we use.
    const std::string key = trimmed.substr(0, colon);
    const std::string value = trimmed.substr(colon + 3);
    const ErrorContext where(source, line_number);
    if (key == "Image filename") {
      annotation.image_filename = QuotedValue(value);
      if (annotation.image_filename.empty()) {
        throw InputError(ExpectedFound("a quoted file name", Quoted(value)), where);
      }
    } else if (key.rfind("Image size", 0) == 0) {
      int channels = 0;
      char trailing = 0;
      if (std::sscanf(value.c_str(), " %d x %d x %d %c", &annotation.width, &annotation.height,
                      &channels, &trailing) != 3 ||
          annotation.width <= 0 || annotation.height <= 0) {
        throw InputError(ExpectedFound("'W x H x C' with positive sizes", Quoted(value)), where);
      }
    } else if (key.rfind("Bounding box for object", 0) == 0) {
      int corners[4];
      if (!ParseCornerPair(value, corners)) {
        throw InputError(ExpectedFound("'(Xmin, Ymin) - (Xmax, Ymax)'", Quoted(value)), where);
      }
      // INRIA corners are 0-based and inclusive.
      PixelBox box{std::max(0, corners[0]), std::max(0, corners[1]), corners[2] + 1,
                   corners[3] + 1};
      if (annotation.width > 0) box.x_max = std::min(box.x_max, annotation.width);
      if (annotation.height > 0) box.y_max = std::min(box.y_max, annotation.height);
      if (box.width() <= 0 || box.height() <= 0) {
        throw InputError("empty box " + Quoted(value), where);
      }
      annotation.boxes.push_back(box);
    }
  }
  if (!saw_header) {
    throw InputError(ExpectedFound("a '# PASCAL Annotation' header", "none"), {source});
  }
  if (annotation.image_filename.empty()) {
    throw InputError(ExpectedFound("an 'Image filename' line", "none"), {source});
  }
  return annotation;
}

std::vector<BingImage> ParseBingResponse(std::string_view json, const std::string& source,
                                         std::vector<ImportSkip>* skipped) {
  nlohmann::json document = ParseJson(json, {source});
  if (!document.is_object() || !document.contains("value") || !document["value"].is_array()) {
    throw InputError(ExpectedFound("a Bing Image Search response with a \"value\" list",
                                   document.is_object() ? "an object without it"
                                                        : document.type_name()),
                     {source});
  }
  std::vector<BingImage> images;
  const nlohmann::json& values = document["value"];
  for (size_t i = 0; i < values.size(); ++i) {
    const std::string where = source + ": value[" + std::to_string(i) + "]";
    const nlohmann::json& entry = values[i];
    const auto text = [&entry](const char* key) {
      return entry.is_object() && entry.contains(key) && entry[key].is_string()
                 ? entry[key].get<std::string>()
                 : std::string();
    };
    const auto number = [&entry](const char* key) {
      return entry.is_object() && entry.contains(key) && entry[key].is_number_integer()
                 ? static_cast<int>(std::clamp<int64_t>(entry[key].get<int64_t>(), 0, 1 << 30))
                 : 0;
    };
    BingImage image{text("contentUrl"), text("hostPageUrl"), text("encodingFormat"),
                    number("width"),    number("height"),    text("imageId"),
                    text("name")};
    if (!entry.is_object()) {
      if (skipped) skipped->push_back({where, "not an object"});
      continue;
    }
    if (!IsHttpUrl(image.content_url)) {
      if (skipped) {
        skipped->push_back({where, image.content_url.empty()
                                       ? "no contentUrl"
                                       : "contentUrl is not http(s): " + Quoted(image.content_url)});
      }
      continue;
    }
    images.push_back(std::move(image));
  }
  return images;
}

ImportResult ImportImageNetUrls(const std::filesystem::path& url_list,
                                const ImageNetImportOptions& options) {
  LineReader in(url_list);  // Streamed: memory is one line.
  ImportResult result;
  std::set<std::string> used_ids;
  std::string line;
  int line_number = 0;
  while (in.Next(line)) {
    ++line_number;
    const std::string trimmed = Trim(line);
    if (trimmed.empty() || trimmed[0] == '#') continue;
    const auto gap = trimmed.find_first_of(" \t");
    if (gap == std::string::npos) {
      result.skipped.push_back({Location(url_list, line_number), "expected 'WNID_N<TAB>URL'"});
      continue;
    }
    const std::string name = trimmed.substr(0, gap);
    const std::string url = Trim(trimmed.substr(gap));
    std::string wnid;
    if (!SplitImageNetName(name, &wnid)) {
      result.skipped.push_back(
          {Location(url_list, line_number), "not an ImageNet image name: " + Quoted(name)});
      continue;
    }
    if (!WnidWanted(options, wnid)) continue;
    if (!IsHttpUrl(url)) {
      result.skipped.push_back(
          {Location(url_list, line_number), "not an http(s) URL: " + Quoted(url)});
      continue;
    }
    ManifestRecord record;
    record.id = "imagenet-" + name;
    if (!used_ids.insert(record.id).second) {
      result.skipped.push_back({Location(url_list, line_number), "image listed again: " + name});
      continue;
    }
    record.url = url;
    AddImageNetRecord(std::move(record), options, wnid, name, result);
  }
  return result;
}

ImportResult ImportImageNetLocal(const std::filesystem::path& folder_or_tar,
                                 const ImageNetImportOptions& options) {
  ImportResult result;
  const bool is_tar = std::filesystem::is_regular_file(folder_or_tar);
  std::vector<std::string> names;
  if (is_tar) {
    const TarIndex archive(folder_or_tar);
    for (const TarMember& member : archive.members()) names.push_back(member.name);
  } else if (std::filesystem::is_directory(folder_or_tar)) {
    for (const auto& entry : std::filesystem::recursive_directory_iterator(folder_or_tar)) {
      if (entry.is_regular_file()) {
        names.push_back(std::filesystem::relative(entry.path(), folder_or_tar).string());
      }
    }
    std::sort(names.begin(), names.end());
  } else {
    throw IoError("not a folder or tar file", {folder_or_tar.string()});
  }
  std::set<std::string> used_ids;
  for (const std::string& member : names) {
    const std::filesystem::path member_path(member);
    const std::string where = folder_or_tar.string() + ":" + Quoted(member, 120);
    if (!HasImageExtension(member_path)) {
      result.skipped.push_back({where, "not an image file name"});
      continue;
    }
    if (!IsValidUtf8(member)) {
      result.skipped.push_back({where, kNotUtf8Reason});
      continue;
    }
    const std::string name = member_path.stem().string();
    std::string wnid;
    if (!SplitImageNetName(name, &wnid)) {
      result.skipped.push_back({where, "not an ImageNet image name: " + Quoted(name)});
      continue;
    }
    if (!WnidWanted(options, wnid)) continue;
    ManifestRecord record;
    record.id = UniqueId("imagenet-" + name, &used_ids);
    if (is_tar) {
      record.archive = std::filesystem::absolute(folder_or_tar).string();
      record.member = member;
    } else {
      record.path = std::filesystem::absolute(folder_or_tar / member_path).string();
    }
    AddImageNetRecord(std::move(record), options, wnid, name, result);
  }
  return result;
}

ImportResult ImportInria(const std::filesystem::path& root, const InriaImportOptions& options) {
  if (!std::filesystem::is_directory(root)) {
    throw IoError("not a folder (expected the INRIAPerson dataset root)", {root.string()});
  }
  ImportResult result;
  std::set<std::string> used_ids;
  size_t annotation_folders = 0;
  for (const std::string& split : options.splits) {
    const std::filesystem::path annotations = root / split / "annotations";
    if (!std::filesystem::is_directory(annotations)) {
      result.skipped.push_back({annotations.string(), "no annotations folder"});
      continue;
    }
    ++annotation_folders;
    std::vector<std::filesystem::path> files;
    for (const auto& entry : std::filesystem::directory_iterator(annotations)) {
      if (entry.is_regular_file() && entry.path().extension() == ".txt") files.push_back(entry);
    }
    std::sort(files.begin(), files.end());
    for (const std::filesystem::path& file : files) {
      InriaAnnotation annotation;
      try {
        annotation = ParseInriaAnnotation(ReadFile(file, kMaxSettingsFileBytes), file.string());
      } catch (const InputError& error) {
        result.skipped.push_back({file.string(), error.what()});
        continue;
      }
      const std::filesystem::path image = root / annotation.image_filename;
      if (!std::filesystem::is_regular_file(image)) {
        result.skipped.push_back(
            {file.string(), "image not found: " + Quoted(annotation.image_filename, 120)});
        continue;
      }
      if (annotation.boxes.empty()) {
        result.skipped.push_back({file.string(), "no person boxes"});
        continue;
      }
      ManifestRecord record;
      record.id = UniqueId("inria-" + SanitizeIdPart(std::filesystem::path(annotation.image_filename)
                                                          .replace_extension()
                                                          .string()),
                           &used_ids);
      record.class_name = options.class_name;
      record.source = ImageSource::kInria;
      record.path = std::filesystem::absolute(image).string();
      record.boxes = annotation.boxes;
      record.license = options.license;
      record.attribution = "INRIA person dataset, " + annotation.image_filename;
      result.records.push_back(std::move(record));
    }
  }
  if (annotation_folders == 0) {
    throw InputError("no <Split>/annotations folder found (looked for the splits given)",
                     {root.string()});
  }
  return result;
}

ImportResult ImportBingResponses(const std::vector<std::filesystem::path>& responses,
                                 const BingImportOptions& options) {
  if (options.class_name.empty()) throw UsageError("a class name is needed for Bing results");
  ImportResult result;
  std::set<std::string> used_ids;
  std::set<std::string> seen_urls;
  for (const std::filesystem::path& response : responses) {
    const std::string text = ReadFile(response, kMaxJsonFileBytes);
    for (BingImage& image : ParseBingResponse(text, response.string(), &result.skipped)) {
      if (!seen_urls.insert(image.content_url).second) {
        result.skipped.push_back(
            {response.string(), "URL listed again: " + Quoted(image.content_url, 120)});
        continue;
      }
      const std::string key = image.image_id.empty() ? image.content_url : image.image_id;
      ManifestRecord record;
      record.id = UniqueId("bing-" + SanitizeIdPart(key), &used_ids);
      record.class_name = options.class_name;
      record.source = ImageSource::kBing;
      record.url = image.content_url;
      record.license = options.license;
      record.attribution = image.host_page_url.empty() ? image.name : image.host_page_url;
      result.records.push_back(std::move(record));
    }
  }
  return result;
}

ImportResult ImportUrlList(const std::filesystem::path& url_list,
                           const PlainImportOptions& options) {
  if (options.class_name.empty()) throw UsageError("a class name is needed for a URL list");
  LineReader in(url_list);  // Streamed: memory is one line.
  ImportResult result;
  std::set<std::string> used_ids;
  std::set<std::string> seen_urls;
  std::string line;
  int line_number = 0;
  const std::string prefix = std::string(ToString(options.source)) + "-";
  while (in.Next(line)) {
    ++line_number;
    const std::string url = Trim(line);
    if (url.empty() || url[0] == '#') continue;
    if (!IsHttpUrl(url)) {
      result.skipped.push_back(
          {Location(url_list, line_number), "not an http(s) URL: " + Quoted(url)});
      continue;
    }
    if (!seen_urls.insert(url).second) {
      result.skipped.push_back({Location(url_list, line_number), "URL listed again"});
      continue;
    }
    ManifestRecord record;
    record.id = UniqueId(prefix + Sha256Hex(url).substr(0, 16), &used_ids);
    record.class_name = options.class_name;
    record.source = options.source;
    record.url = url;
    record.license = options.license;
    result.records.push_back(std::move(record));
  }
  return result;
}

ImportResult ImportFolder(const std::filesystem::path& folder, const PlainImportOptions& options) {
  if (options.class_name.empty()) throw UsageError("a class name is needed for a folder");
  if (!std::filesystem::is_directory(folder)) throw IoError("not a folder", {folder.string()});
  std::vector<std::filesystem::path> files;
  for (const auto& entry : std::filesystem::recursive_directory_iterator(folder)) {
    if (entry.is_regular_file()) files.push_back(entry.path());
  }
  std::sort(files.begin(), files.end());
  ImportResult result;
  std::set<std::string> used_ids;
  const std::string prefix = std::string(ToString(options.source)) + "-";
  for (const std::filesystem::path& file : files) {
    if (!HasImageExtension(file)) {
      result.skipped.push_back({Utf8ForJson(file.string()), "not an image file name"});
      continue;
    }
    if (!IsValidUtf8(file.string())) {
      // A manifest is UTF-8 JSON: such a path cannot be written into it as it is.
      result.skipped.push_back({Utf8ForJson(file.string()), kNotUtf8Reason});
      continue;
    }
    const std::string relative = std::filesystem::relative(file, folder).replace_extension().string();
    ManifestRecord record;
    record.id = UniqueId(prefix + SanitizeIdPart(relative), &used_ids);
    record.class_name = options.class_name;
    record.source = options.source;
    record.path = std::filesystem::absolute(file).string();
    record.license = options.license;
    result.records.push_back(std::move(record));
  }
  return result;
}

void CheckImportOutput(const std::vector<std::filesystem::path>& inputs,
                       const std::vector<ManifestRecord>& records,
                       const std::filesystem::path& out) {
  const auto refuse_if_same = [&out](const std::filesystem::path& read, const std::string& what) {
    if (IsSameFile(read, out)) {
      throw UsageError("--out " + out.string() + " is " + what + " " + read.string() +
                       ": the import would overwrite what it reads; write the manifest elsewhere");
    }
  };
  for (const std::filesystem::path& input : inputs) refuse_if_same(input, "the input");
  const std::filesystem::path folder = std::filesystem::absolute(out).parent_path();
  for (const ManifestRecord& record : records) {
    for (const std::string* file : {&record.path, &record.archive}) {
      if (!file->empty()) refuse_if_same(folder / *file, "the image file of record " + record.id);
    }
  }
}

}  // namespace woc
