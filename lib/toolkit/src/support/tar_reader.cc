#include "woc/toolkit/support/tar_reader.h"

#include <algorithm>
#include <array>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/file_reading.h"
#include "woc/runtime/base/json_input.h"

namespace woc {
namespace {

constexpr uint64_t kBlock = 512;

// Header fields (offset, length) of POSIX ustar, which GNU and V7 headers share where used here.
constexpr size_t kNameAt = 0, kNameLength = 100;
constexpr size_t kSizeAt = 124, kSizeLength = 12;
constexpr size_t kChecksumAt = 148, kChecksumLength = 8;
constexpr size_t kTypeAt = 156;
constexpr size_t kMagicAt = 257;
constexpr size_t kPrefixAt = 345, kPrefixLength = 155;

using Header = std::array<unsigned char, kBlock>;

std::string FieldText(const Header& header, size_t at, size_t length) {
  const unsigned char* field = header.data() + at;
  size_t used = 0;
  while (used < length && field[used] != 0) ++used;
  return std::string(reinterpret_cast<const char*>(field), used);
}

std::string WithoutDotSlash(std::string name) {
  size_t start = 0;
  while (name.compare(start, 2, "./") == 0) start += 2;
  return name.erase(0, start);
}

std::string QuotedName(const std::string& name) {
  return DescribeJson(nlohmann::json(name.substr(0, 480)), 120);
}

std::optional<uint64_t> ParseOctal(const unsigned char* field, size_t length) {
  size_t i = 0;
  while (i < length && field[i] == ' ') ++i;
  uint64_t value = 0;
  for (; i < length && field[i] >= '0' && field[i] <= '7'; ++i) {
    if (value >> 61 != 0) return std::nullopt;
    value = value * 8 + (field[i] - '0');
  }
  for (; i < length; ++i) {
    if (field[i] != ' ' && field[i] != 0) return std::nullopt;
  }
  return value;
}

// GNU base-256 (first byte 0x80, then big-endian) is how GNU tar stores sizes of 8 GiB and more.
std::optional<uint64_t> ParseSize(const Header& header) {
  const unsigned char* field = header.data() + kSizeAt;
  if ((field[0] & 0x80) == 0) return ParseOctal(field, kSizeLength);
  if ((field[0] & 0x40) != 0) return std::nullopt;  // Negative.
  uint64_t value = field[0] & 0x3F;
  for (size_t i = 1; i < kSizeLength; ++i) {
    if (value >> 56 != 0) return std::nullopt;
    value = value << 8 | field[i];
  }
  return value;
}

// Some old tars summed signed chars; GNU tar accepts either sum, and so do we.
bool ChecksumMatches(const Header& header) {
  const std::optional<uint64_t> stored = ParseOctal(header.data() + kChecksumAt, kChecksumLength);
  if (!stored) return false;
  int64_t unsigned_sum = 0;
  int64_t signed_sum = 0;
  for (size_t i = 0; i < kBlock; ++i) {
    const bool in_field = i >= kChecksumAt && i < kChecksumAt + kChecksumLength;
    const unsigned char byte = in_field ? ' ' : header[i];
    unsigned_sum += byte;
    signed_sum += static_cast<signed char>(byte);
  }
  const auto sum = static_cast<int64_t>(*stored);
  return sum == unsigned_sum || sum == signed_sum;
}

std::string UstarName(const Header& header) {
  std::string name = FieldText(header, kNameAt, kNameLength);
  // GNU headers ("ustar  ") keep other data where POSIX keeps the prefix.
  if (std::memcmp(header.data() + kMagicAt, "ustar\0", 6) == 0) {
    const std::string prefix = FieldText(header, kPrefixAt, kPrefixLength);
    if (!prefix.empty()) name = prefix + "/" + name;
  }
  return name;
}

bool IsRegularFile(char type, const std::string& name) {
  if (type != '0' && type != '\0' && type != '7') return false;
  return !name.empty() && name.back() != '/';
}

// One pass over the headers of an archive; collects the regular-file members, duplicates too.
class HeaderScan {
 public:
  explicit HeaderScan(const std::filesystem::path& archive)
      : archive_(archive), in_(archive, std::ios::binary) {
    if (!in_) throw IoError("cannot open tar archive", {archive.string()});
    std::error_code error;
    file_size_ = std::filesystem::file_size(archive, error);
    if (error) throw IoError("cannot read tar archive: " + error.message(), {archive.string()});
    if (file_size_ == 0) {
      throw InputError("not a tar archive: the file is empty", {archive.string()});
    }
  }

  std::vector<TarMember> Run() {
    std::vector<TarMember> regular;
    std::optional<std::string> long_name;
    uint64_t long_name_at = 0;
    while (offset_ < file_size_) {  // Ending here, without zero blocks, is accepted.
      const std::optional<Header> read = ReadHeader();
      if (!read) break;
      const Header& header = *read;
      const char type = static_cast<char>(header[kTypeAt]);
      const bool extension = type == 'K' || type == 'x' || type == 'g';
      std::string name = long_name && !extension ? *long_name : UstarName(header);
      const uint64_t size = CheckedSize(header, name);
      const uint64_t data_at = offset_ + kBlock;
      if (type == 'L') {
        long_name = ReadLongName(data_at, size);
        long_name_at = offset_;
      } else if (!extension) {
        long_name.reset();
        name = WithoutDotSlash(std::move(name));
        if (name.size() > kMaxTarNameBytes) RefuseName("a member name of", name.size());
        if (IsRegularFile(type, name)) regular.push_back({std::move(name), data_at, size});
      }
      offset_ = data_at + (size + kBlock - 1) / kBlock * kBlock;
    }
    if (long_name) {
      offset_ = long_name_at;
      Fail("corrupt tar archive: the GNU long name here is not followed by a member");
    }
    return regular;
  }

