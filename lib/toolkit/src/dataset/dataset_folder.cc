// What an earlier build left in the dataset folder: which files are woc's, and which of them the
// new index makes stale.
#include <optional>
#include <sstream>

#include "dataset/dataset_build_internal.h"

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/file_reading.h"
#include "woc/runtime/base/json_input.h"
#include "woc/runtime/base/names.h"

namespace woc::internal::dataset {
namespace {

namespace fs = std::filesystem;

// "images/CLASS/ID.png" with a valid class and image id: the only files a build deletes.
bool IsImagePathWocWrites(const std::string& relative) {
  const std::string prefix = std::string(kImagesFolder) + "/";
  const std::string suffix = ".png";
  if (relative.rfind(prefix, 0) != 0 || relative.size() < prefix.size() + suffix.size() ||
      relative.compare(relative.size() - suffix.size(), suffix.size(), suffix) != 0) {
    return false;
  }
  const std::string rest =
      relative.substr(prefix.size(), relative.size() - prefix.size() - suffix.size());
  const auto slash = rest.find('/');
  return slash != std::string::npos && IsSafeName(rest.substr(0, slash)) &&
         IsValidImageId(rest.substr(slash + 1));
}

// The image paths of an index woc wrote, or nullopt for a missing file or one that is not such
// an index (a line that is not an object with a string "id" and a "path" woc writes).
std::optional<std::set<std::string>> ReadEarlierIndex(const fs::path& index) {
  std::error_code error;
  if (!fs::is_regular_file(index, error)) return std::nullopt;
  std::set<std::string> listed;
  try {
    LineReader lines(index);  // Streamed: memory is one line.
    std::string line;
    while (lines.Next(line)) {
      if (line.empty()) continue;
      const nlohmann::json entry = ParseJson(line, {index.string()});
      if (!entry.is_object() || !entry.contains("id") || !entry["id"].is_string() ||
          !entry.contains("path") || !entry["path"].is_string() ||
          !IsImagePathWocWrites(entry["path"].get<std::string>())) {
        return std::nullopt;
      }
      listed.insert(entry["path"].get<std::string>());
    }
  } catch (const Error&) {
    return std::nullopt;
  }
  return listed;
}

bool IsSummaryWocWrote(const fs::path& summary) {
  std::error_code error;
  if (!fs::is_regular_file(summary, error)) return false;
  try {
    const nlohmann::json json = ReadJsonFile(summary);
    return json.is_object() && json.contains("woc_version") && json.contains("dataset");
  } catch (const Error&) {
    return false;
  }
}

// For a temporary file of WriteAtomically, "DIR/.NAME.tmp-PID-N", the file it was for, "DIR/NAME".
std::optional<std::string> TargetOfTemporary(const std::string& relative) {
  const fs::path path(relative);
  const std::string name = path.filename().string();
  const auto tmp = name.rfind(".tmp-");
  if (name.empty() || name[0] != '.' || tmp == std::string::npos || tmp < 2) return std::nullopt;
  return (path.parent_path() / name.substr(1, tmp - 1)).generic_string();
}

}  // namespace

EarlierDataset InspectDatasetFolder(const fs::path& out, bool force) {
  EarlierDataset earlier;
  std::error_code error;
  if (!fs::exists(out, error)) return earlier;
  if (!fs::is_directory(out, error)) {
    throw UsageError(ExpectedFound("a folder for the dataset", "a file that is no folder"),
                     {out.string()});
  }
  if (fs::is_empty(out, error)) return earlier;
  const fs::path index = out / kIndexName;
  const fs::path summary = out / kDatasetSummaryName;
  std::optional<std::set<std::string>> listed = ReadEarlierIndex(index);
  if (listed) earlier.listed = std::move(*listed);
  if (listed || IsSummaryWocWrote(summary)) return earlier;
  if (!force) {
    throw UsageError("the folder is not empty and is no woc dataset (it has no " +
                         std::string(kIndexName) + " or " + kDatasetSummaryName +
                         " written by woc); to add the dataset beside its files, pass --force "
                         "(woc deletes no file it did not write)",
                     {out.string()});
  }
  for (const fs::path& own : {index, summary}) {
    if (fs::exists(own, error)) {
      throw UsageError(
          "exists but was not written by woc, and even --force does not overwrite "
          "it: move it away first",
          {own.string()});
    }
  }
  return earlier;
}

void RemoveStaleImages(const fs::path& out,
                       const EarlierDataset& earlier,
                       const std::set<std::string>& written,
                       const std::set<std::string>& kept_paths) {
  const fs::path images = out / kImagesFolder;
  std::error_code error;
  if (!fs::is_directory(images, error)) return;
  const auto is_ours = [&](const std::string& relative) {
    return kept_paths.count(relative) != 0 || earlier.listed.count(relative) != 0 ||
           written.count(relative) != 0;
  };
  const auto is_stale = [&](const std::string& relative) {
    if (kept_paths.count(relative) != 0) return false;
    if (is_ours(relative)) return true;
    const std::optional<std::string> target = TargetOfTemporary(relative);
    return target && is_ours(*target);
  };
  std::vector<fs::path> stale;
  for (auto it = fs::recursive_directory_iterator(images, error);
       !error && it != fs::recursive_directory_iterator();
       it.increment(error)) {
    if (it->is_directory(error)) continue;
    if (is_stale(it->path().lexically_relative(out).generic_string())) {
      stale.push_back(it->path());
    }
  }
  std::set<fs::path> folders;
  for (const fs::path& path : stale) {
    if (fs::remove(path, error)) folders.insert(path.parent_path());
  }
  for (const fs::path& folder : folders) {
    if (fs::is_empty(folder, error)) fs::remove(folder, error);
  }
}

}  // namespace woc::internal::dataset
