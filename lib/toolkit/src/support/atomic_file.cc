#include "woc/toolkit/support/atomic_file.h"

#include <atomic>
#include <cerrno>
#include <cstring>
#include <fcntl.h>
#include <fstream>
#include <signal.h>
#include <sstream>
#include <string>
#include <sys/stat.h>
#include <unistd.h>

#include "woc/runtime/base/error.h"

namespace woc {
namespace {

std::string ErrnoText() { return std::strerror(errno); }

// Without fsync a rename can reach the disk before the data does; after a power cut the target
// would then be empty.
void SyncFile(const std::filesystem::path& path) {
  const int fd = ::open(path.c_str(), O_RDONLY);
  if (fd < 0) throw IoError("cannot open for sync: " + ErrnoText(), {path.string()});
  const int result = ::fsync(fd);
  ::close(fd);
  if (result != 0) throw IoError("cannot sync to disk: " + ErrnoText(), {path.string()});
}

// The process id in a name made by TemporaryPathFor for `target_name` (with or without ".old",
// or the target's own extension, which a writer that insists on it adds: OpenCV's AVI writer),
// or 0 when `name` is not such a name.
pid_t TemporaryOwner(const std::string& name, const std::string& target_name) {
  const std::string prefix = "." + target_name + ".tmp-";
  if (name.size() <= prefix.size() || name.compare(0, prefix.size(), prefix) != 0) return 0;
  std::string rest = name.substr(prefix.size());
  const std::string extension = std::filesystem::path(target_name).extension().string();
  for (const std::string& suffix : {std::string(".old"), extension}) {
    if (!suffix.empty() && rest.size() > suffix.size() &&
        rest.compare(rest.size() - suffix.size(), suffix.size(), suffix) == 0) {
      rest.resize(rest.size() - suffix.size());
      break;
    }
  }
  const size_t dash = rest.find('-');
  if (dash == std::string::npos || dash == 0 || dash + 1 == rest.size() || dash > 9) return 0;
  for (size_t i = 0; i < rest.size(); ++i) {
    if (i != dash && (rest[i] < '0' || rest[i] > '9')) return 0;
  }
  return static_cast<pid_t>(std::stol(rest.substr(0, dash)));
}

bool ProcessIsGone(pid_t pid) { return ::kill(pid, 0) != 0 && errno == ESRCH; }

}  // namespace

std::vector<std::filesystem::path> RemoveStaleTemporaries(const std::filesystem::path& target) {
  std::vector<std::filesystem::path> removed;
  const std::string target_name = target.filename().string();
  if (target_name.empty()) return removed;
  const std::filesystem::path folder =
      target.parent_path().empty() ? std::filesystem::path(".") : target.parent_path();
  std::error_code error;
  std::filesystem::directory_iterator it(folder, error);
  if (error) return removed;
  for (const std::filesystem::directory_entry& entry : it) {
    const pid_t owner = TemporaryOwner(entry.path().filename().string(), target_name);
    if (owner <= 0 || owner == ::getpid() || !ProcessIsGone(owner)) continue;
    std::error_code remove_error;
    std::filesystem::remove_all(entry.path(), remove_error);
    if (!remove_error) removed.push_back(entry.path());
  }
  return removed;
}

void RequireWritableFileTarget(const std::filesystem::path& target, std::string_view what) {
  struct stat info {};
  if (::lstat(target.c_str(), &info) != 0) {
    if (errno == ENOENT) return;
    throw IoError("cannot inspect the output path: " + ErrnoText(), {target.string()});
  }
  if (S_ISREG(info.st_mode)) return;
  const char* kind = S_ISLNK(info.st_mode)    ? "a symbolic link"
                     : S_ISDIR(info.st_mode)  ? "a folder"
                     : S_ISFIFO(info.st_mode) ? "a FIFO"
                     : S_ISSOCK(info.st_mode) ? "a socket"
                     : S_ISCHR(info.st_mode)  ? "a character device"
                     : S_ISBLK(info.st_mode)  ? "a block device"
                                              : "not a regular file";
  const std::string name = what.empty() ? std::string("the output file") : std::string(what);
  throw IoError(name + ": " +
                    ExpectedFound("a regular file or a path that does not exist yet", kind) +
                    "; refusing to replace it",
                {target.string()});
}

std::filesystem::path TemporaryPathFor(const std::filesystem::path& target) {
  static std::atomic<unsigned> counter{0};
  const std::string name = "." + target.filename().string() + ".tmp-" +
                           std::to_string(::getpid()) + "-" + std::to_string(counter++);
  return target.parent_path() / name;
}

void WriteAtomically(const std::filesystem::path& target,
                     const std::function<void(const std::filesystem::path& temporary)>& write) {
  RequireWritableFileTarget(target);
  RemoveStaleTemporaries(target);
  const std::filesystem::path parent = target.parent_path();
  std::error_code error;
  if (!parent.empty()) {
    std::filesystem::create_directories(parent, error);
    if (error) throw IoError("cannot create folder: " + error.message(), {parent.string()});
  }
  const std::filesystem::path temporary = TemporaryPathFor(target);
  try {
    write(temporary);
    SyncFile(temporary);
    std::filesystem::rename(temporary, target, error);
    if (error) {
      throw IoError("cannot move " + temporary.string() + " into place: " + error.message(),
                    {target.string()});
    }
  } catch (...) {
    std::filesystem::remove(temporary, error);
    throw;
  }
}

void WriteFileAtomically(const std::filesystem::path& target, std::string_view content) {
  WriteAtomically(target, [&](const std::filesystem::path& temporary) {
    std::ofstream out(temporary, std::ios::binary | std::ios::trunc);
    if (!out) throw IoError("cannot create file: " + ErrnoText(), {temporary.string()});
    out.write(content.data(), static_cast<std::streamsize>(content.size()));
    out.close();
    if (!out) throw IoError("cannot write file: " + ErrnoText(), {temporary.string()});
  });
}


}  // namespace woc
