#include "woc/toolkit/features/feature_cache.h"

#include <H5Cpp.h>
#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <cstring>
#include <functional>
#include <iomanip>
#include <mutex>
#include <set>
#include <sstream>
#include <string_view>
#include <unordered_map>

#include "features/hdf5_write_guard.h"

#include "woc/runtime/base/build_info.h"
#include "woc/runtime/base/error.h"
#include "woc/runtime/base/json_input.h"
#include "woc/runtime/base/log.h"
#include "woc/runtime/base/sha256.h"
#include "woc/toolkit/features/recipe_set.h"
#include "woc/toolkit/support/atomic_file.h"

namespace woc {
namespace {

namespace fs = std::filesystem;

// The serial HDF5 library Debian ships is not built thread-safe: every use goes through here.
std::mutex& Hdf5Mutex() {
  static std::mutex mutex;
  return mutex;
}

void SilenceHdf5() {
  static std::once_flag once;
  std::call_once(once, [] { H5::Exception::dontPrint(); });
}

std::string Hdf5Detail(const H5::Exception& error) {
  const std::string function = error.getFuncName();
  const std::string detail = error.getDetailMsg();
  if (function.empty()) return detail;
  return detail.empty() ? function : function + ": " + detail;
}

// The innermost message on HDF5's error stack: the one that says what went wrong.
std::string LastHdf5Error() {
  std::string message;
  H5Ewalk2(
      H5E_DEFAULT,
      H5E_WALK_UPWARD,
      [](unsigned n, const H5E_error2_t* error, void* data) -> herr_t {
        if (n == 0 && error->desc != nullptr) *static_cast<std::string*>(data) = error->desc;
        return 0;
      },
      &message);
  return message.empty() ? "failed" : message;
}

// True when a message on HDF5's error stack contains `text` (lower case), in any case.
bool Hdf5ErrorMentions(const std::string& text) {
  struct Search {
    const std::string& text;
    bool found = false;
  } search{text};
  H5Ewalk2(
      H5E_DEFAULT,
      H5E_WALK_UPWARD,
      [](unsigned, const H5E_error2_t* error, void* data) -> herr_t {
        auto* search = static_cast<Search*>(data);
        if (error->desc == nullptr) return 0;
        std::string desc = error->desc;
        for (char& c : desc) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
        if (desc.find(search->text) != std::string::npos) search->found = true;
        return 0;
      },
      &search);
  return search.found;
}

H5::StrType VariableStringType() {
  H5::StrType type(H5::PredType::C_S1, H5T_VARIABLE);
  type.setCset(H5T_CSET_UTF8);
  return type;
}

// Owns an identifier made with the C API and closes it with the matching function. Writing
// uses the C API because it can turn off modification times, which the C++ API cannot.
class Handle {
 public:
  Handle(hid_t id, herr_t (*close)(hid_t), const char* what) : id_(id), close_(close) {
    if (id_ < 0) throw H5::Exception(what, LastHdf5Error());
  }
  Handle(Handle&& other) noexcept : id_(other.id_), close_(other.close_) { other.id_ = -1; }
  ~Handle() {
    if (id_ >= 0) close_(id_);
  }
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  Handle& operator=(Handle&&) = delete;
  hid_t get() const { return id_; }
  // Closes now, so that a failure to close is an error rather than lost in a destructor.
  void Close(const char* what) {
    const herr_t status = id_ >= 0 ? close_(id_) : 0;
    id_ = -1;
    if (status < 0) throw H5::Exception(what, LastHdf5Error());
  }

 private:
  hid_t id_;
  herr_t (*close_)(hid_t);
};

void Check(herr_t status, const char* what) {
  if (status < 0) throw H5::Exception(what, LastHdf5Error());
}

// Object creation properties without modification times, so equal content gives equal bytes.
Handle UntimedCreateProperties(hid_t property_class) {
  Handle properties(H5Pcreate(property_class), H5Pclose, "H5Pcreate");
  Check(H5Pset_obj_track_times(properties.get(), false), "H5Pset_obj_track_times");
  return properties;
}

// Caches are replaced by renames, never changed in place, so HDF5's own file locks add nothing;
// they fail on file systems without flock (NFS, Lustre: where Slurm users keep their data).
Handle UnlockedAccessProperties() {
  Handle properties(H5Pcreate(H5P_FILE_ACCESS), H5Pclose, "H5Pcreate");
  Check(H5Pset_file_locking(properties.get(), false, true), "H5Pset_file_locking");
  return properties;
}

Handle StringType() {
  Handle type(H5Tcopy(H5T_C_S1), H5Tclose, "H5Tcopy");
  Check(H5Tset_size(type.get(), H5T_VARIABLE), "H5Tset_size");
  Check(H5Tset_cset(type.get(), H5T_CSET_UTF8), "H5Tset_cset");
  return type;
}

void WriteStringAttribute(hid_t file, const char* name, const std::string& value) {
  const Handle type = StringType();
  const Handle space(H5Screate(H5S_SCALAR), H5Sclose, "H5Screate");
  const Handle attribute(H5Acreate2(file, name, type.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT),
                         H5Aclose,
                         "H5Acreate2");
  const char* text = value.c_str();
  Check(H5Awrite(attribute.get(), type.get(), &text), "H5Awrite");
}

void WriteIntAttribute(hid_t file, const char* name, int value) {
  const int32_t stored = value;
  const Handle space(H5Screate(H5S_SCALAR), H5Sclose, "H5Screate");
  const Handle attribute(
      H5Acreate2(file, name, H5T_STD_I32LE, space.get(), H5P_DEFAULT, H5P_DEFAULT),
      H5Aclose,
      "H5Acreate2");
  Check(H5Awrite(attribute.get(), H5T_NATIVE_INT32, &stored), "H5Awrite");
}

// A dataset's values as its checksum covers them: each string as its length (8 bytes, little
// endian) and its bytes, each label as 4 little-endian bytes. Fletcher32 cannot cover strings,
// whose bytes HDF5 keeps in a heap outside the dataset's storage, so every dataset but
// /features carries this SHA-256 as an attribute instead.
constexpr char kValuesDigestAttribute[] = "values_sha256";

class ValuesDigest {
 public:
  void Add(const std::string& value) {
    uint8_t length[8];
    for (int i = 0; i < 8; ++i) length[i] = static_cast<uint8_t>(uint64_t{value.size()} >> (8 * i));
    sha_.Update(length, sizeof(length));
    sha_.Update(value);
  }
  void Add(int32_t value) {
    const auto bits = static_cast<uint32_t>(value);
    const uint8_t bytes[4] = {static_cast<uint8_t>(bits),
                              static_cast<uint8_t>(bits >> 8),
                              static_cast<uint8_t>(bits >> 16),
                              static_cast<uint8_t>(bits >> 24)};
    sha_.Update(bytes, sizeof(bytes));
  }
  std::string Finish() { return sha_.HexDigest(); }

