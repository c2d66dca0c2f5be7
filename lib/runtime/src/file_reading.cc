#include "woc/runtime/file_reading.h"

#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>
#include <system_error>

#include "woc/runtime/error.h"

namespace woc {

std::string ReadFile(const std::filesystem::path& path) {
  std::error_code error;
  // An ifstream opens a folder without complaint on Linux and then reads nothing, which would
  // surface later as "not valid JSON" or a truncated file.
  if (std::filesystem::is_directory(path, error)) {
    throw IoError("is a folder; expected a file", {path.string()});
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError(std::string("cannot open file: ") + std::strerror(errno), {path.string()});
  std::ostringstream content;
  content << in.rdbuf();
  if (in.bad())
    throw IoError(std::string("cannot read file: ") + std::strerror(errno), {path.string()});
  return content.str();
}

}  // namespace woc
