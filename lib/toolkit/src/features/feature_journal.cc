#include "features/feature_journal.h"

#include <cerrno>
#include <cstring>
#include <fcntl.h>
#include <nlohmann/json.hpp>
#include <sys/file.h>
#include <unistd.h>

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/json_input.h"
#include "woc/runtime/base/log.h"
#include "woc/runtime/base/sha256.h"
#include "woc/toolkit/features/feature_cache.h"

namespace woc::internal {
namespace {

namespace fs = std::filesystem;

constexpr char kFileMagic[] = "WOCFJRN1";
constexpr size_t kFileMagicSize = 8;
constexpr char kRecordMagic[] = "WOCJ";
constexpr size_t kRecordHeaderSize = 4 + 4 + 8;
constexpr size_t kDigestSize = 64;
constexpr uint32_t kIdentityRecord = 1;
constexpr uint32_t kEngineRecord = 3;
constexpr uint32_t kBatchRecord = 2;

std::string ErrnoText() { return std::strerror(errno); }

void PutU32(std::string& out, uint32_t value) {
  for (int i = 0; i < 4; ++i) out.push_back(static_cast<char>((value >> (8 * i)) & 0xff));
}

void PutU64(std::string& out, uint64_t value) {
  for (int i = 0; i < 8; ++i) out.push_back(static_cast<char>((value >> (8 * i)) & 0xff));
}

void PutString(std::string& out, const std::string& text) {
  PutU32(out, static_cast<uint32_t>(text.size()));
  out += text;
}

// Reads little-endian fields from a byte range; every read says whether the bytes were there.
class Reader {
 public:
  Reader(const char* data, size_t size) : data_(data), size_(size) {}
  bool U32(uint32_t& value) {
    if (size_ - offset_ < 4) return false;
    value = 0;
    for (int i = 0; i < 4; ++i) {
      value |= static_cast<uint32_t>(static_cast<unsigned char>(data_[offset_ + i])) << (8 * i);
    }
    offset_ += 4;
    return true;
  }
  bool U64(uint64_t& value) {
    if (size_ - offset_ < 8) return false;
    value = 0;
    for (int i = 0; i < 8; ++i) {
      value |= static_cast<uint64_t>(static_cast<unsigned char>(data_[offset_ + i])) << (8 * i);
    }
    offset_ += 8;
    return true;
  }
  bool String(std::string& text) {
    uint32_t length = 0;
    if (!U32(length) || size_ - offset_ < length) return false;
    text.assign(data_ + offset_, length);
    offset_ += length;
    return true;
  }
  bool Floats(std::vector<float>& values, size_t count) {
    if ((size_ - offset_) / sizeof(float) < count) return false;
    values.resize(count);
    if (count > 0) std::memcpy(values.data(), data_ + offset_, count * sizeof(float));
    offset_ += count * sizeof(float);
    return true;
  }
  bool AtEnd() const { return offset_ == size_; }

