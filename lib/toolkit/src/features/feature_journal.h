// The side journal of a feature extraction run (internal to woc::toolkit).
//
// While features are computed, each finished batch is appended to "<cache>.journal" as one
// self-validating record and fsync'd. When the run ends the cache is rewritten and the journal
// removed; when the run is killed the journal keeps every finished batch, and the next run
// replays it instead of computing those rows again.
//
// File: the 8 bytes "WOCFJRN1", then records
//   "WOCJ" | u32 type | u64 payload size | payload | SHA-256 of payload (64 hex digits)
// (integers little-endian). The first record (type 1) holds the FeatureIdentity as JSON; each
// later record either a batch of rows (type 2: u32 count, then per row u32-length-prefixed id
// and sha256, u32 dimension and the float32 values) or the inference engine of the run that
// appends the batches after it (type 3: FeatureExtractor::engine() as text; each run that opens
// the journal writes one, so rows resumed by a later run keep the engine that computed them). A record that is cut short or fails its SHA-256
// (the batch in flight when the process died) ends the replay; the file is truncated there.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "woc/runtime/features/feature_extractor.h"

namespace woc::internal {

struct JournalRow {
  std::string id;             // Image id.
  std::string sha256;         // SHA-256 of the image the values came from.
  std::vector<float> values;  // identity.dimension values.
};

// "<cache>.journal".
std::filesystem::path JournalPathFor(const std::filesystem::path& cache);

class FeatureJournal {
 public:
  // Opens the journal beside `cache`, or creates it, and records `engine` for the batches this
  // run appends. Rows of a previous run with the same identity are returned in `replayed`, and
  // in `replayed_engine` the engines that computed them (sorted, '+'-joined; nullopt when some
  // batch has no engine record: a journal of an older woc); a journal of other features or a
  // damaged header is started afresh (`discarded` says so). Holds an exclusive lock on the file while open:
  // throws IoError when another process holds it or the file cannot be written.
  FeatureJournal(const std::filesystem::path& cache,
                 const FeatureIdentity& identity,
                 const std::string& engine,
                 std::vector<JournalRow>* replayed,
                 std::optional<std::string>* replayed_engine,
                 bool* discarded);
  ~FeatureJournal();
  FeatureJournal(const FeatureJournal&) = delete;
  FeatureJournal& operator=(const FeatureJournal&) = delete;

  // Appends one record holding `rows` and fsyncs it; when this returns the rows survive a kill.
  void Append(const std::vector<JournalRow>& rows);

  // Deletes the journal file (after the cache holding its rows is in place) and unlocks.
  void Remove();

  const std::filesystem::path& path() const { return path_; }

 private:
  void WriteAll(const std::string& bytes);
  void Sync();

  std::filesystem::path path_;
  int dimension_ = 0;
  int fd_ = -1;
};

}  // namespace woc::internal
