#include "woc/toolkit/support/output_folder.h"

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <fcntl.h>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdio.h>
#include <unistd.h>

#include "woc/runtime/base/build_info.h"
#include "woc/runtime/base/error.h"
#include "woc/runtime/base/file_reading.h"
#include "woc/runtime/base/json_input.h"
#include "woc/toolkit/support/atomic_file.h"

namespace woc {
namespace {

namespace fs = std::filesystem;

constexpr int kRecordVersion = 1;
constexpr size_t kForeignFilesKept = 200;  // Enough to name a few.
// The scan stops here: a refusal needs only a few names, and --force into a large tree (a home
// folder) must not walk all of it.
constexpr size_t kForeignFilesCounted = 10000;
constexpr size_t kForeignFilesNamed = 3;
constexpr int64_t kMaxRecordBytes = int64_t{256} << 20;

// "a/b.png" or "sub/" (a claimed folder): relative, no "." or ".." parts, no empty parts.
bool IsPlainRelative(const std::string& relative) {
  if (relative.empty() || relative.front() == '/' || relative.find('\0') != std::string::npos) {
    return false;
  }
  const std::string body =
      relative.back() == '/' ? relative.substr(0, relative.size() - 1) : relative;
  std::istringstream parts(body);
  std::string part;
  size_t count = 0;
  while (std::getline(parts, part, '/')) {
    if (part.empty() || part == "." || part == "..") return false;
    ++count;
  }
  return count > 0 && body.back() != '/';
}

fs::path Canonical(const fs::path& path) {
  std::error_code error;
  fs::path absolute = fs::absolute(path, error);
  if (error) absolute = path;
  const fs::path canonical = fs::weakly_canonical(absolute, error);
  return (error ? absolute : canonical).lexically_normal();
}

// Whether `inner` is `outer` or lies below it (both canonical).
bool IsWithin(const fs::path& inner, const fs::path& outer) {
  const fs::path relative = inner.lexically_relative(outer);
  return !relative.empty() && *relative.begin() != "..";
}

fs::path WithoutTrailingSeparator(const fs::path& path) {
  return path.has_filename() ? path : path.parent_path();
}

// A rename is durable once the folder holding the entry is synced.
void SyncFolder(const fs::path& folder) {
  const int fd = ::open(folder.c_str(), O_RDONLY | O_DIRECTORY);
  if (fd < 0) return;  // Best effort: some file systems refuse to open folders.
  ::fsync(fd);
  ::close(fd);
}

// For "DIR/.NAME.tmp-PID-N" (TemporaryPathFor), "DIR/NAME".
std::optional<std::string> TargetOfTemporary(const std::string& relative) {
  const fs::path path(relative);
  const std::string name = path.filename().string();
  const auto tmp = name.rfind(".tmp-");
  if (name.size() < 2 || name[0] != '.' || tmp == std::string::npos || tmp < 2) {
    return std::nullopt;
  }
  return (path.parent_path() / name.substr(1, tmp - 1)).generic_string();
}

// Removes `relative` under `root` when it is a file (never a folder), then the folders that
// leaves empty, up to `root`.
void RemoveOwnFile(const fs::path& root, const std::string& relative) {
  std::error_code error;
  const fs::path path = root / relative;
  const fs::file_status status = fs::symlink_status(path, error);
  if (error || !fs::exists(status) || fs::is_directory(status)) return;
  // A listed name whose folder is now a link elsewhere must not reach outside the output folder.
  const fs::path parent = fs::weakly_canonical(path.parent_path(), error);
  if (error || !IsWithin(parent, fs::weakly_canonical(root, error)) || error) return;
  fs::remove(path, error);
  for (fs::path folder = path.parent_path(); IsWithin(folder, root) && folder != root;
       folder = folder.parent_path()) {
    if (!fs::is_empty(folder, error) || error) break;
    fs::remove(folder, error);
  }
}

// A record line for a path: a JSON string, or {"hex": ...} for a name that is not UTF-8 (which
// JSON cannot hold byte for byte).
std::string EntryLine(const std::string& relative) {
  try {
    return nlohmann::json(relative).dump();
  } catch (const nlohmann::json::type_error&) {
    static constexpr char kHex[] = "0123456789abcdef";
    std::string hex;
    for (const unsigned char c : relative) hex += {kHex[c >> 4], kHex[c & 15]};
    return nlohmann::json({{"hex", hex}}).dump();
  }
}

std::optional<std::string> ParseEntryLine(const nlohmann::json& entry) {
  if (entry.is_string()) return entry.get<std::string>();
  if (!entry.is_object() || entry.size() != 1 || !entry.contains("hex") ||
      !entry["hex"].is_string()) {
    return std::nullopt;
  }
  const std::string hex = entry["hex"].get<std::string>();
  if (hex.size() % 2 != 0) return std::nullopt;
  std::string bytes;
  for (size_t i = 0; i < hex.size(); i += 2) {
    const auto digit = [](char c) { return std::string("0123456789abcdef").find(c); };
    const size_t high = digit(hex[i]), low = digit(hex[i + 1]);
    if (high == std::string::npos || low == std::string::npos) return std::nullopt;
    bytes += static_cast<char>(high * 16 + low);
  }
  return bytes;
}

// Exchanges two folders in one step where the kernel can; else moves `folder` aside and
// `staging` into its place, so at worst for an instant no folder is there.
void SwapFolders(const fs::path& staging, const fs::path& folder) {
  if (::renameat2(AT_FDCWD, staging.c_str(), AT_FDCWD, folder.c_str(), RENAME_EXCHANGE) == 0) {
    return;
  }
  const std::string why = std::strerror(errno);
  const fs::path aside = staging.string() + ".old";
  std::error_code error;
  fs::rename(folder, aside, error);
  if (error) throw IoError("cannot swap the new folder into place: " + why, {folder.string()});
  fs::rename(staging, folder, error);
  if (error) {
    std::error_code ignored;
    fs::rename(aside, folder, ignored);
    throw IoError("cannot move the new folder into place: " + error.message(), {folder.string()});
  }
  fs::rename(aside, staging, error);  // The old content, where the caller cleans it up.
}

}  // namespace

void OutputFolderOptions::Check() const {
  const bool plain = !command.empty() && std::all_of(command.begin(), command.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '-' || c == ' ';
  });
  if (!plain) {
    throw UsageError(ExpectedFound("an output folder's command (lower-case words)",
                                   "\"" + Utf8ForJson(command) + "\""));
  }
}

