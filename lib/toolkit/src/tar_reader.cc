#include "woc/toolkit/tar_reader.h"

#include <algorithm>
#include <cstring>
#include <fstream>

#include "woc/runtime/error.h"

namespace woc {
namespace {

constexpr size_t kBlock = 512;

std::string HeaderString(const unsigned char* field, size_t size) {
  size_t length = 0;
  while (length < size && field[length] != 0) ++length;
  return std::string(reinterpret_cast<const char*>(field), length);
}

std::string WithoutDotSlash(std::string name) {
  while (name.rfind("./", 0) == 0) name.erase(0, 2);
  return name;
}

bool ChecksumMatches(const unsigned char* header) {
  unsigned sum = 0;
  for (size_t i = 0; i < kBlock; ++i) sum += (i >= 148 && i < 156) ? ' ' : header[i];
  unsigned stored = 0;
  size_t i = 148;
  while (i < 156 && header[i] == ' ') ++i;
  for (; i < 156 && header[i] >= '0' && header[i] <= '7'; ++i)
    stored = stored * 8 + (header[i] - '0');
  return sum == stored;
}

// Octal, or GNU base-256 when the top bit is set.
std::optional<uint64_t> MemberSize(const unsigned char* field) {
  if (field[0] & 0x80) {
    uint64_t size = field[0] & 0x7F;
    for (int i = 1; i < 12; ++i) {
      if (size >> 56 != 0) return std::nullopt;
      size = size << 8 | field[i];
    }
    return size;
  }
  uint64_t size = 0;
  int i = 0;
  while (i < 12 && field[i] == ' ') ++i;
  for (; i < 12 && field[i] != 0 && field[i] != ' '; ++i) {
    if (field[i] < '0' || field[i] > '7') return std::nullopt;
    size = size * 8 + (field[i] - '0');
  }
  return size;
}

}  // namespace

TarIndex::TarIndex(const std::filesystem::path& archive) : archive_(archive) {
  std::ifstream in(archive, std::ios::binary);
  if (!in) throw IoError("cannot open tar archive", {archive.string()});
  std::error_code error;
  const uint64_t file_size = std::filesystem::file_size(archive, error);
  if (error) throw IoError("cannot read tar archive: " + error.message(), {archive.string()});
  unsigned char header[kBlock];
  std::string long_name;
  uint64_t offset = 0;
  while (true) {
    in.seekg(static_cast<std::streamoff>(offset));
    in.read(reinterpret_cast<char*>(header), kBlock);
    if (in.gcount() == 0 && offset > 0) break;  // No end-of-archive blocks: tolerated.
    if (static_cast<size_t>(in.gcount()) != kBlock) {
      throw InputError(ExpectedFound("a 512-byte tar header at byte " + std::to_string(offset),
                                     std::to_string(in.gcount()) + " bytes"),
                       {archive.string()});
    }
    if (std::all_of(header, header + kBlock, [](unsigned char c) { return c == 0; })) break;
    if (!ChecksumMatches(header)) {
      throw InputError(ExpectedFound("a tar header at byte " + std::to_string(offset),
                                     "a wrong header checksum (not a tar archive?)"),
                       {archive.string()});
    }
    const std::optional<uint64_t> size = MemberSize(header + 124);
    if (!size || *size > file_size) {
      throw InputError(
          ExpectedFound("a member size within the archive at byte " + std::to_string(offset),
                        "a malformed or absurd size field"),
          {archive.string()});
    }
    const uint64_t data_offset = offset + kBlock;
    const uint64_t padded = (*size + kBlock - 1) / kBlock * kBlock;
    const char type = static_cast<char>(header[156]);
    offset = data_offset + padded;
    if (type == 'L') {
      // GNU long name: the data holds the next member's name.
      if (*size > 65536) {
        throw InputError(ExpectedFound("a long name of at most 65536 bytes", std::to_string(*size)),
                         {archive.string()});
      }
      long_name.assign(*size, '\0');
      in.read(long_name.data(), static_cast<std::streamsize>(*size));
      if (static_cast<uint64_t>(in.gcount()) != *size) {
        throw InputError("tar archive ends inside a long name", {archive.string()});
      }
      long_name = long_name.c_str();
      continue;
    }
    std::string name = long_name;
    long_name.clear();
    if (name.empty()) {
      name = HeaderString(header, 100);
      const std::string prefix = HeaderString(header + 345, 155);
      if (std::memcmp(header + 257, "ustar", 5) == 0 && !prefix.empty()) {
        name = prefix + "/" + name;
      }
    }
    if (type == '0' || type == '\0' || type == '7') {
      TarMember member{WithoutDotSlash(name), data_offset, *size};
      members_[member.name] = member;
    }
  }
}

std::optional<TarMember> TarIndex::Find(const std::string& name) const {
  const auto it = members_.find(WithoutDotSlash(name));
  if (it == members_.end()) return std::nullopt;
  return it->second;
}

std::string TarIndex::Read(const TarMember& member, uint64_t max_bytes) const {
  const ErrorContext where(archive_.string(), 0, "member '" + member.name + "'");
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
