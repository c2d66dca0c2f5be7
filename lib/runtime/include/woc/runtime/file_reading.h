// Reading whole files, with errors that say what is wrong with the path.
#pragma once

#include <filesystem>
#include <string>

namespace woc {

// Reads a whole file as bytes. Throws IoError naming the file when it is missing, a folder
// ("is a folder; expected a file"), unreadable (the system's reason) or cut short while read.
std::string ReadFile(const std::filesystem::path& path);

}  // namespace woc