OutputFolder::OutputFolder(const fs::path& folder, OutputFolderOptions options)
    : given_(folder), options_(std::move(options)) {
  options_.Check();
  record_name_ = RecordFileName(options_.command);
  if (folder.empty()) {
    throw UsageError(options_.flag + ": " +
                     ExpectedFound("a folder to write (an empty path would mean the current "
                                   "folder; write . for that)",
                                   "an empty path"));
  }
  root_ = WithoutTrailingSeparator(Canonical(folder));
  RefuseInputs();
  Inspect();
  RefuseUnlessAllowed();
}

OutputFolder::~OutputFolder() = default;

void OutputFolder::Refuse(const std::string& why) const {
  throw UsageError(options_.flag + ": " + why, {root_.string()});
}

void OutputFolder::RefuseInputs() const {
  for (const OutputFolderInput& input : options_.inputs) {
    if (input.path.empty()) continue;
    const fs::path path = WithoutTrailingSeparator(Canonical(input.path));
    std::error_code error;
    const bool is_folder = fs::is_directory(path, error);
    std::string clash;
    if (is_folder && root_ == path) {
      clash = "is the input folder " + input.path.string();
    } else if (!is_folder && root_ == path.parent_path()) {
      clash = "is the folder of the input " + input.path.string();
    } else if (IsWithin(path, root_)) {
      clash = "holds the input " + input.path.string();
    } else if (is_folder && !input.output_may_be_inside && IsWithin(root_, path)) {
      clash = "lies inside the input folder " + input.path.string();
    }
    if (!clash.empty()) {
      Refuse("the output folder " + clash + ", and woc never writes into its inputs (not even " +
             "with --force): choose another folder");
    }
  }
}

