// The one rule for the folders woc's commands write (train, export, detect, synth, eval, demo,
// reproduce, dataset review):
//
// * A command writes into a missing or empty folder, or into one the same command made before:
//   the folder's record (RecordFileName), read and checked line by line, names the command and
//   every file that run wrote. Such a folder may also hold the user's own files; they are kept.
// * It replaces or deletes only files its earlier run listed; listed files that this run does not
//   write again are deleted at the end (Finish), the user's never, not even with --force.
// * It never writes into a folder that is one of its inputs, holds one, or (for inputs that say
//   so) lies inside one. Paths are compared canonically, so "." or a symlink cannot hide it.
// * Any other folder (the user's files, or another command's) needs `force`, and even then only
//   the command's own files are written; one that would replace a file of the user is refused.
//
// Refusals throw UsageError naming the flag and the folder, a few of the files in the way, and
// the ways out (another folder, or --force). They happen in the constructor, before any work.
//
// The folder and its record are made at the first file claimed (a run that fails before writing
// leaves nothing), and the record grows by one line per file claimed before that file is
// written, so a run that is killed leaves a folder its rerun recognises and cleans.
#pragma once

#include <filesystem>
#include <fstream>
#include <functional>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <vector>

namespace woc {

// A file or folder the command reads, which its output folder must stay clear of.
struct OutputFolderInput {
  std::filesystem::path path;
  // For a folder: may the output folder lie inside it (the default review folder of a dataset)?
  bool output_may_be_inside = false;
};

struct OutputFolderOptions {
  std::string command;         // e.g. "detect": only this command reuses the folder.
  std::string flag = "--out";  // The option that named the folder, for the messages.
  bool force = false;          // Write beside files woc did not write here (never touching them).
  std::vector<OutputFolderInput> inputs;  // What the command reads.
  // Files (relative, '/'-separated) the run will certainly write: one that exists and is not the
  // command's own is refused when the folder is opened, even with `force`.
  std::vector<std::string> expected_files;
  // Recognises a folder the command wrote before records existed (e.g. a model bundle): returns
  // the files it made there, or nullopt when the folder is not such a one.
  std::function<std::optional<std::set<std::string>>(const std::filesystem::path&)>
      recognise_earlier;

  // Throws UsageError when `command` is empty or not a plain word.
  void Check() const;
};

class OutputFolder {
 public:
  // The name of `command`'s record inside the folder, ".woc-<command>.jsonl" (spaces as '-'): a
  // header line and one JSON string per file. Each command keeps its own, so that with --force
  // two commands' files can share a folder and neither takes the other's for its own.
  static std::string RecordFileName(const std::string& command);

  // Applies the rule to `folder`; writes nothing yet. Throws
  // UsageError for an empty path, a path that is not a folder, an input, or a folder the command
  // may not write (see the top of this file); IoError when the folder cannot be made.
  OutputFolder(const std::filesystem::path& folder, OutputFolderOptions options);
  ~OutputFolder();
  OutputFolder(const OutputFolder&) = delete;
  OutputFolder& operator=(const OutputFolder&) = delete;

  // The folder as an absolute, canonical path, and as it was given (for messages).
  const std::filesystem::path& path() const { return root_; }
  const std::filesystem::path& given_path() const { return given_; }
  // Files of an earlier run of this command (relative paths), or empty.
  const std::set<std::string>& earlier_files() const { return earlier_; }
  // Files in the folder that are not the command's (relative paths; at most a few hundred).
  const std::vector<std::string>& foreign_files() const { return foreign_; }

  // Declares that the run writes `relative` (a file; '/'-separated, no "..") and returns its
  // full path, parent folders created. Throws IoError when a file that is not the command's own
  // is already there. Safe to call from several threads.
  std::filesystem::path Claim(const std::string& relative);
  // Declares a sub-folder that another writer with its own record fills (e.g. the demo's
  // synthetic recordings). It is never deleted as stale.
  std::filesystem::path ClaimFolder(const std::string& relative);

  // True when the whole folder may be replaced at once (ReplaceWhole): it holds nothing but the
  // command's own files and is not the working directory or one of its parents.
  bool CanReplaceWhole() const;
  // Fills a new folder beside this one (`write(staging)` writes exactly `files` into it), then
  // puts it in place of this one in one rename, so a reader sees the old content or the new,
  // never a mix; the old folder's listed files are then removed. Needs CanReplaceWhole(). Ends
  // the run as Finish does.
  void ReplaceWhole(const std::vector<std::string>& files,
                    const std::function<void(const std::filesystem::path& staging)>& write);

  // Deletes, now rather than at Finish, the earlier run's files under `prefix` (e.g.
  // "dataset/") that this run has not claimed: for a part of the folder that a later step reads
  // and that must hold this run's files only.
  void RemoveUnclaimed(const std::string& prefix);

  // Ends a successful run: deletes the earlier run's files that this run did not claim (and the
  // folders that leaves empty) and rewrites the record with the files claimed.
  void Finish();

 private:
  void Inspect();
  void RefuseInputs() const;
  void Refuse(const std::string& why) const;
  void RefuseUnlessAllowed() const;
  void StartRecord();
  std::string Header() const;
  std::optional<std::set<std::string>> ReadRecord(const std::filesystem::path& record) const;
  void FindOtherRecords();

  std::filesystem::path root_;
  std::filesystem::path given_;
  OutputFolderOptions options_;
  bool existed_ = false;
  bool own_ = false;               // Made by this command (a record, or recognised).
  std::string record_name_;        // RecordFileName(options_.command).
  std::string other_origin_;       // "woc train", when other commands' records are there.
  std::set<std::string> earlier_;  // Its files (folders end with '/').
  std::vector<std::string> foreign_;
  size_t foreign_count_ = 0;
  std::set<std::string> claimed_;
  std::ofstream record_;
  std::mutex mutex_;
  bool started_ = false;  // The folder and its record exist (made at the first write).
  bool finished_ = false;
};

}  // namespace woc