 private:
  Sha256 sha_;
};

template <typename Values>
std::string DigestOf(const Values& values) {
  ValuesDigest digest;
  for (const auto& value : values) digest.Add(value);
  return digest.Finish();
}

bool DeflateAvailable() {
  if (H5Zfilter_avail(H5Z_FILTER_DEFLATE) <= 0) return false;
  unsigned config = 0;
  if (H5Zget_filter_info(H5Z_FILTER_DEFLATE, &config) < 0) return false;
  return (config & H5Z_FILTER_CONFIG_ENCODE_ENABLED) != 0;
}

// What a cache's attributes and the shapes of its datasets depend on.
struct CacheHeader {
  FeatureIdentity identity;
  std::vector<std::string> class_names;
  std::optional<Int8Calibration> int8;
  size_t rows = 0;
  bool with_groups = false;         // Writes /rows/group.
  bool with_augmentations = false;  // Writes /rows/augmentation, as format version 2.
};

CacheHeader HeaderOf(const FeatureSet& set) {
  return {set.identity,
          set.class_names,
          set.int8,
          set.rows.size(),
          CountGroups(set.rows).rows_with_group > 0,
          CountAugmented(set.rows) > 0};
}

// Thrown by CacheFileWriter once its write guard saw a failed write; the caller reports it.
struct WriteGuardTripped {};

// Writes a cache file block by block, so a caller needs only one block of rows in memory.
class CacheFileWriter {
 public:
  CacheFileWriter(const fs::path& path,
                  const internal::Hdf5WriteGuard& guard,
                  const CacheHeader& header,
                  const FeatureCacheWriteOptions& options)
      : guard_(guard), header_(header) {
    const Handle creation = UntimedCreateProperties(H5P_FILE_CREATE);
    file_.emplace(H5Fcreate(path.c_str(), H5F_ACC_TRUNC, creation.get(), guard.access_properties()),
                  H5Fclose,
                  "H5Fcreate");
    CheckGuard();
    WriteHeader(options);
    CreateFeatures(options);
    class_names_.emplace(CreateStrings(file_->get(), "class_names", header.class_names.size()));
    WriteStringsAt(class_names_->get(), 0, header.class_names);
    const Handle group_properties = UntimedCreateProperties(H5P_GROUP_CREATE);
    rows_group_.emplace(
        H5Gcreate2(file_->get(), "rows", H5P_DEFAULT, group_properties.get(), H5P_DEFAULT),
        H5Gclose,
        "H5Gcreate2");
    for (int column = 0; column < kColumns; ++column) {
      if (column == kGroup && !header.with_groups) continue;
      if (column == kAugmentation && !header.with_augmentations) continue;
      strings_[column].emplace(
          CreateStrings(rows_group_->get(), kColumnNames[column], header.rows));
    }
    const hsize_t count = header.rows;
    const Handle space(H5Screate_simple(1, &count, nullptr), H5Sclose, "H5Screate_simple");
    const Handle properties = UntimedCreateProperties(H5P_DATASET_CREATE);
    labels_.emplace(H5Dcreate2(rows_group_->get(),
                               "label",
                               H5T_STD_I32LE,
                               space.get(),
                               H5P_DEFAULT,
                               properties.get(),
                               H5P_DEFAULT),
                    H5Dclose,
                    "H5Dcreate2");
    CheckGuard();
  }

  // Rows per Append that fill whole chunks of /features (at least 1024 rows, or one chunk).
  size_t block_rows() const {
    return static_cast<size_t>(chunk_rows_) * std::max<size_t>(1, 1024 / chunk_rows_);
  }

  // Writes the next rows.size() rows; `features` holds their values, one row each.
  void Append(const std::vector<const FeatureRow*>& rows, const cv::Mat& features) {
    WOC_CHECK(
        written_ + rows.size() <= header_.rows && features.rows == static_cast<int>(rows.size()),
        "cache writer given more rows than announced");
    if (rows.empty()) return;
    for (int column = 0; column < kColumns; ++column) {
      if (!strings_[column]) continue;
      std::vector<std::string> values;
      values.reserve(rows.size());
      for (const FeatureRow* row : rows) values.push_back(ColumnText(*row, column));
      for (const std::string& value : values) digests_[column].Add(value);
      WriteStringsAt(strings_[column]->get(), written_, values);
    }
    std::vector<int32_t> labels;
    for (const FeatureRow* row : rows) {
      labels.push_back(row->label);
      label_digest_.Add(row->label);
    }
    WriteBlock(labels_->get(), H5T_NATIVE_INT32, written_, labels.size(), 0, labels.data());
    const cv::Mat contiguous = features.isContinuous() ? features : features.clone();
    WriteBlock(features_->get(),
               H5T_NATIVE_FLOAT,
               written_,
               rows.size(),
               static_cast<hsize_t>(header_.identity.dimension),
               contiguous.ptr<float>());
    written_ += rows.size();
  }

  // Writes the checksums and closes the file; every announced row must have been appended.
  void Finish() {
    WOC_CHECK(written_ == header_.rows, "cache writer closed before every row was written");
    for (int column = 0; column < kColumns; ++column) {
      if (!strings_[column]) continue;
      WriteStringAttribute(
          strings_[column]->get(), kValuesDigestAttribute, digests_[column].Finish());
      strings_[column]->Close("H5Dclose");
    }
    WriteStringAttribute(labels_->get(), kValuesDigestAttribute, label_digest_.Finish());
    WriteStringAttribute(
        class_names_->get(), kValuesDigestAttribute, DigestOf(header_.class_names));
    labels_->Close("H5Dclose");
    class_names_->Close("H5Dclose");
    features_->Close("H5Dclose");
    rows_group_->Close("H5Gclose");
    file_->Close("H5Fclose");
    CheckGuard();
  }

 private:
  enum Column { kId, kPath, kSplit, kSha256, kGroup, kAugmentation, kColumns };
  static constexpr const char* kColumnNames[kColumns] = {
      "id", "path", "split", "sha256", "group", "augmentation"};

  static const std::string& ColumnText(const FeatureRow& row, int column) {
    switch (column) {
      case kId:
        return row.id;
      case kPath:
        return row.path;
      case kSplit:
        return row.split;
      case kSha256:
        return row.sha256;
      case kGroup:
        return row.group;
      default:
        return row.augmentation;
    }
  }

  void CheckGuard() const {
    if (guard_.failed()) throw WriteGuardTripped{};
  }

  void WriteHeader(const FeatureCacheWriteOptions& options) {
    const hid_t file = file_->get();
    const BuildInfo& build = GetBuildInfo();
    WriteStringAttribute(file, "format", kFeatureCacheFormat);
    WriteIntAttribute(file,
                      "format_version",
                      header_.with_augmentations ? kFeatureCacheAugmentedFormatVersion
                                                 : kFeatureCacheFormatVersion);
    WriteStringAttribute(file, "model_name", header_.identity.model_name);
    WriteStringAttribute(file, "model_sha256", header_.identity.model_sha256);
    WriteStringAttribute(file, "layer", header_.identity.layer);
    WriteStringAttribute(file, "preprocessing", header_.identity.preprocessing);
    WriteIntAttribute(file, "dimension", header_.identity.dimension);
    WriteStringAttribute(file, "woc_version", build.version);
    WriteStringAttribute(file, "woc_commit", build.git_commit);
    WriteStringAttribute(file, "shard", options.shard);
    if (options.engine) WriteStringAttribute(file, "engine", *options.engine);
    if (header_.int8) {
      WriteStringAttribute(file, "int8_calibration", Int8CalibrationToJson(*header_.int8).dump());
    }
  }