std::string OutputFolder::RecordFileName(const std::string& command) {
  std::string name = command;
  std::replace(name.begin(), name.end(), ' ', '-');
  return ".woc-" + name + ".jsonl";
}

std::optional<std::set<std::string>> OutputFolder::ReadRecord(const fs::path& record) const {
  std::error_code error;
  if (!fs::is_regular_file(fs::symlink_status(record, error))) return std::nullopt;
  std::set<std::string> files;
  try {
    std::istringstream lines(ReadFile(record, kMaxRecordBytes));
    std::string line;
    if (!std::getline(lines, line)) return std::nullopt;
    const nlohmann::json header = ParseJson(line, {record.string(), 1});
    if (!header.is_object() || !header.contains("woc_output_folder") ||
        header["woc_output_folder"] != kRecordVersion || !header.contains("command") ||
        !header["command"].is_string()) {
      return std::nullopt;
    }
    if (header["command"].get<std::string>() != options_.command) return std::nullopt;
    while (std::getline(lines, line)) {
      if (line.empty()) continue;
      const std::optional<std::string> entry = ParseEntryLine(ParseJson(line, {record.string()}));
      if (!entry || !IsPlainRelative(*entry) || *entry == record_name_) return std::nullopt;
      files.insert(*entry);
    }
  } catch (const Error&) {
    return std::nullopt;
  }
  return files;
}

void OutputFolder::Inspect() {
  std::error_code error;
  const fs::file_status status = fs::status(root_, error);
  if (!fs::exists(status)) return;
  if (!fs::is_directory(status)) {
    Refuse(ExpectedFound("a folder to write into", "a file that is no folder") +
           "; choose another path");
  }
  existed_ = true;
  const fs::path record = root_ / record_name_;
  FindOtherRecords();
  if (std::optional<std::set<std::string>> files = ReadRecord(record)) {
    own_ = true;
    earlier_ = std::move(*files);
  } else if (!fs::exists(fs::symlink_status(record, error)) && options_.recognise_earlier) {
    if (std::optional<std::set<std::string>> files = options_.recognise_earlier(root_)) {
      own_ = true;
      earlier_ = std::move(*files);
    }
  }
  const auto is_own = [&](const std::string& relative) {
    if (relative == record_name_ && own_) return true;
    if (earlier_.count(relative) != 0) return true;
    const std::optional<std::string> target = TargetOfTemporary(relative);
    return target && earlier_.count(*target) != 0;
  };
  for (auto it = fs::recursive_directory_iterator(root_, error);
       !error && it != fs::recursive_directory_iterator();
       it.increment(error)) {
    const std::string relative = it->path().lexically_relative(root_).generic_string();
    if (it->is_directory(error) && !it->is_symlink(error)) {
      if (earlier_.count(relative + "/") != 0) it.disable_recursion_pending();
      continue;
    }
    if (is_own(relative)) continue;
    ++foreign_count_;
    if (foreign_.size() < kForeignFilesKept) foreign_.push_back(relative);
    if (foreign_count_ >= kForeignFilesCounted) break;
  }
  std::sort(foreign_.begin(), foreign_.end());
}

