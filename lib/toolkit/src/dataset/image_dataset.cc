#include "woc/toolkit/dataset/image_dataset.h"

#include <algorithm>
#include <cctype>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <system_error>
#include <unordered_map>

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/json_input.h"
#include "woc/runtime/base/sha256.h"
#include "woc/toolkit/support/atomic_file.h"
#include "woc/toolkit/support/csv_reader.h"

namespace woc {
namespace {

namespace fs = std::filesystem;

constexpr char kIndexName[] = "index.jsonl";
// A record is a few hundred bytes; a longer line is not a record and would only cost memory.
constexpr int64_t kMaxIndexLineBytes = kMaxLineBytes;

struct LayoutName {
  DatasetLayout layout;
  std::string_view name;
};
constexpr LayoutName kLayoutNames[] = {
    {DatasetLayout::kAuto, "auto"},
    {DatasetLayout::kIndex, "index"},
    {DatasetLayout::kClassFolders, "class-folders"},
    {DatasetLayout::kSplitClassFolders, "split-class-folders"},
};

std::string Lower(std::string text) {
  for (char& c : text) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return text;
}

bool IsHidden(const fs::path& path) {
  const std::string name = path.filename().string();
  return !name.empty() && name[0] == '.';
}

// Entries of a folder, sorted by name so every listing is deterministic.
std::vector<fs::directory_entry> SortedEntries(const fs::path& folder) {
  std::error_code error;
  fs::directory_iterator it(folder, error);
  if (error) throw IoError("cannot list folder: " + error.message(), {folder.string()});
  std::vector<fs::directory_entry> entries;
  for (const fs::directory_entry& entry : it) {
    if (!IsHidden(entry.path())) entries.push_back(entry);
  }
  std::sort(entries.begin(), entries.end(), [](const auto& a, const auto& b) {
    return a.path().filename() < b.path().filename();
  });
  return entries;
}

struct FolderContent {
  std::vector<fs::path> images;   // Image files directly inside.
  std::vector<fs::path> folders;  // Sub-folders.
};

FolderContent ListFolder(const fs::path& folder, const ImageDatasetOptions& options) {
  FolderContent content;
  for (const fs::directory_entry& entry : SortedEntries(folder)) {
    std::error_code error;
    if (entry.is_directory(error)) {
      content.folders.push_back(entry.path());
    } else if (entry.is_regular_file(error)) {
      const std::string extension = Lower(entry.path().extension().string());
      if (std::find(options.extensions.begin(), options.extensions.end(), extension) !=
          options.extensions.end()) {
        content.images.push_back(entry.path());
      }
    }
  }
  return content;
}

std::string Relative(const fs::path& path, const fs::path& root) {
  return path.lexically_relative(root).generic_string();
}

void AddImage(ImageDataset& dataset,
              const fs::path& file,
              const std::string& class_name,
              const std::string& split) {
  DatasetImage image;
  image.relative_path = Relative(file, dataset.root);
  image.id = image.relative_path;
  image.class_name = class_name;
  image.split = split;
  image.path = file;
  dataset.images.push_back(std::move(image));
}

void ReadClassFolders(ImageDataset& dataset,
                      const std::vector<fs::path>& class_folders,
                      const std::string& split,
                      const ImageDatasetOptions& options) {
  for (const fs::path& folder : class_folders) {
    const FolderContent content = ListFolder(folder, options);
    for (const fs::path& file : content.images) {
      AddImage(dataset, file, folder.filename().string(), split);
    }
  }
}

void ReadFolders(ImageDataset& dataset, const ImageDatasetOptions& options) {
  const FolderContent top = ListFolder(dataset.root, options);
  const std::string root_name = dataset.root.string();
  if (top.folders.empty()) {
    throw InputError(
        ExpectedFound("a folder per class (ROOT/CLASS/*) or per split and class "
                      "(ROOT/SPLIT/CLASS/*) or an index.jsonl",
                      top.images.empty() ? "no sub-folders" : "image files but no sub-folders"),
        {root_name});
  }
  // A folder with images directly inside is a class folder; one with only sub-folders is a
  // split folder. Either every top folder is of one kind, or the layout is ambiguous.
  std::vector<std::string> with_images, without_images;
  for (const fs::path& folder : top.folders) {
    const FolderContent content = ListFolder(folder, options);
    (content.images.empty() ? without_images : with_images).push_back(folder.filename().string());
  }
  DatasetLayout layout = options.layout;
  if (layout == DatasetLayout::kAuto) {
    if (!with_images.empty() && !without_images.empty()) {
      throw InputError(
          ExpectedFound("either class folders with images (ROOT/CLASS/*) or split folders of "
                        "class folders (ROOT/SPLIT/CLASS/*)",
                        "both: '" + with_images.front() + "' holds images, '" +
                            without_images.front() + "' does not"),
          {root_name});
    }
    layout = with_images.empty() ? DatasetLayout::kSplitClassFolders : DatasetLayout::kClassFolders;
  }
  dataset.layout = layout;
  if (layout == DatasetLayout::kClassFolders) {
    ReadClassFolders(dataset, top.folders, "", options);
    return;
  }
  for (const fs::path& split_folder : top.folders) {
    const FolderContent content = ListFolder(split_folder, options);
    if (!content.images.empty()) {
      throw InputError(
          ExpectedFound(
              "only class folders in split folder '" + split_folder.filename().string() + "'",
              "image files such as '" + content.images.front().filename().string() + "'"),
          {split_folder.string()});
    }
    ReadClassFolders(dataset, content.folders, split_folder.filename().string(), options);
  }
}

std::string FieldString(const nlohmann::json& record,
                        const char* key,
                        bool allow_empty,
                        const ErrorContext& context) {
  const auto it = record.find(key);
  if (it == record.end()) {
    throw InputError(ExpectedFound(std::string("field \"") + key + "\"", "none"), context);
  }
  if (!it->is_string()) {
    throw InputError(ExpectedFound(std::string("a string for \"") + key + "\"", it->type_name()),
                     context);
  }
  std::string value = it->get<std::string>();
  if (!allow_empty && value.empty()) {
    throw InputError(ExpectedFound(std::string("a non-empty \"") + key + "\"", "\"\""), context);
  }
  return value;
}

// A path from an index must stay inside the dataset folder.
bool IsSafeRelativePath(const std::string& text) {
  if (text.empty() || text.find('\0') != std::string::npos) return false;
  const fs::path path(text);
  if (path.is_absolute() || path.has_root_name() || path.has_root_directory()) return false;
  for (const fs::path& part : path) {
    if (part == "..") return false;
  }
  return true;
}

DatasetIndexRecord ParseRecord(std::string_view line,
                               int64_t line_number,
                               const std::string& source) {
  const ErrorContext context(source, line_number);
  if (static_cast<int64_t>(line.size()) > kMaxIndexLineBytes) {
    throw InputError(
        ExpectedFound("a record of at most " + std::to_string(kMaxIndexLineBytes) + " bytes",
                      std::to_string(line.size()) + " bytes"),
        context);
  }
  const nlohmann::json record = ParseJson(line, context);
  if (!record.is_object())
    throw InputError(ExpectedFound("a JSON object", record.type_name()), context);
  DatasetIndexRecord result;
  result.line = line_number;
  result.id = FieldString(record, "id", false, context);
  const ErrorContext named(source, line_number, "id '" + result.id + "'");
  result.class_name = FieldString(record, "class", false, named);
  result.split = FieldString(record, "split", true, named);
  result.path = FieldString(record, "path", false, named);
  if (!IsSafeRelativePath(result.path)) {
    throw InputError(
        ExpectedFound("a relative path inside the dataset for \"path\"", "'" + result.path + "'"),
        named);
  }
  result.sha256 = Lower(FieldString(record, "sha256", false, named));
  if (!IsSha256Hex(result.sha256)) {
    throw InputError(ExpectedFound("64 hex digits for \"sha256\"", "'" + result.sha256 + "'"),
                     named);
  }
  if (record.contains("group")) result.group = FieldString(record, "group", true, named);
  return result;
}

void ReadIndex(ImageDataset& dataset) {
  const fs::path index_path = dataset.root / kIndexName;
  dataset.layout = DatasetLayout::kIndex;
  for (DatasetIndexRecord& record : ReadDatasetIndex(index_path)) {
    DatasetImage image;
    image.id = std::move(record.id);
    image.relative_path = fs::path(record.path).lexically_normal().generic_string();
    image.class_name = std::move(record.class_name);
    image.split = std::move(record.split);
    image.path = dataset.root / image.relative_path;
    image.sha256 = std::move(record.sha256);
    image.group = std::move(record.group);
    dataset.images.push_back(std::move(image));
  }
}

// The file or folder the images were listed from, for messages.
std::string DatasetSource(const ImageDataset& dataset) {
  return dataset.layout == DatasetLayout::kIndex ? (dataset.root / kIndexName).string()
                                                 : dataset.root.string();
}

void AssignLabels(ImageDataset& dataset, const ImageDatasetOptions& options) {
  const std::string source = DatasetSource(dataset);
  if (options.class_names.empty()) {
    std::set<std::string> found;
    for (const DatasetImage& image : dataset.images) found.insert(image.class_name);
    dataset.class_names.assign(found.begin(), found.end());
  } else {
    dataset.class_names = options.class_names;
  }
  std::map<std::string, int> labels;
  for (size_t i = 0; i < dataset.class_names.size(); ++i) {
    labels[dataset.class_names[i]] = static_cast<int>(i);
  }
  for (DatasetImage& image : dataset.images) {
    const auto it = labels.find(image.class_name);
    if (it == labels.end()) {
      std::string list;
      for (const std::string& name : dataset.class_names) list += (list.empty() ? "" : ", ") + name;
      throw InputError(ExpectedFound("a class among " + list, "'" + image.class_name + "'"),
                       {source, 0, "image '" + image.id + "'"});
    }
    image.label = it->second;
  }
}

struct GroupEntry {
  std::string group;
  int64_t line = 0;
};

// The groups file's rows by the lexically normal absolute path they name.
std::unordered_map<std::string, GroupEntry> ReadGroupsFile(const fs::path& file,
                                                           DatasetGroupsFile& found) {
  const std::string source = file.string();
  std::error_code error;
  found.path = fs::absolute(file, error).lexically_normal();
  if (error) throw IoError("cannot resolve path: " + error.message(), {source});
  const CsvTable table = ReadCsvFile(file);
  const int path_column = table.Column("path");
  found.column = table.Column("group") >= 0 ? "group" : "photo";
  const int group_column = table.Column(found.column);
  if (path_column < 0 || group_column < 0) {
    throw InputError(
        ExpectedFound("a header with the columns \"path\" and \"group\" (or \"photo\")",
                      "the columns " + table.DescribeColumns()),
        {source, table.header_line});
  }
  const fs::path folder = found.path.parent_path();
  std::unordered_map<std::string, GroupEntry> by_path;
  for (const CsvRow& row : table.rows) {
    const std::string& path = row.fields[static_cast<size_t>(path_column)];
    const std::string& group = row.fields[static_cast<size_t>(group_column)];
    if (path.empty()) {
      throw InputError(ExpectedFound("an image path in column \"path\"", "an empty field"),
                       {source, row.line});
    }
    // A path cell is only compared with the paths of the dataset's images, never opened or
    // written, so one that leaves the CSV's folder ("../x.png", "/etc/passwd") or holds odd
    // bytes can at worst match nothing; it is counted in paths_not_in_dataset, not refused.
    const std::string key = (folder / path).lexically_normal().generic_string();
    const auto [it, inserted] = by_path.emplace(key, GroupEntry{group, row.line});
    if (!inserted && it->second.group != group) {
      throw InputError(ExpectedFound("one group per image",
                                     "'" + group + "' here and '" + it->second.group +
                                         "' on line " + std::to_string(it->second.line)),
                       {source, row.line, "path '" + path + "'"});
    }
  }
  found.rows = table.rows.size();
  return by_path;
}

void ApplyGroupsFile(ImageDataset& dataset, const fs::path& file) {
  DatasetGroupsFile& found = dataset.groups_file;
  const std::unordered_map<std::string, GroupEntry> by_path = ReadGroupsFile(file, found);
  for (DatasetImage& image : dataset.images) {
    const auto it = by_path.find(image.path.lexically_normal().generic_string());
    if (it == by_path.end()) {
      ++found.images_unlisted;
      continue;
    }
    ++found.images_listed;
    const std::string& group = it->second.group;
    if (group.empty()) continue;
    if (!image.group.empty() && image.group != group) {
      throw InputError(ExpectedFound("the group the dataset index gives image '" + image.id +
                                         "' ('" + image.group + "')",
                                     "'" + group + "'"),
                       {file.string(), it->second.line});
    }
    image.group = group;
  }
  // Dataset images have distinct paths, so each listed image matched a path of its own.
  found.paths_not_in_dataset = by_path.size() - found.images_listed;
}

// Each image followed by its twin; the twin keeps the group (already final: after the groups
// file), so the two stay together wherever groups are used.
void AddTwins(ImageDataset& dataset, Augmentation augmentation, const std::string& source) {
  std::vector<DatasetImage> images;
  images.reserve(2 * dataset.images.size());
  std::unordered_map<std::string, const DatasetImage*> by_id;
  for (const DatasetImage& image : dataset.images) by_id.emplace(image.id, &image);
  for (const DatasetImage& image : dataset.images) {
    DatasetImage twin = image;
    twin.id = AugmentedImageId(image.id, augmentation);
    twin.augmentation = std::string(ToString(augmentation));
    if (const auto clash = by_id.find(twin.id); clash != by_id.end()) {
      throw InputError(ExpectedFound("no image id ending in \"#" + twin.augmentation +
                                         "\" (the ids of the mirror images of --augment " +
                                         twin.augmentation + ")",
                                     "image '" + twin.id + "' beside image '" + image.id + "'"),
                       {source, 0, "image '" + twin.id + "'"});
    }
    images.push_back(image);
    images.push_back(std::move(twin));
  }
  // A twin need not sort right after its original ("a" < "a!b" < "a#flip"): sort again.
  std::sort(images.begin(), images.end(), [](const DatasetImage& a, const DatasetImage& b) {
    return a.id < b.id;
  });
  dataset.images = std::move(images);
}

}  // namespace

std::string_view ToString(DatasetLayout layout) {
  for (const LayoutName& entry : kLayoutNames) {
    if (entry.layout == layout) return entry.name;
  }
  return "unknown";
}

std::string_view ToString(Augmentation augmentation) {
  return augmentation == Augmentation::kFlip ? "flip" : "none";
}

Augmentation AugmentationFromString(std::string_view text) {
  if (text == "none") return Augmentation::kNone;
  if (text == "flip") return Augmentation::kFlip;
  throw UsageError(ExpectedFound("an augmentation (none, flip)", "'" + std::string(text) + "'"));
}

std::string AugmentedImageId(const std::string& id, Augmentation augmentation) {
  if (augmentation == Augmentation::kNone) return id;
  return id + "#" + std::string(ToString(augmentation));
}

std::string OriginalImageId(const std::string& id, std::string_view augmentation) {
  if (augmentation.empty()) return id;
  const std::string suffix = "#" + std::string(augmentation);
  if (id.size() <= suffix.size() || id.compare(id.size() - suffix.size(), suffix.size(), suffix)) {
    return "";
  }
  return id.substr(0, id.size() - suffix.size());
}

DatasetLayout DatasetLayoutFromString(std::string_view text) {
  std::string valid;
  for (const LayoutName& entry : kLayoutNames) {
    if (entry.name == text) return entry.layout;
    valid += (valid.empty() ? "" : ", ") + std::string(entry.name);
  }
  throw UsageError(
      ExpectedFound("a dataset layout (" + valid + ")", "'" + std::string(text) + "'"));
}

void ImageDatasetOptions::Check() const {
  std::set<std::string> seen;
  for (const std::string& name : class_names) {
    if (name.empty()) throw UsageError(ExpectedFound("non-empty class names", "an empty one"));
    if (!seen.insert(name).second) {
      throw UsageError(ExpectedFound("each class name once", "'" + name + "' twice"));
    }
  }
  if (extensions.empty()) throw UsageError(ExpectedFound("image file extensions", "none"));
  for (const std::string& extension : extensions) {
    if (extension.size() < 2 || extension[0] != '.' || extension != Lower(extension)) {
      throw UsageError(ExpectedFound("an extension in lower case with its dot, e.g. '.png'",
                                     "'" + extension + "'"));
    }
  }
}

namespace {

// The records of an index, line by line, with each id and path once: the same rules for a text
// in memory and for a file streamed line by line.
class IndexRecords {
 public:
  explicit IndexRecords(std::string source) : source_(std::move(source)) {}