 private:
  [[noreturn]] void Fail(const std::string& reason) const {
    throw InputError(reason, {archive_.string(), 0, "byte " + std::to_string(offset_)});
  }

  [[noreturn]] void RefuseName(const std::string& what, uint64_t bytes) const {
    Fail("tar member name too long: " +
         ExpectedFound("at most " + std::to_string(kMaxTarNameBytes) + " bytes",
                       what + " " + std::to_string(bytes) + " bytes"));
  }

  // The header at offset_ with its checksum checked, or nullopt for the zero block that ends
  // the archive.
  std::optional<Header> ReadHeader() {
    const uint64_t left = file_size_ - offset_;
    if (left < kBlock) {
      Fail(std::string(offset_ == 0 ? "not a tar archive: " : "truncated tar archive: ") +
           ExpectedFound("a 512-byte header", std::to_string(left) + " bytes"));
    }
    Header header;
    in_.seekg(static_cast<std::streamoff>(offset_));
    in_.read(reinterpret_cast<char*>(header.data()), kBlock);
    if (static_cast<uint64_t>(in_.gcount()) != kBlock) {
      throw IoError("cannot read tar archive at byte " + std::to_string(offset_),
                    {archive_.string()});
    }
    if (std::all_of(header.begin(), header.end(), [](unsigned char c) { return c == 0; })) {
      return std::nullopt;
    }
    if (!ChecksumMatches(header)) {
      Fail(offset_ == 0 ? "not a tar archive: the header checksum does not match"
                        : "corrupt tar archive: the header checksum does not match");
    }
    return header;
  }

  // Before anything is read or allocated: the data and its padding must lie inside the file.
  uint64_t CheckedSize(const Header& header, const std::string& name) const {
    const std::optional<uint64_t> size = ParseSize(header);
    if (!size) {
      Fail("corrupt tar archive: member " + QuotedName(name) +
           " has a size field that is neither octal nor base-256");
    }
    const uint64_t left = file_size_ - offset_ - kBlock;
    if (*size > left || (*size + kBlock - 1) / kBlock * kBlock > left) {
      Fail("truncated tar archive: member " + QuotedName(name) + " needs " + std::to_string(*size) +
           " bytes of data (padded to 512), the file has " + std::to_string(left) +
           " after its header");
    }
    return *size;
  }

  std::string ReadLongName(uint64_t data_at, uint64_t size) {
    // The record holds the name and its NUL.
    if (size > kMaxTarNameBytes + 1) RefuseName("a GNU long name record of", size);
    std::string name(size, '\0');
    in_.seekg(static_cast<std::streamoff>(data_at));
    in_.read(name.data(), static_cast<std::streamsize>(size));
    if (static_cast<uint64_t>(in_.gcount()) != size) {
      throw IoError("cannot read tar archive at byte " + std::to_string(data_at),
                    {archive_.string()});
    }
    return name.c_str();  // The name ends at its NUL.
  }

  std::filesystem::path archive_;
  std::ifstream in_;
  uint64_t file_size_ = 0;
  uint64_t offset_ = 0;  // Of the header being read.
};

}  // namespace

TarIndex::TarIndex(const std::filesystem::path& archive) : archive_(archive) {
  RequireRegularInputFile(archive);  // Opening a FIFO would block; a device has no end.
  const std::vector<TarMember> regular = HeaderScan(archive).Run();
  std::map<std::string, size_t> last;
  for (size_t i = 0; i < regular.size(); ++i) last[regular[i].name] = i;
  for (size_t i = 0; i < regular.size(); ++i) {
    if (last.at(regular[i].name) != i) continue;
    position_of_name_[regular[i].name] = members_.size();
    members_.push_back(regular[i]);
  }
}

std::optional<TarMember> TarIndex::Find(const std::string& name) const {
  const auto it = position_of_name_.find(WithoutDotSlash(name));
  if (it == position_of_name_.end()) return std::nullopt;
  return members_[it->second];
}

std::string TarIndex::Read(const TarMember& member, uint64_t max_bytes) const {
  const ErrorContext where(archive_.string(), 0, "member " + QuotedName(member.name));
  if (member.size > max_bytes) {
    throw InputError(ExpectedFound("at most " + std::to_string(max_bytes) + " bytes",
                                   std::to_string(member.size)),
                     where);
  }
  std::ifstream in(archive_, std::ios::binary);
  if (!in) throw IoError("cannot open tar archive", where);
  in.seekg(static_cast<std::streamoff>(member.offset));
  std::string data(member.size, '\0');
  in.read(data.data(), static_cast<std::streamsize>(member.size));
  if (static_cast<uint64_t>(in.gcount()) != member.size) {
    throw InputError(ExpectedFound(std::to_string(member.size) + " bytes of data",
                                   std::to_string(in.gcount()) + " (the archive ends early)"),
                     where);
  }
  return data;
}

}  // namespace woc
