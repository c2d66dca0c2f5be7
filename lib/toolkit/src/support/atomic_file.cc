#include "woc/toolkit/support/atomic_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>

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

}  // namespace

std::filesystem::path TemporaryPathFor(const std::filesystem::path& target) {
  static std::atomic<unsigned> counter{0};
  const std::string name = "." + target.filename().string() + ".tmp-" +
                           std::to_string(::getpid()) + "-" + std::to_string(counter++);
  return target.parent_path() / name;
}

void WriteAtomically(const std::filesystem::path& target,
                     const std::function<void(const std::filesystem::path& temporary)>& write) {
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
