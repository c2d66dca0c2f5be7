// Tar archives written byte by byte for the tests that read them: ustar headers with a correct
// checksum, GNU long names and base-256 sizes. A test damages an archive by editing the bytes.
#pragma once

#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include "test_support.h"

namespace woc::testing {

enum class TarSizeField { kOctal, kBase256 };

// `value` as `width - 1` octal digits and a NUL, as ustar numeric fields are written.
inline std::string TarOctal(uint64_t value, size_t width) {
  std::string digits(width - 1, '0');
  for (size_t i = width - 1; i-- > 0;) {
    digits[i] = static_cast<char>('0' + (value & 7));
    value >>= 3;
  }
  return digits + '\0';
}

// Writes the checksum of a 512-byte header after a test changed it: the sum of its bytes as
// unsigned chars, or as signed chars as some old tars summed them.
inline void SetTarChecksum(std::string* header, bool signed_sum = false) {
  header->replace(148, 8, std::string(8, ' '));
  int64_t sum = 0;
  for (const char c : *header) {
    sum += signed_sum ? static_cast<signed char>(c) : static_cast<unsigned char>(c);
  }
  header->replace(148, 7, TarOctal(static_cast<uint64_t>(sum), 7));
}

// One 512-byte ustar header with a correct checksum. `size` is what the header claims, whatever
// data a test puts after it; `name` is cut at 100 bytes.
inline std::string TarHeader(const std::string& name,
                             uint64_t size,
                             char type = '0',
                             TarSizeField size_field = TarSizeField::kOctal) {
  std::string header(512, '\0');
  header.replace(0, std::min<size_t>(name.size(), 100), name.substr(0, 100));
  header.replace(100, 8, TarOctal(0644, 8));
  header.replace(108, 8, TarOctal(0, 8));
  header.replace(116, 8, TarOctal(0, 8));
  if (size_field == TarSizeField::kOctal) {
    header.replace(124, 12, TarOctal(size, 12));
  } else {
    header[124] = static_cast<char>(0x80);
    for (size_t i = 135; i > 124; --i, size >>= 8) header[i] = static_cast<char>(size & 0xFF);
  }
  header.replace(136, 12, TarOctal(0, 12));
  header[156] = type;
  header.replace(257, 6, std::string("ustar\0", 6));
  header.replace(263, 2, "00");
  SetTarChecksum(&header);
  return header;
}

inline std::string TarPadding(size_t data_size) {
  return std::string((512 - data_size % 512) % 512, '\0');
}

// A member: its header, its data and the padding to 512 bytes. A name longer than 100 bytes is
// given in a GNU long-name record ('L') before the header, as GNU tar writes it.
inline std::string TarMemberBytes(const std::string& name,
                                  const std::string& data,
                                  char type = '0',
                                  TarSizeField size_field = TarSizeField::kOctal) {
  std::string bytes;
  if (name.size() > 100) {
    const std::string record = name + '\0';
    bytes += TarHeader("././@LongLink", record.size(), 'L') + record + TarPadding(record.size());
  }
  return bytes + TarHeader(name, data.size(), type, size_field) + data + TarPadding(data.size());
}

// The two zero blocks that end an archive.
inline std::string TarEndBlocks() { return std::string(1024, '\0'); }

// A complete archive of regular files (type '0').
inline void WriteTar(const std::filesystem::path& path,
                     const std::vector<std::pair<std::string, std::string>>& members) {
  std::string tar;
  for (const auto& [name, data] : members) tar += TarMemberBytes(name, data);
  WriteTextFile(path, tar + TarEndBlocks());
}

}  // namespace woc::testing