  void CreateFeatures(const FeatureCacheWriteOptions& options) {
    const hsize_t rows = header_.rows;
    const auto dimension = static_cast<hsize_t>(header_.identity.dimension);
    const hsize_t dims[2] = {rows, dimension};
    const hsize_t max_dims[2] = {H5S_UNLIMITED, dimension};
    const Handle space(H5Screate_simple(2, dims, max_dims), H5Sclose, "H5Screate_simple");
    const hsize_t row_bytes = dimension * sizeof(float);
    chunk_rows_ = std::max<hsize_t>(1, static_cast<hsize_t>(options.chunk_bytes) / row_bytes);
    chunk_rows_ = std::min(chunk_rows_, std::max<hsize_t>(rows, 1));
    const hsize_t chunk[2] = {chunk_rows_, dimension};
    const Handle properties = UntimedCreateProperties(H5P_DATASET_CREATE);
    Check(H5Pset_chunk(properties.get(), 2, chunk), "H5Pset_chunk");
    if (options.deflate_level > 0 && DeflateAvailable()) {
      // Shuffling the bytes of floats first lets deflate find the repeated exponent bytes.
      Check(H5Pset_shuffle(properties.get()), "H5Pset_shuffle");
      Check(H5Pset_deflate(properties.get(), static_cast<unsigned>(options.deflate_level)),
            "H5Pset_deflate");
    }
    // Last in the pipeline, so it covers the bytes as stored: a flipped bit anywhere in a chunk
    // fails the read instead of becoming a wrong feature value.
    Check(H5Pset_fletcher32(properties.get()), "H5Pset_fletcher32");
    features_.emplace(H5Dcreate2(file_->get(),
                                 "features",
                                 H5T_IEEE_F32LE,
                                 space.get(),
                                 H5P_DEFAULT,
                                 properties.get(),
                                 H5P_DEFAULT),
                      H5Dclose,
                      "H5Dcreate2");
  }

  Handle CreateStrings(hid_t parent, const char* name, size_t count) {
    const hsize_t size = count;
    const Handle space(H5Screate_simple(1, &size, nullptr), H5Sclose, "H5Screate_simple");
    const Handle properties = UntimedCreateProperties(H5P_DATASET_CREATE);
    return Handle(H5Dcreate2(parent,
                             name,
                             string_type_.get(),
                             space.get(),
                             H5P_DEFAULT,
                             properties.get(),
                             H5P_DEFAULT),
                  H5Dclose,
                  "H5Dcreate2");
  }

  void WriteStringsAt(hid_t dataset, size_t start, const std::vector<std::string>& values) {
    std::vector<const char*> pointers;
    pointers.reserve(values.size());
    for (const std::string& value : values) pointers.push_back(value.c_str());
    WriteBlock(dataset, string_type_.get(), start, values.size(), 0, pointers.data());
  }

  // Writes rows [start, start + count) of a 1-D dataset (columns 0) or a 2-D one.
  void WriteBlock(hid_t dataset,
                  hid_t memory_type,
                  size_t start,
                  size_t count,
                  hsize_t columns,
                  const void* data) {
    if (count == 0) return;
    const int rank = columns == 0 ? 1 : 2;
    const hsize_t offset[2] = {start, 0};
    const hsize_t extent[2] = {count, columns};
    const Handle memory(H5Screate_simple(rank, extent, nullptr), H5Sclose, "H5Screate_simple");
    const Handle file_space(H5Dget_space(dataset), H5Sclose, "H5Dget_space");
    Check(H5Sselect_hyperslab(file_space.get(), H5S_SELECT_SET, offset, nullptr, extent, nullptr),
          "H5Sselect_hyperslab");
    Check(H5Dwrite(dataset, memory_type, memory.get(), file_space.get(), H5P_DEFAULT, data),
          "H5Dwrite");
    CheckGuard();
  }

  const internal::Hdf5WriteGuard& guard_;
  CacheHeader header_;
  size_t written_ = 0;
  hsize_t chunk_rows_ = 1;
  const Handle string_type_ = StringType();
  // Declared before what they hold, so they close after it.
  std::optional<Handle> file_;
  std::optional<Handle> rows_group_;
  std::optional<Handle> features_;
  std::optional<Handle> class_names_;
  std::optional<Handle> labels_;
  std::array<std::optional<Handle>, kColumns> strings_;
  std::array<ValuesDigest, kColumns> digests_;
  ValuesDigest label_digest_;
};

// Runs `write` on the temporary file of an atomic write of `path` (the caller holds the HDF5
// lock). Every failure of the HDF5 write becomes an IoError naming `path`; the temporary goes
// and an older file at `path` stays.
void WriteCacheAtomically(
    const fs::path& path,
    const std::function<void(const fs::path& temporary, const internal::Hdf5WriteGuard&)>& write) {
  WriteAtomically(path, [&](const fs::path& temporary) {
    SilenceHdf5();
    internal::Hdf5WriteGuard guard;
    try {
      write(temporary, guard);
    } catch (const WriteGuardTripped&) {
    } catch (const H5::Exception& e) {
      if (!guard.failed()) {
        throw IoError("cannot write the feature cache: HDF5: " + Hdf5Detail(e), {path.string()});
      }
    }
    if (guard.failed()) {
      throw IoError("cannot write the feature cache: " + guard.error() +
                        " (disk full, or a file size limit?); nothing was replaced",
                    {path.string()});
    }
  });
}

void WriteSetTo(const fs::path& temporary,
                const internal::Hdf5WriteGuard& guard,
                const FeatureSet& set,
                const FeatureCacheWriteOptions& options) {
  CacheFileWriter writer(temporary, guard, HeaderOf(set), options);
  const size_t block = writer.block_rows();
  for (size_t start = 0; start < set.rows.size(); start += block) {
    const size_t end = std::min(set.rows.size(), start + block);
    std::vector<const FeatureRow*> rows;
    for (size_t i = start; i < end; ++i) rows.push_back(&set.rows[i]);
    writer.Append(rows, set.features.rowRange(static_cast<int>(start), static_cast<int>(end)));
  }
  writer.Finish();
}

// Reading: every step names the object it reads, so a wrong file gets a precise message.
class CacheReader {
 public:
  explicit CacheReader(const fs::path& path) : path_(path), source_(path.string()) {
    std::error_code error;
    if (!fs::exists(path, error)) throw IoError("no such file", {source_});
    if (!fs::is_regular_file(path, error)) {
      throw IoError(ExpectedFound("a feature cache file", "a folder or special file"), {source_});
    }
    htri_t is_hdf5 = H5Fis_hdf5(path.c_str());
    if (is_hdf5 < 0) throw IoError("cannot read the file", {source_});
    if (is_hdf5 == 0) {
      throw InputError(ExpectedFound("an HDF5 file (a woc feature cache)", "other content"),
                       {source_});
    }
    try {
      const Handle access = UnlockedAccessProperties();
      H5::FileAccPropList access_list(access.get());
      file_.openFile(path.string(), H5F_ACC_RDONLY, access_list);
    } catch (const H5::Exception& e) {
      throw InputError("cannot open as HDF5 (truncated or damaged?): " + Hdf5Detail(e), {source_});
    }
  }

  std::string StringAttribute(const char* name) {
    H5::Attribute attribute = OpenAttribute(name);
    if (attribute.getTypeClass() != H5T_STRING) {
      throw InputError(ExpectedFound("a string attribute", "another type"),
                       Context(std::string("attribute ") + name));
    }
    std::string value;
    attribute.read(attribute.getStrType(), value);
    return value;
  }