 private:
  const char* data_;
  size_t size_;
  size_t offset_ = 0;
};

std::string Record(uint32_t type, const std::string& payload) {
  std::string record(kRecordMagic, 4);
  PutU32(record, type);
  PutU64(record, payload.size());
  record += payload;
  record += Sha256Hex(payload);
  return record;
}

// Utf8ForJson is lossless, so equal identities still give equal records.
std::string IdentityJson(const FeatureIdentity& identity) {
  return nlohmann::json{{"model_name", Utf8ForJson(identity.model_name)},
                        {"model_sha256", Utf8ForJson(identity.model_sha256)},
                        {"layer", Utf8ForJson(identity.layer)},
                        {"preprocessing", Utf8ForJson(identity.preprocessing)},
                        {"dimension", identity.dimension}}
      .dump();
}

bool ParseBatch(const std::string& payload, int dimension, std::vector<JournalRow>& rows) {
  Reader reader(payload.data(), payload.size());
  uint32_t count = 0;
  if (!reader.U32(count)) return false;
  std::vector<JournalRow> batch;
  for (uint32_t i = 0; i < count; ++i) {
    JournalRow row;
    uint32_t row_dimension = 0;
    if (!reader.String(row.id) || !reader.String(row.sha256) || !reader.U32(row_dimension) ||
        row_dimension != static_cast<uint32_t>(dimension) ||
        !reader.Floats(row.values, row_dimension)) {
      return false;
    }
    batch.push_back(std::move(row));
  }
  if (!reader.AtEnd()) return false;
  for (JournalRow& row : batch) rows.push_back(std::move(row));
  return true;
}

// Scans `bytes` for valid records; returns the offset where the valid part ends (0 when the
// identity record is missing, damaged or of other features).
size_t Replay(const std::string& bytes,
              const FeatureIdentity& identity,
              std::vector<JournalRow>& rows,
              std::optional<std::string>& rows_engine) {
  std::optional<std::string> current;  // The engine of the batches that follow; unknown first.
  rows_engine = std::string();
  if (bytes.size() < kFileMagicSize || bytes.compare(0, kFileMagicSize, kFileMagic) != 0) return 0;
  size_t offset = kFileMagicSize;
  bool identity_seen = false;
  while (bytes.size() - offset >= kRecordHeaderSize) {
    if (bytes.compare(offset, 4, kRecordMagic) != 0) break;
    Reader header(bytes.data() + offset + 4, kRecordHeaderSize - 4);
    uint32_t type = 0;
    uint64_t size = 0;
    header.U32(type);
    header.U64(size);
    const size_t available = bytes.size() - offset - kRecordHeaderSize;
    if (size > available || available - size < kDigestSize) break;
    const std::string payload = bytes.substr(offset + kRecordHeaderSize, size);
    const std::string digest = bytes.substr(offset + kRecordHeaderSize + size, kDigestSize);
    if (Sha256Hex(payload) != digest) break;
    if (!identity_seen) {
      if (type != kIdentityRecord || payload != IdentityJson(identity)) return 0;
      identity_seen = true;
    } else if (type == kEngineRecord) {
      current = payload;
    } else if (type == kBatchRecord && ParseBatch(payload, identity.dimension, rows)) {
      rows_engine = current ? CombineFeatureEngines(rows_engine, current) : std::nullopt;
    } else {
      break;
    }
    offset += kRecordHeaderSize + size + kDigestSize;
  }
  return identity_seen ? offset : 0;
}

// After the journal is created, its folder entry must reach the disk too.
void SyncFolder(const fs::path& folder) {
  const int fd = ::open(folder.empty() ? "." : folder.c_str(), O_RDONLY | O_DIRECTORY);
  if (fd < 0) return;
  ::fsync(fd);
  ::close(fd);
}

}  // namespace

fs::path JournalPathFor(const fs::path& cache) {
  fs::path path = cache;
  path += ".journal";
  return path;
}

FeatureJournal::FeatureJournal(const fs::path& cache,
                               const FeatureIdentity& identity,
                               const std::string& engine,
                               std::vector<JournalRow>* replayed,
                               std::optional<std::string>* replayed_engine,
                               bool* discarded)
    : path_(JournalPathFor(cache)), dimension_(identity.dimension) {
  if (discarded != nullptr) *discarded = false;
  std::error_code error;
  if (cache.has_parent_path()) fs::create_directories(cache.parent_path(), error);
  fd_ = ::open(path_.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd_ < 0) throw IoError("cannot open the journal: " + ErrnoText(), {path_.string()});
  if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
    const bool busy = errno == EWOULDBLOCK;
    ::close(fd_);
    fd_ = -1;
    throw IoError(busy ? "another run is writing this cache (its journal is locked)"
                       : "cannot lock the journal: " + ErrnoText(),
                  {path_.string()});
  }
  std::string bytes;
  const off_t size = ::lseek(fd_, 0, SEEK_END);
  if (size > 0) {
    bytes.resize(static_cast<size_t>(size));
    if (::pread(fd_, bytes.data(), bytes.size(), 0) != static_cast<ssize_t>(bytes.size())) {
      bytes.clear();
    }
  }
  std::vector<JournalRow> rows;
  std::optional<std::string> rows_engine;
  const size_t valid_end = Replay(bytes, identity, rows, rows_engine);
  if (valid_end == 0) {
    if (!bytes.empty()) {
      LogWarning("discarding journal " + path_.string() +
                 " of a previous run (other features, or damaged)");
      if (discarded != nullptr) *discarded = true;
    }
    if (::ftruncate(fd_, 0) != 0) {
      throw IoError("cannot truncate the journal: " + ErrnoText(), {path_.string()});
    }
    ::lseek(fd_, 0, SEEK_SET);
    WriteAll(std::string(kFileMagic, kFileMagicSize) +
             Record(kIdentityRecord, IdentityJson(identity)));
    Sync();
    SyncFolder(path_.parent_path());
  } else {
    if (valid_end < bytes.size()) {
      // The tail is the batch that was in flight when the previous run died.
      if (::ftruncate(fd_, static_cast<off_t>(valid_end)) != 0) {
        throw IoError("cannot truncate the journal: " + ErrnoText(), {path_.string()});
      }
      Sync();
    }
    ::lseek(fd_, static_cast<off_t>(valid_end), SEEK_SET);
  }
  WriteAll(Record(kEngineRecord, engine));
  Sync();
  if (replayed != nullptr) *replayed = std::move(rows);
  if (replayed_engine != nullptr) *replayed_engine = rows_engine;
}

FeatureJournal::~FeatureJournal() {
  if (fd_ >= 0) ::close(fd_);
}

void FeatureJournal::Append(const std::vector<JournalRow>& rows) {
  WOC_CHECK(fd_ >= 0, "journal already removed");
  std::string payload;
  PutU32(payload, static_cast<uint32_t>(rows.size()));
  for (const JournalRow& row : rows) {
    WOC_CHECK(row.values.size() == static_cast<size_t>(dimension_), "journal row of wrong size");
    PutString(payload, row.id);
    PutString(payload, row.sha256);
    PutU32(payload, static_cast<uint32_t>(row.values.size()));
    payload.append(reinterpret_cast<const char*>(row.values.data()),
                   row.values.size() * sizeof(float));
  }
  WriteAll(Record(kBatchRecord, payload));
  Sync();
}

void FeatureJournal::Remove() {
  if (fd_ < 0) return;
  std::error_code error;
  fs::remove(path_, error);
  ::close(fd_);
  fd_ = -1;
  if (error) throw IoError("cannot remove the journal: " + error.message(), {path_.string()});
}

void FeatureJournal::WriteAll(const std::string& bytes) {
  size_t written = 0;
  while (written < bytes.size()) {
    const ssize_t n = ::write(fd_, bytes.data() + written, bytes.size() - written);
    if (n < 0) {
      if (errno == EINTR) continue;
      throw IoError("cannot write the journal: " + ErrnoText(), {path_.string()});
    }
    written += static_cast<size_t>(n);
  }
}

void FeatureJournal::Sync() {
  if (::fdatasync(fd_) != 0) {
    throw IoError("cannot sync the journal to disk: " + ErrnoText(), {path_.string()});
  }
}

}  // namespace woc::internal
