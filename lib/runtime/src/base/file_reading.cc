#include "woc/runtime/base/file_reading.h"

#include <cerrno>
#include <cstring>
#include <fstream>
#include <system_error>

#include "woc/runtime/base/error.h"

namespace woc {
namespace {

InputError TooLarge(const std::filesystem::path& path, int64_t max_bytes, const std::string& found) {
  return InputError(
      ExpectedFound("a file of at most " + std::to_string(max_bytes) + " bytes", found),
      {path.string()});
}

}  // namespace

std::string ReadFile(const std::filesystem::path& path, int64_t max_bytes) {
  std::error_code error;
  // An ifstream opens a folder without complaint on Linux and then reads nothing, which would
  // surface later as "not valid JSON" or a truncated file.
  if (std::filesystem::is_directory(path, error)) {
    throw IoError("is a folder; expected a file", {path.string()});
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError(std::string("cannot open file: ") + std::strerror(errno), {path.string()});
  // The size of a regular file is known before reading; a pipe or device reports none and is
  // read up to the limit instead.
  const auto size = std::filesystem::file_size(path, error);
  if (!error && static_cast<uint64_t>(size) > static_cast<uint64_t>(max_bytes)) {
    throw TooLarge(path, max_bytes, std::to_string(size) + " bytes");
  }
  std::string content;
  if (!error) content.reserve(static_cast<size_t>(size));
  char chunk[1 << 16];
  while (in.read(chunk, sizeof(chunk)) || in.gcount() > 0) {
    content.append(chunk, static_cast<size_t>(in.gcount()));
    if (static_cast<int64_t>(content.size()) > max_bytes) {
      throw TooLarge(path, max_bytes, "more than that");
    }
  }
  if (in.bad())
    throw IoError(std::string("cannot read file: ") + std::strerror(errno), {path.string()});
  return content;
}

}  // namespace woc