  // nullopt when the file has no such attribute; a present one must be a string.
  std::optional<std::string> OptionalStringAttribute(const char* name) {
    if (!file_.attrExists(name)) return std::nullopt;
    return StringAttribute(name);
  }

  int IntAttribute(const char* name) {
    H5::Attribute attribute = OpenAttribute(name);
    if (attribute.getTypeClass() != H5T_INTEGER ||
        attribute.getSpace().getSimpleExtentNpoints() != 1) {
      throw InputError(ExpectedFound("one integer", "another type or shape"),
                       Context(std::string("attribute ") + name));
    }
    int32_t value = 0;
    attribute.read(H5::PredType::NATIVE_INT32, &value);
    return value;
  }

  // Opens a 1-D (rank == 1) or 2-D dataset and returns its extent.
  H5::DataSet OpenDataSet(const std::string& name, int rank, std::vector<hsize_t>& dims) {
    if (!Exists(name)) throw InputError(ExpectedFound("dataset " + name, "none"), {source_});
    H5::DataSet dataset;
    try {
      dataset = file_.openDataSet(name);
    } catch (const H5::Exception& e) {
      throw InputError(ExpectedFound("a dataset", "another kind of object"), Context(name));
    }
    const H5::DataSpace space = dataset.getSpace();
    const int found_rank = space.getSimpleExtentNdims();
    if (found_rank != rank) {
      throw InputError(
          ExpectedFound(std::to_string(rank) + " dimension(s)", std::to_string(found_rank)),
          Context(name));
    }
    dims.assign(static_cast<size_t>(rank), 0);
    space.getSimpleExtentDims(dims.data());
    return dataset;
  }

  std::vector<std::string> Strings(const std::string& name,
                                   size_t expected_count,
                                   bool check_count) {
    std::vector<hsize_t> dims;
    H5::DataSet dataset = OpenDataSet(name, 1, dims);
    if (dataset.getTypeClass() != H5T_STRING || !dataset.getStrType().isVariableStr()) {
      throw InputError(ExpectedFound("variable-length strings", "another element type"),
                       Context(name));
    }
    if (check_count && dims[0] != expected_count) {
      throw InputError(ExpectedFound(std::to_string(expected_count) + " entries (one per row)",
                                     std::to_string(dims[0])),
                       Context(name));
    }
    std::vector<std::string> values(dims[0]);
    if (dims[0] == 0) return values;
    const H5::StrType type = VariableStringType();
    std::vector<char*> pointers(dims[0], nullptr);
    dataset.read(pointers.data(), type);
    for (size_t i = 0; i < values.size(); ++i) {
      if (pointers[i] != nullptr) values[i] = pointers[i];
    }
    const H5::DataSpace space = dataset.getSpace();
    H5Dvlen_reclaim(type.getId(), space.getId(), H5P_DEFAULT, pointers.data());
    VerifyDigest(dataset, name, DigestOf(values));
    return values;
  }

  // An optional per-row string dataset: "" for every row when the file has none.
  std::vector<std::string> OptionalStrings(const std::string& name, size_t expected_count) {
    if (!Exists(name)) return std::vector<std::string>(expected_count);
    return Strings(name, expected_count, true);
  }

  std::vector<int32_t> Labels(size_t expected_count) {
    const std::string name = "/rows/label";
    std::vector<hsize_t> dims;
    H5::DataSet dataset = OpenDataSet(name, 1, dims);
    if (dataset.getTypeClass() != H5T_INTEGER) {
      throw InputError(ExpectedFound("integers", "another element type"), Context(name));
    }
    if (dims[0] != expected_count) {
      throw InputError(ExpectedFound(std::to_string(expected_count) + " entries (one per row)",
                                     std::to_string(dims[0])),
                       Context(name));
    }
    std::vector<int32_t> labels(dims[0]);
    if (!labels.empty()) dataset.read(labels.data(), H5::PredType::NATIVE_INT32);
    VerifyDigest(dataset, name, DigestOf(labels));
    return labels;
  }

  // Rows and columns of /features, checked against the dimension attribute.
  H5::DataSet Features(int dimension, size_t& rows) {
    const std::string name = "/features";
    std::vector<hsize_t> dims;
    H5::DataSet dataset = OpenDataSet(name, 2, dims);
    if (dataset.getTypeClass() != H5T_FLOAT || dataset.getFloatType().getSize() != 4) {
      throw InputError(ExpectedFound("float32 values", "another element type"), Context(name));
    }
    if (dims[1] != static_cast<hsize_t>(dimension)) {
      throw InputError(
          ExpectedFound(std::to_string(dimension) + " columns (the dimension attribute)",
                        std::to_string(dims[1])),
          Context(name));
    }
    rows = dims[0];
    return dataset;
  }

  // The compression filters on /features as text; the checksum filter is reported apart.
  std::string Compression(H5::DataSet& dataset, bool& checksummed) {
    checksummed = false;
    const H5::DSetCreatPropList properties = dataset.getCreatePlist();
    const int count = H5Pget_nfilters(properties.getId());
    std::string text;
    for (int i = 0; i < count; ++i) {
      unsigned flags = 0, config = 0;
      size_t value_count = 4;
      unsigned values[4] = {0, 0, 0, 0};
      char name[64] = {0};
      const H5Z_filter_t filter = H5Pget_filter2(properties.getId(),
                                                 static_cast<unsigned>(i),
                                                 &flags,
                                                 &value_count,
                                                 values,
                                                 sizeof(name),
                                                 name,
                                                 &config);
      if (filter == H5Z_FILTER_FLETCHER32) {
        checksummed = true;
        continue;
      }
      std::string part = filter == H5Z_FILTER_DEFLATE   ? "deflate"
                         : filter == H5Z_FILTER_SHUFFLE ? "shuffle"
                                                        : std::string(name);
      if (filter == H5Z_FILTER_DEFLATE && value_count > 0) {
        part += "(" + std::to_string(values[0]) + ")";
      }
      text += (text.empty() ? "" : "+") + part;
    }
    return text.empty() ? "none" : text;
  }

  void ReadHeader(FeatureCacheInfo& info) {
    info.path = path_;
    const std::string format = StringAttribute("format");
    if (format != kFeatureCacheFormat) {
      throw InputError(ExpectedFound(kFeatureCacheFormat, "'" + format + "'"),
                       Context("attribute format"));
    }
    info.format_version = IntAttribute("format_version");
    if (info.format_version != kFeatureCacheFormatVersion &&
        info.format_version != kFeatureCacheAugmentedFormatVersion) {
      throw InputError(
          ExpectedFound("format version " + std::to_string(kFeatureCacheFormatVersion) + " or " +
                            std::to_string(kFeatureCacheAugmentedFormatVersion) +
                            " (a newer woc wrote this cache?)",
                        std::to_string(info.format_version)),
          Context("attribute format_version"));
    }
    info.identity.model_name = StringAttribute("model_name");
    info.identity.model_sha256 = StringAttribute("model_sha256");
    info.identity.layer = StringAttribute("layer");
    info.identity.preprocessing = StringAttribute("preprocessing");
    info.identity.dimension = IntAttribute("dimension");
    if (info.identity.dimension <= 0) {
      throw InputError(
          ExpectedFound("a positive dimension", std::to_string(info.identity.dimension)),
          Context("attribute dimension"));
    }
    info.woc_version = StringAttribute("woc_version");
    info.woc_commit = StringAttribute("woc_commit");
    info.shard = StringAttribute("shard");
    info.engine = OptionalStringAttribute("engine");
    if (const auto int8 = OptionalStringAttribute("int8_calibration")) {
      info.int8 = Int8CalibrationFromJson(ParseJson(*int8, Context("attribute int8_calibration")),
                                          Context("attribute int8_calibration"));
    }
    CheckInt8Identity(info.identity.preprocessing, info.int8, Context("attribute int8_calibration"));
    info.class_names = Strings("/class_names", 0, false);
  }

