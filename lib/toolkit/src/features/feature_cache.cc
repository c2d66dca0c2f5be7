#include "woc/toolkit/features/feature_cache.h"

#include <H5Cpp.h>
#include <algorithm>
#include <cctype>
#include <cstring>
#include <iomanip>
#include <mutex>
#include <set>
#include <sstream>
#include <unordered_map>

#include "woc/runtime/base/build_info.h"
#include "woc/runtime/base/error.h"
#include "woc/runtime/base/json_input.h"
#include "woc/runtime/base/log.h"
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

void WriteStrings(hid_t parent, const char* name, const std::vector<std::string>& values) {
  const hsize_t count = values.size();
  const Handle space(H5Screate_simple(1, &count, nullptr), H5Sclose, "H5Screate_simple");
  const Handle type = StringType();
  const Handle properties = UntimedCreateProperties(H5P_DATASET_CREATE);
  const Handle dataset(
      H5Dcreate2(parent, name, type.get(), space.get(), H5P_DEFAULT, properties.get(), H5P_DEFAULT),
      H5Dclose,
      "H5Dcreate2");
  if (values.empty()) return;
  std::vector<const char*> pointers;
  pointers.reserve(values.size());
  for (const std::string& value : values) pointers.push_back(value.c_str());
  Check(H5Dwrite(dataset.get(), type.get(), H5S_ALL, H5S_ALL, H5P_DEFAULT, pointers.data()),
        "H5Dwrite");
}

void WriteLabels(hid_t parent, const std::vector<int32_t>& labels) {
  const hsize_t count = labels.size();
  const Handle space(H5Screate_simple(1, &count, nullptr), H5Sclose, "H5Screate_simple");
  const Handle properties = UntimedCreateProperties(H5P_DATASET_CREATE);
  const Handle dataset(
      H5Dcreate2(
          parent, "label", H5T_STD_I32LE, space.get(), H5P_DEFAULT, properties.get(), H5P_DEFAULT),
      H5Dclose,
      "H5Dcreate2");
  if (labels.empty()) return;
  Check(H5Dwrite(dataset.get(), H5T_NATIVE_INT32, H5S_ALL, H5S_ALL, H5P_DEFAULT, labels.data()),
        "H5Dwrite");
}

bool DeflateAvailable() {
  if (H5Zfilter_avail(H5Z_FILTER_DEFLATE) <= 0) return false;
  unsigned config = 0;
  if (H5Zget_filter_info(H5Z_FILTER_DEFLATE, &config) < 0) return false;
  return (config & H5Z_FILTER_CONFIG_ENCODE_ENABLED) != 0;
}

void WriteFeatures(hid_t parent,
                   const cv::Mat& features,
                   int dimension,
                   const FeatureCacheWriteOptions& options) {
  const hsize_t rows = static_cast<hsize_t>(features.rows);
  const hsize_t dims[2] = {rows, static_cast<hsize_t>(dimension)};
  const hsize_t max_dims[2] = {H5S_UNLIMITED, static_cast<hsize_t>(dimension)};
  const Handle space(H5Screate_simple(2, dims, max_dims), H5Sclose, "H5Screate_simple");
  const hsize_t row_bytes = static_cast<hsize_t>(dimension) * sizeof(float);
  hsize_t chunk_rows = std::max<hsize_t>(1, static_cast<hsize_t>(options.chunk_bytes) / row_bytes);
  chunk_rows = std::min(chunk_rows, std::max<hsize_t>(rows, 1));
  const hsize_t chunk[2] = {chunk_rows, static_cast<hsize_t>(dimension)};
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
  const Handle dataset(H5Dcreate2(parent,
                                  "features",
                                  H5T_IEEE_F32LE,
                                  space.get(),
                                  H5P_DEFAULT,
                                  properties.get(),
                                  H5P_DEFAULT),
                       H5Dclose,
                       "H5Dcreate2");
  if (rows == 0) return;
  const cv::Mat contiguous = features.isContinuous() ? features : features.clone();
  Check(
      H5Dwrite(
          dataset.get(), H5T_NATIVE_FLOAT, H5S_ALL, H5S_ALL, H5P_DEFAULT, contiguous.ptr<float>()),
      "H5Dwrite");
}

