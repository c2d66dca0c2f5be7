// SHA-256 (FIPS 180-4), used to name model files, images and bundle parts by content. Part of
// the runtime so a vehicle can verify a bundle without OpenSSL.
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>

namespace woc {

// Incremental hashing: Update() any number of times, then HexDigest() once.
class Sha256 {
 public:
  Sha256();
  void Update(const void* data, size_t size);
  void Update(std::string_view data) { Update(data.data(), data.size()); }
  // The digest as 64 lower-case hex digits. Ends the hash; the object must not be updated after.
  std::string HexDigest();

 private:
  void ProcessBlock(const uint8_t* block);

  uint32_t state_[8];
  uint8_t buffer_[64];
  size_t buffer_size_ = 0;
  uint64_t total_bytes_ = 0;
};

// SHA-256 of a byte string, as 64 lower-case hex digits.
std::string Sha256Hex(std::string_view data);

// SHA-256 of a file's content. Throws IoError naming the file when it cannot be read.
std::string Sha256OfFile(const std::filesystem::path& path);

// True when `text` is 64 hex digits (either case).
bool IsSha256Hex(std::string_view text);

}  // namespace woc