  // Fills `set` with everything but the feature values; returns the features dataset.
  H5::DataSet ReadRows(FeatureCacheInfo& info, FeatureSet& set) {
    ReadHeader(info);
    H5::DataSet features = Features(info.identity.dimension, info.rows);
    info.compression = Compression(features, info.checksummed);
    const std::vector<std::string> ids = Strings("/rows/id", info.rows, true);
    const std::vector<std::string> paths = Strings("/rows/path", info.rows, true);
    const std::vector<std::string> splits = Strings("/rows/split", info.rows, true);
    const std::vector<std::string> digests = Strings("/rows/sha256", info.rows, true);
    const std::vector<std::string> groups = OptionalStrings("/rows/group", info.rows);
    const std::vector<std::string> augmentations = OptionalStrings("/rows/augmentation", info.rows);
    const std::vector<int32_t> labels = Labels(info.rows);
    set.identity = info.identity;
    set.int8 = info.int8;
    set.class_names = info.class_names;
    set.rows.resize(info.rows);
    std::set<std::string> seen;
    for (size_t i = 0; i < info.rows; ++i) {
      FeatureRow& row = set.rows[i];
      row.id = ids[i];
      row.path = paths[i];
      row.split = splits[i];
      row.sha256 = digests[i];
      row.group = groups[i];
      row.augmentation = augmentations[i];
      row.label = labels[i];
      if (!seen.insert(row.id).second) {
        throw InputError(ExpectedFound("each row id once", "'" + row.id + "' twice"),
                         Context("/rows/id"));
      }
      if (row.label < 0 || static_cast<size_t>(row.label) >= info.class_names.size()) {
        throw InputError(ExpectedFound("a label below " + std::to_string(info.class_names.size()),
                                       std::to_string(row.label)),
                         Context("/rows/label of row '" + row.id + "'"));
      }
      info.counts[info.class_names[static_cast<size_t>(row.label)]][row.split]++;
    }
    info.rows_checksummed = digests_complete_;
    const GroupCount group_count = CountGroups(set.rows);
    info.rows_with_group = group_count.rows_with_group;
    info.groups = group_count.groups;
    info.rows_augmented = CountAugmented(set.rows);
    std::error_code error;
    info.file_size_bytes = fs::file_size(path_, error);
    return features;
  }

  ErrorContext Context(const std::string& record) const { return {source_, 0, record}; }

 private:
  // Compares the values read with the checksum stored beside them. A dataset without one (a
  // cache of a woc before checksums covered the rows) is read unverified, and the cache is
  // marked so (FeatureCacheInfo::rows_checksummed).
  void VerifyDigest(H5::DataSet& dataset, const std::string& name, const std::string& digest) {
    if (!dataset.attrExists(kValuesDigestAttribute)) {
      digests_complete_ = false;
      return;
    }
    H5::Attribute attribute = dataset.openAttribute(kValuesDigestAttribute);
    std::string stored;
    if (attribute.getTypeClass() == H5T_STRING) attribute.read(attribute.getStrType(), stored);
    if (stored != digest) {
      throw InputError(name +
                           " fails its checksum: the cache is corrupt; delete it and rerun woc "
                           "features",
                       Context(name));
    }
  }

  bool Exists(const std::string& name) {
    // H5Lexists fails on a missing intermediate group, so check each level.
    std::string prefix;
    size_t start = 1;
    while (start <= name.size()) {
      size_t end = name.find('/', start);
      if (end == std::string::npos) end = name.size();
      prefix = name.substr(0, end);
      if (H5Lexists(file_.getId(), prefix.c_str(), H5P_DEFAULT) <= 0) return false;
      start = end + 1;
    }
    return true;
  }

  H5::Attribute OpenAttribute(const char* name) {
    if (!file_.attrExists(name)) {
      throw InputError(ExpectedFound(std::string("attribute ") + name, "none"), {source_});
    }
    return file_.openAttribute(name);
  }