void WriteCacheFile(const fs::path& path,
                    const FeatureSet& set,
                    const FeatureCacheWriteOptions& options) {
  const Handle creation = UntimedCreateProperties(H5P_FILE_CREATE);
  const Handle access = UnlockedAccessProperties();
  const Handle file(
      H5Fcreate(path.c_str(), H5F_ACC_TRUNC, creation.get(), access.get()), H5Fclose, "H5Fcreate");
  const BuildInfo& build = GetBuildInfo();
  WriteStringAttribute(file.get(), "format", kFeatureCacheFormat);
  WriteIntAttribute(file.get(), "format_version",
                    CountAugmented(set.rows) > 0 ? kFeatureCacheAugmentedFormatVersion
                                                 : kFeatureCacheFormatVersion);
  WriteStringAttribute(file.get(), "model_name", set.identity.model_name);
  WriteStringAttribute(file.get(), "model_sha256", set.identity.model_sha256);
  WriteStringAttribute(file.get(), "layer", set.identity.layer);
  WriteStringAttribute(file.get(), "preprocessing", set.identity.preprocessing);
  WriteIntAttribute(file.get(), "dimension", set.identity.dimension);
  WriteStringAttribute(file.get(), "woc_version", build.version);
  WriteStringAttribute(file.get(), "woc_commit", build.git_commit);
  WriteStringAttribute(file.get(), "shard", options.shard);
  if (options.engine) WriteStringAttribute(file.get(), "engine", *options.engine);
  if (set.int8) {
    WriteStringAttribute(file.get(), "int8_calibration", Int8CalibrationToJson(*set.int8).dump());
  }

  WriteFeatures(file.get(), set.features, set.identity.dimension, options);
  WriteStrings(file.get(), "class_names", set.class_names);

  const Handle group_properties = UntimedCreateProperties(H5P_GROUP_CREATE);
  const Handle group(
      H5Gcreate2(file.get(), "rows", H5P_DEFAULT, group_properties.get(), H5P_DEFAULT),
      H5Gclose,
      "H5Gcreate2");
  std::vector<std::string> ids, paths, splits, digests, photo_groups, augmentations;
  std::vector<int32_t> labels;
  for (const FeatureRow& row : set.rows) {
    ids.push_back(row.id);
    paths.push_back(row.path);
    splits.push_back(row.split);
    digests.push_back(row.sha256);
    photo_groups.push_back(row.group);
    augmentations.push_back(row.augmentation);
    labels.push_back(row.label);
  }
  WriteStrings(group.get(), "id", ids);
  WriteStrings(group.get(), "path", paths);
  WriteStrings(group.get(), "split", splits);
  WriteStrings(group.get(), "sha256", digests);
  if (CountGroups(set.rows).rows_with_group > 0) WriteStrings(group.get(), "group", photo_groups);
  if (CountAugmented(set.rows) > 0) WriteStrings(group.get(), "augmentation", augmentations);
  WriteLabels(group.get(), labels);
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
void ReadValues(H5::DataSet& dataset, cv::Mat& values, const CacheReader& reader) {
  const herr_t status = H5Dread(
      dataset.getId(), H5T_NATIVE_FLOAT, H5S_ALL, H5S_ALL, H5P_DEFAULT, values.ptr<float>());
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
  WriteAtomically(path, [&](const fs::path& temporary) {
    std::lock_guard<std::mutex> lock(Hdf5Mutex());
    SilenceHdf5();
    try {
      WriteCacheFile(temporary, set, options);
    } catch (const H5::Exception& e) {
      throw IoError("cannot write the feature cache: HDF5: " + Hdf5Detail(e), {path.string()});
    }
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

std::string FormatFeatureCacheInfo(const FeatureCacheInfo& info) {
  std::ostringstream out;
  out << "feature cache  " << info.path.string() << '\n'
      << "  features     " << ToString(info.identity) << '\n'
      << "  model        " << info.identity.model_name << '\n'
      << "  model sha256 "
      << (info.identity.model_sha256.empty() ? "-" : info.identity.model_sha256) << '\n'
      << "  layer        " << info.identity.layer << '\n';
  if (IsRecipeSet(info.identity)) {
    // Each recipe with its own identity, in column order, rather than the raw JSON list.
    int column = 0;
    for (const FeatureIdentity& part : RecipeSetParts(info.identity, info.path.string())) {
      out << "  recipe       " << part.layer << ": columns " << column << "-"
          << column + part.dimension - 1 << ", " << part.preprocessing << '\n';
      column += part.dimension;
    }
  } else {
    out << "  preprocessing " << info.identity.preprocessing << '\n';
  }
  out << "  dimension    " << info.identity.dimension << '\n'
      << "  rows         " << info.rows << '\n'
      << "  groups       " << DescribeGroups(info) << '\n';
  if (info.rows_augmented > 0) {
    out << "  augmented    " << info.rows_augmented
        << " derived rows (mirror images; trained on with --augment, never evaluated)\n";
  }
  out << "  shard        " << (info.shard.empty() ? "all images" : info.shard) << '\n'
      << "  engine       " << DescribeFeatureEngine(info.engine) << '\n'
      << "  precision    " << DescribePrecision(info.int8) << '\n'
      << "  compression  " << info.compression << '\n'
      << "  checksum     "
      << (info.checksummed ? "fletcher32 per chunk" : "none (written by an older woc)") << '\n'
      << "  file size    " << info.file_size_bytes << " bytes\n"
      << "  written by   woc " << info.woc_version << " (" << info.woc_commit << ")\n"
      << "  format       " << kFeatureCacheFormat << " v" << info.format_version << '\n';
  std::set<std::string> splits;
  for (const auto& [name, by_split] : info.counts) {
    for (const auto& [split, count] : by_split) splits.insert(split);
  }
  size_t width = 5;
  for (const std::string& name : info.class_names) width = std::max(width, name.size());
  out << '\n' << std::left << std::setw(static_cast<int>(width) + 2) << "class";
  for (const std::string& split : splits) {
    out << std::right << std::setw(10) << (split.empty() ? "(none)" : split);
  }
  out << std::right << std::setw(10) << "total" << '\n';
  std::map<std::string, size_t> split_totals;
  for (const std::string& name : info.class_names) {
    out << std::left << std::setw(static_cast<int>(width) + 2) << name;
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
  out << std::left << std::setw(static_cast<int>(width) + 2) << "total";
  for (const std::string& split : splits) out << std::right << std::setw(10) << split_totals[split];
  out << std::right << std::setw(10) << info.rows << '\n';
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

FeatureCacheMergeSummary MergeFeatureCaches(const std::vector<fs::path>& inputs,
                                            const fs::path& output,
                                            const FeatureCacheWriteOptions& options) {
  options.Check();
  if (inputs.empty()) throw UsageError(ExpectedFound("at least one cache to merge", "none"));
  FeatureCacheMergeSummary summary;
  summary.inputs = inputs;
  summary.output = output;
  std::vector<FeatureSet> sets;
  std::vector<std::optional<std::string>> engines;
  for (const fs::path& input : inputs) {
    FeatureCacheInfo info;
    sets.push_back(LoadFeatureCache(input, &info));
    engines.push_back(info.engine);
    summary.engine =
        sets.size() == 1 ? info.engine : CombineFeatureEngines(summary.engine, info.engine);
    const FeatureSet& set = sets.back();
    summary.rows_read += set.size();
    if (sets.size() == 1) continue;
    const FeatureSet& first = sets.front();
    if (!(set.identity == first.identity)) {
      throw InputError(
          ExpectedFound(
              "the features of " + inputs.front().string() + " (" + ToString(first.identity) + ")",
              ToString(set.identity) + " (another model, layer or preprocessing)"),
          {input.string()});
    }
    if (set.class_names != first.class_names) {
      auto join = [](const std::vector<std::string>& names) {
        std::string text;
        for (const std::string& name : names) text += (text.empty() ? "" : ", ") + name;
        return "[" + text + "]";
      };
      throw InputError(
          ExpectedFound("the classes of " + inputs.front().string() + " " + join(first.class_names),
                        join(set.class_names)),
          {input.string()});
    }
  }
  struct Source {
    size_t set;
    int row;
  };
  std::unordered_map<std::string, Source> by_id;
  std::vector<std::pair<std::string, Source>> order;
  for (size_t s = 0; s < sets.size(); ++s) {
    for (size_t r = 0; r < sets[s].rows.size(); ++r) {
      const FeatureRow& row = sets[s].rows[r];
      const Source source{s, static_cast<int>(r)};
      const auto [it, inserted] = by_id.emplace(row.id, source);
      if (inserted) {
        order.emplace_back(row.id, source);
        continue;
      }
      const FeatureSet& other = sets[it->second.set];
      const FeatureRow& other_row = other.rows[static_cast<size_t>(it->second.row)];
      std::string difference = RowDifference(other_row, row, sets[s].class_names);
      if (difference.empty() &&
          !SameRowBytes(other.features, it->second.row, sets[s].features, source.row)) {
        difference = "different feature values";
        // Engines agree to 1e-4, not to the bit, so a row two engines computed differs.
        if (engines[it->second.set] != engines[s]) {
          difference += " (the caches' engines are " +
                        DescribeFeatureEngine(engines[it->second.set]) + " and " +
                        DescribeFeatureEngine(engines[s]) +
                        ", which agree to rounding, not to the bit: merge caches of one engine, "
                        "or shards that do not overlap)";
        }
      }
      if (!difference.empty()) {
        throw InputError(
            "row also in " + inputs[it->second.set].string() + " with other content: " + difference,
            {inputs[s].string(), 0, "row '" + row.id + "'"});
      }
      ++summary.rows_duplicate;
    }
  }
  std::sort(
      order.begin(), order.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  FeatureSet merged;
  merged.identity = sets.front().identity;
  merged.int8 = sets.front().int8;  // Equal identities name the same calibration.
  merged.class_names = sets.front().class_names;
  merged.features.create(static_cast<int>(order.size()), merged.identity.dimension, CV_32F);
  for (size_t i = 0; i < order.size(); ++i) {
    const Source& source = order[i].second;
    const FeatureSet& set = sets[source.set];
    merged.rows.push_back(set.rows[static_cast<size_t>(source.row)]);
    set.features.row(source.row).copyTo(merged.features.row(static_cast<int>(i)));
  }
  FeatureCacheWriteOptions write_options = options;
  write_options.engine = summary.engine;
  WriteFeatureCache(output, merged, write_options);
  summary.rows_written = merged.size();
  return summary;
}

}  // namespace woc