  // `line` without its '\n' and one '\r' before it.
  void Add(std::string_view line, int64_t line_number) {
    if (line.find_first_not_of(" \t") == std::string_view::npos) return;
    DatasetIndexRecord record = ParseRecord(line, line_number, source_);
    const auto [id_it, new_id] = id_lines_.emplace(record.id, line_number);
    if (!new_id) {
      throw InputError(
          ExpectedFound("each id once",
                        "'" + record.id + "' also on line " + std::to_string(id_it->second)),
          {source_, line_number});
    }
    const std::string normal = fs::path(record.path).lexically_normal().generic_string();
    const auto [path_it, new_path] = path_lines_.emplace(normal, line_number);
    if (!new_path) {
      throw InputError(
          ExpectedFound("each path once",
                        "'" + record.path + "' also on line " + std::to_string(path_it->second)),
          {source_, line_number});
    }
    records_.push_back(std::move(record));
  }

  std::vector<DatasetIndexRecord> Take() { return std::move(records_); }

 private:
  std::string source_;
  std::vector<DatasetIndexRecord> records_;
  std::unordered_map<std::string, int64_t> id_lines_, path_lines_;
};

}  // namespace

std::vector<DatasetIndexRecord> ParseDatasetIndex(std::string_view text,
                                                  const std::string& source) {
  IndexRecords records(source);
  int64_t line_number = 0;
  size_t start = 0;
  while (start < text.size()) {
    size_t end = text.find('\n', start);
    if (end == std::string_view::npos) end = text.size();
    std::string_view line = text.substr(start, end - start);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    records.Add(line, ++line_number);
    start = end + 1;
  }
  return records.Take();
}

std::vector<DatasetIndexRecord> ReadDatasetIndex(const fs::path& index_path) {
  IndexRecords records(index_path.string());
  LineReader lines(index_path, kMaxIndexLineBytes);
  std::string line;
  while (lines.Next(line)) records.Add(line, lines.line_number());
  return records.Take();
}

ImageDataset ReadImageDataset(const fs::path& root, const ImageDatasetOptions& options) {
  options.Check();
  std::error_code error;
  ImageDataset dataset;
  dataset.root = fs::absolute(root, error).lexically_normal();
  if (error) throw IoError("cannot resolve path: " + error.message(), {root.string()});
  if (!dataset.root.empty() && dataset.root.filename().empty()) {
    dataset.root = dataset.root.parent_path();  // Drop the trailing separator.
  }
  if (!fs::is_directory(dataset.root, error)) {
    throw IoError(
        ExpectedFound("a dataset folder", fs::exists(dataset.root) ? "a file" : "nothing there"),
        {root.string()});
  }
  const bool has_index = fs::exists(dataset.root / kIndexName, error);
  if (options.layout == DatasetLayout::kIndex ||
      (options.layout == DatasetLayout::kAuto && has_index)) {
    ReadIndex(dataset);
  } else {
    ReadFolders(dataset, options);
  }
  if (dataset.images.empty()) {
    throw InputError(ExpectedFound("at least one image", "none"), {DatasetSource(dataset)});
  }
  std::sort(dataset.images.begin(),
            dataset.images.end(),
            [](const DatasetImage& a, const DatasetImage& b) { return a.id < b.id; });
  AssignLabels(dataset, options);
  if (!options.groups_file.empty()) ApplyGroupsFile(dataset, options.groups_file);
  if (options.augmentation != Augmentation::kNone) {
    AddTwins(dataset, options.augmentation, DatasetSource(dataset));
  }
  return dataset;
}

}  // namespace woc