  fs::path path_;
  std::string source_;
  H5::H5File file_;
  bool digests_complete_ = true;
};

template <typename Work>
auto WithHdf5(const fs::path& path, Work&& work) {
  std::lock_guard<std::mutex> lock(Hdf5Mutex());
  SilenceHdf5();
  try {
    return work();
  } catch (const H5::Exception& e) {
    throw InputError("HDF5: " + Hdf5Detail(e), {path.string()});
  }
}

std::string RowDifference(const FeatureRow& a,
                          const FeatureRow& b,
                          const std::vector<std::string>& class_names) {
  if (a.path != b.path) return "path '" + a.path + "' vs '" + b.path + "'";
  if (a.label != b.label) {
    return "class '" + class_names[static_cast<size_t>(a.label)] + "' vs '" +
           class_names[static_cast<size_t>(b.label)] + "'";
  }
  if (a.split != b.split) return "split '" + a.split + "' vs '" + b.split + "'";
  if (a.sha256 != b.sha256) return "sha256 " + a.sha256 + " vs " + b.sha256;
  if (a.group != b.group) return "group '" + a.group + "' vs '" + b.group + "'";
  if (a.augmentation != b.augmentation) {
    return "augmentation '" + a.augmentation + "' vs '" + b.augmentation + "'";
  }
  return "";
}

// The C API, not DataSet::read: the error stack must still be there to tell a checksum
// failure from other damage.
// Reads rows [first_row, first_row + values.rows) of /features into `values`.
void ReadValues(H5::DataSet& dataset,
                cv::Mat& values,
                const CacheReader& reader,
                size_t first_row = 0) {
  const hsize_t offset[2] = {first_row, 0};
  const hsize_t extent[2] = {static_cast<hsize_t>(values.rows), static_cast<hsize_t>(values.cols)};
  const Handle memory(H5Screate_simple(2, extent, nullptr), H5Sclose, "H5Screate_simple");
  const Handle file_space(H5Dget_space(dataset.getId()), H5Sclose, "H5Dget_space");
  Check(H5Sselect_hyperslab(file_space.get(), H5S_SELECT_SET, offset, nullptr, extent, nullptr),
        "H5Sselect_hyperslab");
  const herr_t status = H5Dread(dataset.getId(),
                                H5T_NATIVE_FLOAT,
                                memory.get(),
                                file_space.get(),
                                H5P_DEFAULT,
                                values.ptr<float>());
  if (status >= 0) return;
  if (Hdf5ErrorMentions("fletcher32")) {
    throw InputError(
        "feature values fail their checksum: the cache is corrupt; delete it and rerun woc "
        "features",
        reader.Context("/features"));
  }
  throw InputError("cannot read the values (damaged file?): " + LastHdf5Error(),
                   reader.Context("/features"));
}

// "180 groups over 412 of 440 rows", or "none" when no row has a group.
std::string DescribeGroups(const FeatureCacheInfo& info) {
  if (info.rows_with_group == 0) return "none (every row its own group)";
  std::string text = std::to_string(info.groups) + (info.groups == 1 ? " group" : " groups") +
                     " over " + std::to_string(info.rows_with_group);
  if (info.rows_with_group != info.rows) text += " of " + std::to_string(info.rows);
  return text + " rows";
}

bool SameRowBytes(const cv::Mat& a, int row_a, const cv::Mat& b, int row_b) {
  return std::memcmp(a.ptr(row_a), b.ptr(row_b), static_cast<size_t>(a.cols) * sizeof(float)) == 0;
}

}  // namespace

void FeatureCacheWriteOptions::Check() const {
  if (deflate_level < 0 || deflate_level > 9) {
    throw UsageError(ExpectedFound("a deflate level in 0..9", std::to_string(deflate_level)));
  }
  if (chunk_bytes < 1024) {
    throw UsageError(
        ExpectedFound("a chunk size of at least 1024 bytes", std::to_string(chunk_bytes)));
  }
}

void WriteFeatureCache(const fs::path& path,
                       const FeatureSet& set,
                       const FeatureCacheWriteOptions& options) {
  options.Check();
  CheckFeatureSet(set, path.string());
  if (set.identity.dimension <= 0) {
    throw InputError(
        ExpectedFound("a positive feature dimension", std::to_string(set.identity.dimension)),
        {path.string()});
  }
  std::lock_guard<std::mutex> lock(Hdf5Mutex());
  WriteCacheAtomically(path, [&](const fs::path& temporary, const internal::Hdf5WriteGuard& guard) {
    WriteSetTo(temporary, guard, set, options);
  });
}

FeatureSet LoadFeatureCache(const fs::path& path, FeatureCacheInfo* info_out) {
  FeatureCacheInfo info;
  FeatureSet set = WithHdf5(path, [&] {
    CacheReader reader(path);
    FeatureSet result;
    H5::DataSet features = reader.ReadRows(info, result);
    result.features.create(static_cast<int>(info.rows), info.identity.dimension, CV_32F);
    if (info.rows > 0) ReadValues(features, result.features, reader);
    if (info.rows > 0 && !info.checksummed) {
      LogWarning(path.string() + ": /features has no checksum (the cache was written before woc " +
                 "added one), so its values are read unverified; woc features on this cache " +
                 "rewrites it with one");
    } else if (!info.rows_checksummed) {
      LogWarning(path.string() + ": the rows (/rows/*, /class_names) have no checksum (the " +
                 "cache was written before woc added one), so they are read unverified; woc " +
                 "features on this cache rewrites it with one");
    }
    return result;
  });
  CheckFeatureSet(set, path.string());
  if (info_out != nullptr) *info_out = std::move(info);
  return set;
}

FeatureCacheInfo ReadFeatureCacheInfo(const fs::path& path) {
  return WithHdf5(path, [&] {
    CacheReader reader(path);
    FeatureCacheInfo info;
    FeatureSet rows;
    reader.ReadRows(info, rows);
    return info;
  });
}

namespace {

// A string read from a cache as `features info` prints it: unchanged when it is short, printable
// UTF-8; else quoted with its control bytes escaped and cut (DescribeJson), so a tampered
// attribute can neither send escape codes to the terminal nor fill it.
std::string Shown(const std::string& text, size_t max_chars = 300) {
  const bool plain = text.size() <= max_chars && IsValidUtf8(text) &&
                     std::none_of(text.begin(), text.end(), [](char c) {
                       const auto byte = static_cast<unsigned char>(c);
                       return byte < 0x20 || byte == 0x7f;
                     });
  return plain ? text : DescribeJson(nlohmann::json(Utf8ForJson(text)), max_chars);
}

void FormatAttributes(const FeatureCacheInfo& info, std::ostream& out) {
  const FeatureIdentity& identity = info.identity;
  out << "feature cache  " << Shown(info.path.string()) << '\n'
      << "  features     " << Shown(ToString(identity)) << '\n'
      << "  model        " << Shown(identity.model_name) << '\n'
      << "  model sha256 " << (identity.model_sha256.empty() ? "-" : Shown(identity.model_sha256))
      << '\n'
      << "  layer        " << Shown(identity.layer) << '\n';
  if (IsRecipeSet(identity)) {
    // Each recipe with its own identity, in column order, rather than the raw JSON list.
    int column = 0;
    for (const FeatureIdentity& part : RecipeSetParts(identity, info.path.string())) {
      out << "  recipe       " << Shown(part.layer) << ": columns " << column << "-"
          << column + part.dimension - 1 << ", " << Shown(part.preprocessing) << '\n';
      column += part.dimension;
    }
  } else {
    out << "  preprocessing " << Shown(identity.preprocessing) << '\n';
  }
  out << "  dimension    " << identity.dimension << '\n'
      << "  rows         " << info.rows << '\n'
      << "  groups       " << DescribeGroups(info) << '\n';
  if (info.rows_augmented > 0) {
    out << "  augmented    " << info.rows_augmented
        << " derived rows (mirror images; trained on with --augment, never evaluated)\n";
  }
  out << "  shard        " << (info.shard.empty() ? "all images" : Shown(info.shard)) << '\n'
      << "  engine       " << Shown(DescribeFeatureEngine(info.engine)) << '\n'
      << "  precision    " << DescribePrecision(info.int8) << '\n'
      << "  compression  " << Shown(info.compression) << '\n'
      << "  checksum     "
      << (info.checksummed ? "fletcher32 per chunk" : "none (written by an older woc)")
      << (info.rows_checksummed ? ", sha256 of every row dataset"
                                : "; rows: none (written by an older woc)")
      << '\n'
      << "  file size    " << info.file_size_bytes << " bytes\n"
      << "  written by   woc " << Shown(info.woc_version) << " (" << Shown(info.woc_commit) << ")\n"
      << "  format       " << kFeatureCacheFormat << " v" << info.format_version << '\n';
}

// The table of row counts, one line per class, one column per split.
void FormatCounts(const FeatureCacheInfo& info, std::ostream& out) {
  std::set<std::string> splits;
  for (const auto& [name, by_split] : info.counts) {
    for (const auto& [split, count] : by_split) splits.insert(split);
  }
  size_t width = 5;
  for (const std::string& name : info.class_names) width = std::max(width, Shown(name).size());
  const int name_width = static_cast<int>(width) + 2;
  out << '\n' << std::left << std::setw(name_width) << "class";
  for (const std::string& split : splits) {
    out << std::right << std::setw(10) << (split.empty() ? "(none)" : Shown(split));
  }
  out << std::right << std::setw(10) << "total" << '\n';
  std::map<std::string, size_t> split_totals;
  for (const std::string& name : info.class_names) {
    out << std::left << std::setw(name_width) << Shown(name);
    size_t total = 0;
    const auto it = info.counts.find(name);
    for (const std::string& split : splits) {
      size_t count = 0;
      if (it != info.counts.end()) {
        const auto found = it->second.find(split);
        if (found != it->second.end()) count = found->second;
      }
      total += count;
      split_totals[split] += count;
      out << std::right << std::setw(10) << count;
    }
    out << std::right << std::setw(10) << total << '\n';
  }
  out << std::left << std::setw(name_width) << "total";
  for (const std::string& split : splits) out << std::right << std::setw(10) << split_totals[split];
  out << std::right << std::setw(10) << info.rows << '\n';
}

}  // namespace

std::string FormatFeatureCacheInfo(const FeatureCacheInfo& info) {
  std::ostringstream out;
  FormatAttributes(info, out);
  FormatCounts(info, out);
  return out.str();
}

nlohmann::json ToJson(const FeatureCacheInfo& info) {
  // Every string here was read from the file, which may hold any bytes.
  nlohmann::json counts = nlohmann::json::object();
  for (const auto& [name, by_split] : info.counts) {
    nlohmann::json& by_name = counts[Utf8ForJson(name)];
    for (const auto& [split, count] : by_split) by_name[Utf8ForJson(split)] = count;
  }
  nlohmann::json class_names = nlohmann::json::array();
  for (const std::string& name : info.class_names) class_names.push_back(Utf8ForJson(name));
  return {
      {"path", Utf8ForJson(info.path.string())},
      {"format", kFeatureCacheFormat},
      {"format_version", info.format_version},
      {"model_name", Utf8ForJson(info.identity.model_name)},
      {"model_sha256", Utf8ForJson(info.identity.model_sha256)},
      {"layer", Utf8ForJson(info.identity.layer)},
      {"preprocessing", Utf8ForJson(info.identity.preprocessing)},
      {"dimension", info.identity.dimension},
      {"class_names", class_names},
      {"woc_version", Utf8ForJson(info.woc_version)},
      {"woc_commit", Utf8ForJson(info.woc_commit)},
      {"shard", Utf8ForJson(info.shard)},
      {"int8_calibration", info.int8 ? Int8CalibrationToJson(*info.int8) : nlohmann::json()},
      {"engine", info.engine ? nlohmann::json(Utf8ForJson(*info.engine)) : nlohmann::json()},
      {"compression", Utf8ForJson(info.compression)},
      {"checksum", info.checksummed ? "fletcher32" : "none"},
      {"rows_checksum", info.rows_checksummed ? "sha256" : "none"},
      {"rows", info.rows},
      {"rows_with_group", info.rows_with_group},
      {"groups", info.groups},
      {"rows_augmented", info.rows_augmented},
      {"file_size_bytes", info.file_size_bytes},
      {"counts", counts},
  };
}

std::optional<std::string> CombineFeatureEngines(const std::optional<std::string>& a,
                                                 const std::optional<std::string>& b) {
  if (!a || !b) return std::nullopt;
  std::set<std::string> names;
  for (const std::string* text : {&*a, &*b}) {
    size_t start = 0;
    while (start <= text->size()) {
      const size_t end = std::min(text->find('+', start), text->size());
      if (end > start) names.insert(text->substr(start, end - start));
      start = end + 1;
    }
  }
  std::string joined;
  for (const std::string& name : names) joined += (joined.empty() ? "" : "+") + name;
  return joined;
}

std::string DescribeFeatureEngine(const std::optional<std::string>& engine) {
  if (!engine) return "unknown (not recorded)";
  return engine->empty() ? "none (no network)" : *engine;
}

bool SameFeatureSet(const FeatureSet& a, const FeatureSet& b) {
  if (!(a.identity == b.identity) || a.class_names != b.class_names ||
      a.rows.size() != b.rows.size() || a.features.rows != b.features.rows) {
    return false;
  }
  if (!a.rows.empty() &&
      (a.features.cols != b.features.cols || a.features.type() != b.features.type())) {
    return false;
  }
  for (size_t i = 0; i < a.rows.size(); ++i) {
    const FeatureRow& x = a.rows[i];
    const FeatureRow& y = b.rows[i];
    if (x.id != y.id || x.path != y.path || x.label != y.label || x.split != y.split ||
        x.sha256 != y.sha256 || x.group != y.group || x.augmentation != y.augmentation) {
      return false;
    }
    if (!SameRowBytes(a.features, static_cast<int>(i), b.features, static_cast<int>(i))) {
      return false;
    }
  }
  return true;
}

namespace {

// Rows a merge reads from its inputs at a time, over all inputs together: with the block it
// writes, this bounds the feature values a merge holds in memory.
constexpr size_t kMergeBlockRows = 1024;

// One input of a merge: its rows, and its feature values read a block at a time.
class MergeInput {
 public:
  MergeInput(const fs::path& path, size_t block_rows)
      : path_(path), reader_(path), block_rows_(std::max<size_t>(1, block_rows)) {
    try {
      features_ = reader_.ReadRows(info_, set_);
    } catch (const H5::Exception& e) {
      throw InputError("HDF5: " + Hdf5Detail(e), {path.string()});
    }
  }

