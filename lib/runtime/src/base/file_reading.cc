#include "woc/runtime/base/file_reading.h"

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include "woc/runtime/base/error.h"

namespace woc {
namespace {

std::string ErrnoText() { return std::strerror(errno); }

std::string Bytes(int64_t count) { return std::to_string(count) + " bytes"; }

InputError TooLarge(const std::filesystem::path& path,
                    int64_t max_bytes,
                    const std::string& found) {
  return InputError(ExpectedFound("a file of at most " + Bytes(max_bytes), found), {path.string()});
}

const char* KindOf(mode_t mode) {
  if (S_ISFIFO(mode)) return "a FIFO";
  if (S_ISSOCK(mode)) return "a socket";
  if (S_ISCHR(mode)) return "a character device";
  if (S_ISBLK(mode)) return "a block device";
  return "not a regular file";
}

// "is a FIFO; expected a regular file", with `what` (an option) in front when given.
IoError NotRegular(const std::filesystem::path& path, mode_t mode, std::string_view what) {
  if (S_ISDIR(mode)) return IoError("is a folder; expected a file", {path.string()});
  std::string reason = what.empty() ? std::string() : std::string(what) + ": ";
  reason += std::string("is ") + KindOf(mode) + "; expected a regular file";
  return IoError(reason, {path.string()});
}

// Opens `path` for reading without blocking on it: O_NONBLOCK makes opening a FIFO return at
// once, and fstat then refuses it. Returns the descriptor and the file's size.
int OpenRegularFile(const std::filesystem::path& path, int64_t& size) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) throw IoError("cannot open file: " + ErrnoText(), {path.string()});
  struct stat info {};
  if (::fstat(fd, &info) != 0 || !S_ISREG(info.st_mode)) {
    const int saved = errno;
    const mode_t mode = info.st_mode;
    ::close(fd);
    if (mode == 0) {
      errno = saved;
      throw IoError("cannot inspect file: " + ErrnoText(), {path.string()});
    }
    throw NotRegular(path, mode, "");
  }
  size = static_cast<int64_t>(info.st_size);
  return fd;
}

// read() that retries when a signal interrupts it; -1 only on a real error.
ssize_t ReadSome(int fd, char* data, size_t size) {
  ssize_t count = 0;
  do {
    count = ::read(fd, data, size);
  } while (count < 0 && errno == EINTR);
  return count;
}

class FileCloser {
 public:
  explicit FileCloser(int fd) : fd_(fd) {}
  ~FileCloser() { ::close(fd_); }
  FileCloser(const FileCloser&) = delete;
  FileCloser& operator=(const FileCloser&) = delete;

 private:
  int fd_;
};

}  // namespace

void RequireRegularInputFile(const std::filesystem::path& path, std::string_view what) {
  struct stat info {};
  if (::stat(path.c_str(), &info) != 0) return;  // The reader says what is missing.
  if (!S_ISREG(info.st_mode)) throw NotRegular(path, info.st_mode, what);
}

std::string ReadFile(const std::filesystem::path& path, int64_t max_bytes) {
  int64_t size = 0;
  const int fd = OpenRegularFile(path, size);
  const FileCloser closer(fd);
  if (size > max_bytes) throw TooLarge(path, max_bytes, Bytes(size));
  std::string content;
  content.reserve(static_cast<size_t>(size));
  // A size of 0 may be a lie (/proc): read up to one byte past the cap to tell.
  char chunk[1 << 16];
  while (true) {
    const int64_t room = max_bytes + 1 - static_cast<int64_t>(content.size());
    const ssize_t count =
        ReadSome(fd, chunk, static_cast<size_t>(std::min<int64_t>(room, sizeof(chunk))));
    if (count < 0) throw IoError("cannot read file: " + ErrnoText(), {path.string()});
    if (count == 0) break;
    content.append(chunk, static_cast<size_t>(count));
    if (static_cast<int64_t>(content.size()) > max_bytes) {
      throw TooLarge(path, max_bytes, "more than that");
    }
  }
  return content;
}

LineReader::LineReader(const std::filesystem::path& path,
                       int64_t max_line_bytes,
                       int64_t max_file_bytes)
    : path_(path), max_line_bytes_(max_line_bytes), max_file_bytes_(max_file_bytes) {
  int64_t size = 0;
  fd_ = OpenRegularFile(path, size);
  if (size > max_file_bytes_) {
    ::close(fd_);
    fd_ = -1;
    throw TooLarge(path, max_file_bytes_, Bytes(size));
  }
}

LineReader::~LineReader() {
  if (fd_ >= 0) ::close(fd_);
}

// Appends the next chunk to buffer_ after dropping what was consumed; false at the end.
bool LineReader::Fill() {
  if (at_end_) return false;
  buffer_.erase(0, start_);
  start_ = 0;
  char chunk[1 << 16];
  const ssize_t count = ReadSome(fd_, chunk, sizeof(chunk));
  if (count < 0) throw IoError("cannot read file: " + ErrnoText(), {path_.string()});
  if (count == 0) {
    at_end_ = true;
    return false;
  }
  bytes_read_ += count;
  if (bytes_read_ > max_file_bytes_) throw TooLarge(path_, max_file_bytes_, "more than that");
  buffer_.append(chunk, static_cast<size_t>(count));
  return true;
}

bool LineReader::Next(std::string& line) {
  size_t searched = start_;
  while (true) {
    const size_t end = buffer_.find('\n', searched);
    const size_t length = (end == std::string::npos ? buffer_.size() : end) - start_;
    if (static_cast<int64_t>(length) > max_line_bytes_) {
      throw InputError(ExpectedFound("a line of at most " + Bytes(max_line_bytes_), "a longer one"),
                       {path_.string(), line_number_ + 1});
    }
    if (end != std::string::npos) {
      line.assign(buffer_, start_, length);
      start_ = end + 1;
      break;
    }
    searched = buffer_.size() - start_;  // Fill() moves the unread part to the front.
    if (!Fill()) {
      if (start_ == buffer_.size()) return false;
      line.assign(buffer_, start_, std::string::npos);
      start_ = buffer_.size();
      break;
    }
  }
  if (!line.empty() && line.back() == '\r') line.pop_back();
  ++line_number_;
  return true;
}

}  // namespace woc
