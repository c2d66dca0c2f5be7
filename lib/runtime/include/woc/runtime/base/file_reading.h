// Reading files that come from outside woc, bounded by what each kind of file can be.
//
// Every read here refuses what is not a regular file (a FIFO, socket or device would block or
// never end) without blocking on it, refuses a regular file above the cap from its size before
// reading a byte, and never takes more than the cap plus one byte even when the size lies (a
// /proc file reports 0). Files of lines are streamed: memory is bounded by one line.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>

namespace woc {

// Caps by kind of file, in bytes. Each is far above what woc or a user writes for that kind and
// far below what would exhaust a truck's memory.
//
// Model weights: above the largest woc knows (CaffeNet's 233 MB) with room to spare.
inline constexpr int64_t kMaxReadFileBytes = int64_t{1} << 30;  // 1 GiB
// One image file (JPEG, PNG...): image_check bounds the pixels; this bounds the bytes first.
inline constexpr int64_t kMaxImageFileBytes = int64_t{256} << 20;  // 256 MiB
// A settings file: --config, calibration.json, a model description, int8 ranges.
inline constexpr int64_t kMaxSettingsFileBytes = int64_t{4} << 20;  // 4 MiB
// A size table (--size-table): a few classes with a handful of numbers each.
inline constexpr int64_t kMaxSizeTableBytes = int64_t{1} << 20;  // 1 MiB
// A JSON file that woc writes (a bundle's manifest.json with the linear models' weights as
// text, a summary): a few MB at most.
inline constexpr int64_t kMaxJsonFileBytes = int64_t{16} << 20;  // 16 MiB
// A list read whole (a rejects file): ids and reasons, one a line.
inline constexpr int64_t kMaxListFileBytes = int64_t{64} << 20;  // 64 MiB
// One line of a file of lines (manifests, index.jsonl, URL lists, groundtruth.txt).
inline constexpr int64_t kMaxLineBytes = int64_t{1} << 20;  // 1 MiB

// Reads a whole file as bytes. Throws IoError naming the file when it is missing, a folder
// ("is a folder; expected a file"), not a regular file ("is a FIFO; expected a regular file"),
// unreadable (the system's reason) or cut short while read, and InputError stating the cap and
// the size found when it is larger than `max_bytes` (checked before anything is read).
std::string ReadFile(const std::filesystem::path& path, int64_t max_bytes = kMaxReadFileBytes);

// Throws IoError naming `path` (and `what`, e.g. "--groups", when given) unless it is a regular
// file or a link to one, without opening it: "is a FIFO; expected a regular file". A missing
// path is left to the reader, whose message says so.
void RequireRegularInputFile(const std::filesystem::path& path, std::string_view what = "");

// Reads a file line by line, keeping one line in memory. Lines end at '\n'; a '\r' before it
// is dropped; a last line without '\n' counts. Refuses what ReadFile refuses (not a regular
// file, unreadable) when constructed, and throws InputError naming the file and line number
// when a line is longer than `max_line_bytes`, or when the file grows beyond `max_file_bytes`.
class LineReader {
 public:
  explicit LineReader(const std::filesystem::path& path,
                      int64_t max_line_bytes = kMaxLineBytes,
                      int64_t max_file_bytes = int64_t{16} << 30);
  ~LineReader();
  LineReader(const LineReader&) = delete;
  LineReader& operator=(const LineReader&) = delete;

  // The next line into `line`; false at the end of the file.
  bool Next(std::string& line);
  // 1-based number of the line Next returned last (0 before the first).
  int64_t line_number() const { return line_number_; }
  const std::filesystem::path& path() const { return path_; }

 private:
  bool Fill();

  std::filesystem::path path_;
  int fd_ = -1;
  int64_t max_line_bytes_;
  int64_t max_file_bytes_;
  int64_t bytes_read_ = 0;
  int64_t line_number_ = 0;
  std::string buffer_;
  size_t start_ = 0;  // Where the unread part of buffer_ begins.
  bool at_end_ = false;
};

}  // namespace woc