  const fs::path& path() const { return path_; }
  const FeatureCacheInfo& info() const { return info_; }
  const FeatureRow& row(size_t i) const { return set_.rows[i]; }

  // The values of row `i`, valid until the next call.
  const float* Values(size_t i) {
    if (block_.empty() || i < block_start_ ||
        i >= block_start_ + static_cast<size_t>(block_.rows)) {
      Load(i);
    }
    return block_.ptr<float>(static_cast<int>(i - block_start_));
  }

 private:
  void Load(size_t i) {
    block_start_ = i / block_rows_ * block_rows_;
    const size_t count = std::min(block_rows_, info_.rows - block_start_);
    block_.create(static_cast<int>(count), info_.identity.dimension, CV_32F);
    try {
      ReadValues(features_, block_, reader_, block_start_);
    } catch (const H5::Exception& e) {
      throw InputError("HDF5: " + Hdf5Detail(e), reader_.Context("/features"));
    }
    for (size_t r = 0; r < count; ++r) {
      const float* values = block_.ptr<float>(static_cast<int>(r));
      for (int j = 0; j < block_.cols; ++j) {
        if (std::isfinite(values[j])) continue;
        throw InputError(
            "feature " + std::to_string(j) + " is not finite (" + std::to_string(values[j]) + ")",
            {path_.string(), 0, "row '" + set_.rows[block_start_ + r].id + "'"});
      }
    }
  }