// Names the other commands whose records are in the folder, for the refusal.
void OutputFolder::FindOtherRecords() {
  std::error_code error;
  for (auto it = fs::directory_iterator(root_, error); !error && it != fs::directory_iterator();
       it.increment(error)) {
    const std::string name = it->path().filename().string();
    const std::string prefix = ".woc-", suffix = ".jsonl";
    if (name == record_name_ || name.size() <= prefix.size() + suffix.size() ||
        name.rfind(prefix, 0) != 0 ||
        name.compare(name.size() - suffix.size(), suffix.size(), suffix) != 0) {
      continue;
    }
    const std::string command =
        name.substr(prefix.size(), name.size() - prefix.size() - suffix.size());
    other_origin_ += (other_origin_.empty() ? "woc " : ", woc ") + Utf8ForJson(command);
  }
}

void OutputFolder::RefuseUnlessAllowed() const {
  if (!own_ && foreign_count_ > 0 && !options_.force) {
    std::string named;
    for (size_t i = 0; i < foreign_.size() && i < kForeignFilesNamed; ++i) {
      named += (i ? ", " : "") + Utf8ForJson(foreign_[i]);
    }
    if (foreign_count_ > kForeignFilesNamed) {
      named += std::string(foreign_count_ >= kForeignFilesCounted ? " and at least " : " and ") +
               std::to_string(foreign_count_ - kForeignFilesNamed) + " more";
    }
    const std::string origin =
        other_origin_.empty() ? "files woc did not write" : "the output of " + other_origin_;
    Refuse("the folder is not empty and was not made by woc " + options_.command + ": it holds " +
           origin + " (" + named +
           "); choose another folder, or pass --force to write beside "
           "them (woc replaces or deletes none of them)");
  }
  std::error_code error;
  if (!own_ && fs::exists(fs::symlink_status(root_ / record_name_, error))) {
    Refuse((root_ / record_name_).string() + " was not written by woc " + options_.command +
           "; woc does not replace it, not even with --force: move it away or choose another "
           "folder");
  }
  for (const std::string& relative : options_.expected_files) {
    if (earlier_.count(relative) == 0 && fs::exists(fs::symlink_status(root_ / relative, error))) {
      Refuse((root_ / relative).string() + " exists and was not written by woc " +
             options_.command +
             "; woc does not replace it, not even with --force: move it "
             "away or choose another folder");
    }
  }
}

std::string OutputFolder::Header() const {
  return nlohmann::json({{"woc_output_folder", kRecordVersion},
                         {"command", options_.command},
                         {"woc_version", GetBuildInfo().version}})
             .dump() +
         "\n";
}

void OutputFolder::StartRecord() {
  if (started_) return;
  started_ = true;
  std::error_code error;
  fs::create_directories(root_, error);
  if (error) throw IoError("cannot create the output folder: " + error.message(), {root_.string()});
  const fs::path record = root_ / record_name_;
  // The earlier files stay listed until Finish removes the stale ones, so a killed run
  // leaves nothing unlisted.
  std::string text = Header();
  for (const std::string& relative : earlier_) text += EntryLine(relative) + "\n";
  WriteFileAtomically(record, text);
  record_.open(record, std::ios::app);
  if (!record_) throw IoError("cannot append to the folder's record", {record.string()});
}

fs::path OutputFolder::Claim(const std::string& relative) {
  WOC_CHECK(IsPlainRelative(relative) && relative.back() != '/' && relative != record_name_,
            "an output file outside its folder or with a reserved name: " + relative);
  const fs::path path = root_ / relative;
  std::lock_guard<std::mutex> lock(mutex_);
  StartRecord();
  if (claimed_.insert(relative).second) {
    std::error_code error;
    if (earlier_.count(relative) == 0 && fs::exists(fs::symlink_status(path, error))) {
      claimed_.erase(relative);
      throw IoError("exists and was not written by woc " + options_.command +
                        "; woc does not replace it, not even with --force: move it away or "
                        "choose another folder",
                    {path.string()});
    }
    if (earlier_.count(relative) == 0) {
      record_ << EntryLine(relative) << '\n' << std::flush;
      if (!record_) throw IoError("cannot append to the folder's record", {root_.string()});
    }
    fs::create_directories(path.parent_path(), error);
    if (error)
      throw IoError("cannot create folder: " + error.message(), {path.parent_path().string()});
  }
  return path;
}

