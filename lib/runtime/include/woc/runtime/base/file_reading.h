// Reading whole files, with errors that say what is wrong with the path.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>

namespace woc {

// Largest file ReadFile reads unless told otherwise: above the largest model weights woc knows
// (CaffeNet's 233 MB) with room to spare, and far below what would exhaust a truck's memory.
inline constexpr int64_t kMaxReadFileBytes = int64_t{1} << 30;  // 1 GiB

// Reads a whole file as bytes. Throws IoError naming the file when it is missing, a folder
// ("is a folder; expected a file"), unreadable (the system's reason) or cut short while read,
// and InputError when it is larger than `max_bytes` (checked before anything is read).
std::string ReadFile(const std::filesystem::path& path, int64_t max_bytes = kMaxReadFileBytes);

}  // namespace woc