  fs::path path_;
  CacheReader reader_;
  size_t block_rows_;
  FeatureCacheInfo info_;
  FeatureSet set_;  // The rows; no feature values.
  H5::DataSet features_;
  cv::Mat block_;  // Rows [block_start_, block_start_ + block_.rows) of /features.
  size_t block_start_ = 0;
};

using MergeInputs = std::vector<std::unique_ptr<MergeInput>>;

std::string JoinNames(const std::vector<std::string>& names) {
  std::string text;
  for (const std::string& name : names) text += (text.empty() ? "" : ", ") + name;
  return "[" + text + "]";
}

void CheckSameFeatures(const MergeInput& first, const MergeInput& input) {
  const FeatureCacheInfo& a = first.info();
  const FeatureCacheInfo& b = input.info();
  if (!(b.identity == a.identity)) {
    throw InputError(
        ExpectedFound(
            "the features of " + first.path().string() + " (" + ToString(a.identity) + ")",
            ToString(b.identity) + " (another model, layer or preprocessing)"),
        {input.path().string()});
  }
  if (b.class_names != a.class_names) {
    throw InputError(
        ExpectedFound("the classes of " + first.path().string() + " " + JoinNames(a.class_names),
                      JoinNames(b.class_names)),
        {input.path().string()});
  }
}

// The merge writes over a missing file or a cache of the features it merges; over anything
// else only when asked (`replace_other`), and never over one of its inputs.
void CheckMergeOutput(const MergeInputs& inputs, const fs::path& output, bool replace_other) {
  RequireWritableFileTarget(output, "the merge output");
  std::error_code error;
  if (!fs::exists(fs::symlink_status(output, error))) return;
  for (const auto& input : inputs) {
    if (fs::equivalent(input->path(), output, error)) {
      throw UsageError("the merge output " + output.string() + " is also an input (" +
                       input->path().string() +
                       "): a merge writes a new cache; name a file that is not an input");
    }
  }
  const FeatureIdentity& identity = inputs.front()->info().identity;
  std::string problem;
  try {
    CacheReader reader(output);
    FeatureCacheInfo info;
    FeatureSet rows;
    reader.ReadRows(info, rows);
    if (info.identity == identity) return;
    problem = "a cache of other features (" + ToString(info.identity) + ")";
  } catch (const InputError& e) {
    problem = std::string("not a readable feature cache (") + e.what() + ")";
  } catch (const H5::Exception& e) {
    problem = "not a readable feature cache (HDF5: " + Hdf5Detail(e) + ")";
  }
  if (replace_other) return;
  throw InputError("refusing to replace a file that is " + problem + " with a cache of " +
                       ToString(identity) +
                       ": choose another output, or replace it on purpose (merge --force)",
                   {output.string()});
}

struct MergeSource {
  size_t input;
  size_t row;
};

// Rows also in an earlier input must agree in every field and in their feature bytes.
void CheckDuplicate(MergeInputs& inputs, const MergeSource& first, const MergeSource& again) {
  const FeatureRow& a = inputs[first.input]->row(first.row);
  const FeatureRow& b = inputs[again.input]->row(again.row);
  std::string difference = RowDifference(a, b, inputs[first.input]->info().class_names);
  const size_t row_bytes =
      static_cast<size_t>(inputs[first.input]->info().identity.dimension) * sizeof(float);
  if (difference.empty() && std::memcmp(inputs[first.input]->Values(first.row),
                                        inputs[again.input]->Values(again.row),
                                        row_bytes) != 0) {
    difference = "different feature values";
    const auto& engine_a = inputs[first.input]->info().engine;
    const auto& engine_b = inputs[again.input]->info().engine;
    // Engines agree to 1e-4, not to the bit, so a row two engines computed differs.
    if (engine_a != engine_b) {
      difference += " (the caches' engines are " + DescribeFeatureEngine(engine_a) + " and " +
                    DescribeFeatureEngine(engine_b) +
                    ", which agree to rounding, not to the bit: merge caches of one engine, "
                    "or shards that do not overlap)";
    }
  }
  if (!difference.empty()) {
    throw InputError("row also in " + inputs[first.input]->path().string() +
                         " with other content: " + difference,
                     {inputs[again.input]->path().string(), 0, "row '" + b.id + "'"});
  }
}

// The merged rows sorted by id, each taken from the first input that has it.
std::vector<MergeSource> PlanMerge(MergeInputs& inputs, FeatureCacheMergeSummary& summary) {
  std::unordered_map<std::string_view, MergeSource> by_id;
  std::vector<std::pair<std::string_view, MergeSource>> order;
  for (size_t s = 0; s < inputs.size(); ++s) {
    summary.rows_read += inputs[s]->info().rows;
    for (size_t r = 0; r < inputs[s]->info().rows; ++r) {
      const std::string_view id = inputs[s]->row(r).id;
      const auto [it, inserted] = by_id.emplace(id, MergeSource{s, r});
      if (inserted) {
        order.emplace_back(id, MergeSource{s, r});
        continue;
      }
      CheckDuplicate(inputs, it->second, {s, r});
      ++summary.rows_duplicate;
    }
  }
  std::sort(
      order.begin(), order.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  std::vector<MergeSource> sources;
  sources.reserve(order.size());
  for (const auto& [id, source] : order) sources.push_back(source);
  return sources;
}

void WriteMerged(const fs::path& temporary,
                 const internal::Hdf5WriteGuard& guard,
                 MergeInputs& inputs,
                 const std::vector<MergeSource>& sources,
                 const FeatureCacheWriteOptions& options) {
  const FeatureCacheInfo& first = inputs.front()->info();
  CacheHeader header{first.identity, first.class_names, first.int8, sources.size()};
  for (const MergeSource& source : sources) {
    const FeatureRow& row = inputs[source.input]->row(source.row);
    header.with_groups = header.with_groups || !row.group.empty();
    header.with_augmentations = header.with_augmentations || !row.augmentation.empty();
  }
  CacheFileWriter writer(temporary, guard, header, options);
  const size_t block = writer.block_rows();
  const size_t row_bytes = static_cast<size_t>(first.identity.dimension) * sizeof(float);
  cv::Mat values;
  std::vector<const FeatureRow*> rows;
  for (size_t start = 0; start < sources.size(); start += block) {
    const size_t count = std::min(block, sources.size() - start);
    values.create(static_cast<int>(count), first.identity.dimension, CV_32F);
    rows.clear();
    for (size_t k = 0; k < count; ++k) {
      const MergeSource& source = sources[start + k];
      rows.push_back(&inputs[source.input]->row(source.row));
      std::memcpy(values.ptr<float>(static_cast<int>(k)),
                  inputs[source.input]->Values(source.row),
                  row_bytes);
    }
    writer.Append(rows, values);
  }
  writer.Finish();
}

}  // namespace

void FeatureCacheMergeOptions::Check() const { write.Check(); }

FeatureCacheMergeSummary MergeFeatureCaches(const std::vector<fs::path>& inputs,
                                            const fs::path& output,
                                            const FeatureCacheMergeOptions& options) {
  options.Check();
  if (inputs.empty()) throw UsageError(ExpectedFound("at least one cache to merge", "none"));
  std::lock_guard<std::mutex> lock(Hdf5Mutex());
  SilenceHdf5();
  FeatureCacheMergeSummary summary;
  summary.inputs = inputs;
  summary.output = output;
  MergeInputs sources;
  for (const fs::path& input : inputs) {
    sources.push_back(
        std::make_unique<MergeInput>(input, std::max<size_t>(1, kMergeBlockRows / inputs.size())));
    const FeatureCacheInfo& info = sources.back()->info();
    summary.engine =
        sources.size() == 1 ? info.engine : CombineFeatureEngines(summary.engine, info.engine);
    CheckSameFeatures(*sources.front(), *sources.back());
  }
  CheckMergeOutput(sources, output, options.replace_other_output);
  const std::vector<MergeSource> plan = PlanMerge(sources, summary);
  FeatureCacheWriteOptions write_options = options.write;
  write_options.engine = summary.engine;
  WriteCacheAtomically(output,
                       [&](const fs::path& temporary, const internal::Hdf5WriteGuard& guard) {
                         WriteMerged(temporary, guard, sources, plan, write_options);
                       });
  summary.rows_written = plan.size();
  return summary;
}

}  // namespace woc