fs::path OutputFolder::ClaimFolder(const std::string& relative) {
  WOC_CHECK(IsPlainRelative(relative) && relative.back() != '/',
            "an output folder outside its folder: " + relative);
  std::lock_guard<std::mutex> lock(mutex_);
  StartRecord();
  const std::string entry = relative + "/";
  if (claimed_.insert(entry).second && earlier_.count(entry) == 0) {
    record_ << EntryLine(entry) << '\n' << std::flush;
    if (!record_) throw IoError("cannot append to the folder's record", {root_.string()});
  }
  return root_ / relative;
}

bool OutputFolder::CanReplaceWhole() const {
  if (foreign_count_ > 0 || finished_) return false;
  std::error_code error;
  const fs::path cwd = Canonical(fs::current_path(error));
  return error || !IsWithin(cwd, root_);
}

void OutputFolder::ReplaceWhole(const std::vector<std::string>& files,
                                const std::function<void(const fs::path& staging)>& write) {
  WOC_CHECK(CanReplaceWhole(), "ReplaceWhole on a folder with foreign files");
  RemoveStaleTemporaries(root_);  // Staging folders of killed runs.
  const fs::path staging = TemporaryPathFor(root_);
  std::error_code error;
  fs::create_directories(root_.parent_path(), error);
  if (error) {
    throw IoError("cannot create folder: " + error.message(), {root_.parent_path().string()});
  }
  try {
    fs::create_directory(staging, error);
    if (error) throw IoError("cannot create folder: " + error.message(), {staging.string()});
    write(staging);
    std::string text = Header();
    for (const std::string& relative : files) {
      WOC_CHECK(IsPlainRelative(relative) && relative != record_name_,
                "a staged file outside its folder: " + relative);
      text += EntryLine(relative) + "\n";
    }
    WriteFileAtomically(staging / record_name_, text);
    SyncFolder(staging);
    if (fs::exists(root_, error)) {
      SwapFolders(staging, root_);
    } else {
      fs::rename(staging, root_, error);
      if (error) {
        throw IoError("cannot move the new folder into place: " + error.message(),
                      {root_.string()});
      }
    }
  } catch (...) {
    fs::remove_all(staging, error);
    throw;
  }
  record_.close();
  finished_ = true;
  // The old content is now at `staging`: only its listed files and record are removed, so a
  // file someone put there meanwhile stays (in the staging folder, which is then left).
  for (const std::string& relative : earlier_) {
    if (relative.back() != '/') RemoveOwnFile(staging, relative);
  }
  fs::remove(staging / record_name_, error);
  fs::remove(staging, error);
  SyncFolder(root_.parent_path());
}

void OutputFolder::RemoveUnclaimed(const std::string& prefix) {
  std::lock_guard<std::mutex> lock(mutex_);
  for (auto it = earlier_.begin(); it != earlier_.end();) {
    const std::string& relative = *it;
    if (relative.rfind(prefix, 0) != 0 || relative.back() == '/' || claimed_.count(relative)) {
      ++it;
      continue;
    }
    RemoveOwnFile(root_, relative);
    it = earlier_.erase(it);
  }
}

void OutputFolder::Finish() {
  if (finished_) return;
  std::lock_guard<std::mutex> lock(mutex_);
  StartRecord();
  for (const std::string& relative : earlier_) {
    if (relative.back() == '/' || claimed_.count(relative) != 0) continue;
    RemoveOwnFile(root_, relative);
  }
  record_.close();
  std::string text = Header();
  for (const std::string& relative : claimed_) text += EntryLine(relative) + "\n";
  WriteFileAtomically(root_ / record_name_, text);
  finished_ = true;
}

}  // namespace woc
