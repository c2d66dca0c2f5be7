// Reading members of a local tar archive, e.g. an ImageNet synset tar. This is woc's one tar
// reader: the importers list an archive's images with it and the dataset build and review read
// them with it, so every command agrees on what an archive holds.
//
// The rules:
//  * Formats: POSIX ustar (the name is prefix + "/" + name when the magic is "ustar\0"), GNU
//    (magic "ustar  ") and old V7 headers. Sizes are octal (leading spaces, trailing spaces or
//    NULs allowed) or GNU base-256 (first byte 0x80); a negative base-256 size is refused.
//  * Regular files are the types '0', '\0' (old tar) and '7' (contiguous file, which every tar
//    reads as a regular file). A regular-file name ending in '/' is a directory, as old tar
//    wrote them. Directories, links ('1', '2'), devices, FIFOs and all other types are skipped.
//  * A GNU long name ('L') names the next header's member; it may be at most kMaxTarNameBytes
//    bytes, checked before it is read, and must be followed by a member. 'K' (long link
//    target), pax ('x', 'g') and other extension records are skipped: a name given only in a pax
//    header is not seen, the member is found under its ustar name.
//  * Names: a leading "./" (repeated) is removed, nothing else is changed. Names are only looked
//    up, never used as output paths, so "../x" or "/etc/x" is harmless. A name that is empty
//    after that is skipped. When a name occurs twice the last member wins, as when tar extracts.
//  * Every header's checksum is checked (the unsigned sum, or the signed sum that some old tars
//    wrote). A wrong checksum in the first header means the file is not a tar archive; in a
//    later header the archive is corrupt.
//  * A member's size is checked against the file before anything is allocated or read: its
//    data, padded to 512 bytes, must lie inside the file.
//  * End of archive: the first all-zero header block ends it (one block is enough; what follows
//    is not read). An archive that ends exactly where a header would start, without zero
//    blocks, is accepted like a complete one (GNU tar reads it too). A file that ends inside a
//    header or inside a member's padded data is truncated; an empty file is not a tar archive.
//  * Every error names the archive and the byte offset of the header at fault, e.g.
//    "a.tar: byte 1536: truncated tar archive: ...".
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

namespace woc {

// Longest member name accepted: Linux's PATH_MAX, so no name that tar could extract is refused.
constexpr size_t kMaxTarNameBytes = 4096;

struct TarMember {
  std::string name;     // As stored, with a leading "./" removed.
  uint64_t offset = 0;  // Byte offset of the data in the archive.
  uint64_t size = 0;    // Bytes of data.
};

class TarIndex {
 public:
  // Reads the headers of every member (the data is skipped) by the rules above. Throws IoError
  // when the archive cannot be opened or its size read, and InputError naming the archive and
  // the byte offset for a file that is not a tar archive, is corrupt or is truncated.
  explicit TarIndex(const std::filesystem::path& archive);

  const std::filesystem::path& archive() const { return archive_; }

  // The number of distinct regular-file names.
  size_t size() const { return members_.size(); }

  // The regular-file members, one per name, in archive order (a name that occurs twice is
  // listed where it last occurs).
  const std::vector<TarMember>& members() const { return members_; }

  // The regular-file member of that name (a leading "./" is ignored on both sides), or nullopt.
  std::optional<TarMember> Find(const std::string& name) const;

  // The member's data. Throws InputError when it is larger than `max_bytes` or the archive ends
  // inside it (the file shrank since it was indexed), IoError when the archive cannot be read.
  std::string Read(const TarMember& member, uint64_t max_bytes) const;

 private:
  std::filesystem::path archive_;
  std::vector<TarMember> members_;
  std::map<std::string, size_t> position_of_name_;  // Index into members_.
};

}  // namespace woc
