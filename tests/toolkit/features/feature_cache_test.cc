// The feature cache: the HDF5 file format and its refusals, and ExtractFeatures (incremental
// updates, workers, shards and merge, failures, resuming from the journal, and a real SIGKILL).
#include "woc/toolkit/features/feature_cache.h"

#include <chrono>
#include <fcntl.h>
#include <fstream>
#include <gtest/gtest.h>
#include <hdf5.h>
#include <map>
#include <random>
#include <set>
#include <signal.h>
#include <sys/file.h>
#include <sys/wait.h>
#include <thread>
#include <unistd.h>

#include "error_message.h"
#include "fake_feature_extractor.h"
#include "image_bombs.h"
#include "test_support.h"

#include "woc/runtime/base/build_info.h"
#include "woc/runtime/base/error.h"
#include "woc/runtime/features/hog_feature_extractor.h"
#include "woc/toolkit/features/feature_extraction.h"
#include "woc/toolkit/support/atomic_file.h"
#include "woc/toolkit/support/csv_reader.h"

namespace woc {
namespace {

namespace fs = std::filesystem;
using testing::FakeFeatureExtractor;
using testing::TemporaryDirectory;

FeatureSet RandomSet(size_t rows, int dimension, uint64_t seed) {
  FeatureSet set;
  set.identity = {
      "caffenet", Sha256Hex("weights"), "relu7", "resize 227 mean 104/117/123", dimension};
  set.class_names = {"forklift", "human", "pallet"};
  set.features.create(static_cast<int>(rows), dimension, CV_32F);
  cv::RNG rng(seed);
  if (rows > 0) rng.fill(set.features, cv::RNG::NORMAL, 0, 1);
  for (size_t i = 0; i < rows; ++i) {
    FeatureRow row;
    row.id = "img-" + std::to_string(1000 + i);
    row.path = "images/" + row.id + ".png";
    row.label = static_cast<int>(i % 3);
    row.split = i % 4 == 0 ? "test" : (i % 7 == 0 ? "" : "train");
    row.sha256 = Sha256Hex(row.id);
    set.rows.push_back(row);
  }
  return set;
}

// Images in ROOT/SPLIT/CLASS/*.png whose sizes vary with the seed (never the fake's bad widths).
void MakeDataset(const fs::path& root, int per_class, uint64_t seed = 7) {
  const char* classes[] = {"forklift", "human", "pallet"};
  for (int c = 0; c < 3; ++c) {
    for (int i = 0; i < per_class; ++i) {
      const uint64_t image_seed = seed * 1000 + static_cast<uint64_t>(c * 100 + i);
      const std::string split = i % 3 == 0 ? "test" : "train";
      const int width = 20 + static_cast<int>(image_seed % 11);  // 20..30
      testing::WriteRandomPng(root / split / classes[c] / ("img" + std::to_string(i) + ".png"),
                              image_seed,
                              width,
                              18 + i % 5);
    }
  }
}

FeatureExtractorFactory FakeFactory(std::string layer = "stats", int delay_ms = 0) {
  return [layer, delay_ms] { return std::make_unique<FakeFeatureExtractor>(layer, delay_ms); };
}

FeatureExtractionOptions Options(const fs::path& dataset, const fs::path& output, int workers = 1) {
  FeatureExtractionOptions options;
  options.dataset = dataset;
  options.output = output;
  options.workers = workers;
  options.batch_size = 4;
  return options;
}

// Cancels the run after `batches` batches are safe in the journal.
class CancelAfter : public ProgressReporter {
 public:
  CancelAfter(CancellationToken& token, size_t batches) : token_(token), batches_(batches) {}
  void Start(std::string_view task, size_t) override { features_ = task == "features"; }
  void Advance(size_t) override {
    if (features_ && ++seen_ >= batches_) token_.Cancel();
  }
  void Finish() override {}
  // Batches that reached the journal, including those finished after the cancel.
  size_t batches() const { return seen_; }

 private:
  CancellationToken& token_;
  size_t batches_;
  size_t seen_ = 0;
  bool features_ = false;
};

// --- The file format ------------------------------------------------------------------------

TEST(FeatureCacheTest, WritesAndLoadsEveryField) {
  TemporaryDirectory dir;
  const FeatureSet set = RandomSet(50, 33, 1);
  WriteFeatureCache(dir / "cache.h5", set);
  const FeatureSet loaded = LoadFeatureCache(dir / "cache.h5");
  EXPECT_TRUE(SameFeatureSet(set, loaded));
  EXPECT_EQ(loaded.rows[4].split, "test");
  EXPECT_EQ(loaded.rows[7].split, "");
  EXPECT_EQ(cv::norm(set.features, loaded.features, cv::NORM_INF), 0.0);

  const FeatureCacheInfo info = ReadFeatureCacheInfo(dir / "cache.h5");
  EXPECT_EQ(info.identity, set.identity);
  EXPECT_EQ(info.rows, 50u);
  EXPECT_EQ(info.class_names, set.class_names);
  EXPECT_EQ(info.woc_version, GetBuildInfo().version);
  EXPECT_EQ(info.woc_commit, GetBuildInfo().git_commit);
  EXPECT_EQ(info.format_version, kFeatureCacheFormatVersion);
  EXPECT_EQ(info.shard, "");
  EXPECT_EQ(info.compression,
            "shuffle+deflate(" + std::to_string(FeatureCacheWriteOptions{}.deflate_level) + ")");
  std::map<std::string, std::map<std::string, size_t>> counts;
  for (const FeatureRow& row : set.rows) counts[set.class_names[row.label]][row.split]++;
  EXPECT_EQ(info.counts, counts);
  const std::string text = FormatFeatureCacheInfo(info);
  EXPECT_NE(text.find("relu7"), std::string::npos) << text;
  EXPECT_NE(text.find("forklift"), std::string::npos) << text;
  EXPECT_EQ(ToJson(info)["rows"], 50);
}

TEST(FeatureCacheTest, EqualContentGivesEqualBytesAndEmptySetsWork) {
  TemporaryDirectory dir;
  const FeatureSet set = RandomSet(20, 8, 2);
  WriteFeatureCache(dir / "a.h5", set);
  std::this_thread::sleep_for(std::chrono::milliseconds(1100));  // A time stamp would differ.
  WriteFeatureCache(dir / "b.h5", set);
  EXPECT_EQ(ReadFile(dir / "a.h5"), ReadFile(dir / "b.h5"));

  FeatureSet empty = RandomSet(0, 8, 3);
  WriteFeatureCache(dir / "empty.h5", empty);
  const FeatureSet loaded = LoadFeatureCache(dir / "empty.h5");
  EXPECT_EQ(loaded.size(), 0u);
  EXPECT_EQ(loaded.identity.dimension, 8);
  EXPECT_EQ(loaded.class_names, empty.class_names);

  FeatureCacheWriteOptions plain;
  plain.deflate_level = 0;
  WriteFeatureCache(dir / "plain.h5", set, plain);
  EXPECT_EQ(ReadFeatureCacheInfo(dir / "plain.h5").compression, "none");
  EXPECT_TRUE(SameFeatureSet(LoadFeatureCache(dir / "plain.h5"), set));
  plain.deflate_level = 10;
  EXPECT_THROW(WriteFeatureCache(dir / "x.h5", set, plain), UsageError);
}

TEST(FeatureCacheTest, RefusesInconsistentSetsAndKeepsTheOldFile) {
  TemporaryDirectory dir;
  const FeatureSet good = RandomSet(5, 4, 4);
  WriteFeatureCache(dir / "cache.h5", good);
  FeatureSet bad = good;
  bad.rows[2].label = 3;
  EXPECT_THROW(WriteFeatureCache(dir / "cache.h5", bad), InputError);
  bad = good;
  bad.features = good.features.clone();  // cv::Mat copies share data.
  bad.features.at<float>(1, 1) = std::numeric_limits<float>::infinity();
  EXPECT_THROW(WriteFeatureCache(dir / "cache.h5", bad), InputError);
  EXPECT_TRUE(SameFeatureSet(LoadFeatureCache(dir / "cache.h5"), good));
  for (const auto& entry : fs::directory_iterator(dir.path())) {
    EXPECT_EQ(entry.path().filename(), "cache.h5");  // No temporary left behind.
  }
}

// Edits a valid cache with the HDF5 C API to make it wrong in one way.
void Edit(const fs::path& path, const std::function<void(hid_t file)>& edit) {
  const hid_t file = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  ASSERT_GE(file, 0);
  edit(file);
  H5Fclose(file);
}

void ReplaceFeatures(hid_t file, hsize_t rows, hsize_t cols, hid_t type) {
  H5Ldelete(file, "features", H5P_DEFAULT);
  const hsize_t dims[2] = {rows, cols};
  const hid_t space = H5Screate_simple(cols == 0 ? 1 : 2, dims, nullptr);
  const hid_t dataset =
      H5Dcreate2(file, "features", type, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  H5Dclose(dataset);
  H5Sclose(space);
}

struct BrokenCase {
  std::string name;
  std::function<void(const fs::path&)> damage;
  std::string expected_text;
};

TEST(FeatureCacheTest, RefusesWrongCachesNamingTheFileAndTheProblem) {
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  const FeatureSet set = RandomSet(6, 4, 5);
  const std::vector<BrokenCase> cases = {
      {"text",
       [](const fs::path& p) { testing::WriteTextFile(p, "features,1,2\n"); },
       "expected an HDF5 file"},
      {"truncated",
       [](const fs::path& p) {
         const std::string bytes = ReadFile(p);
         testing::WriteTextFile(p, bytes.substr(0, bytes.size() / 2));
       },
       "HDF5"},
      {"no_model_attribute",
       [](const fs::path& p) { Edit(p, [](hid_t f) { H5Adelete(f, "model_name"); }); },
       "attribute model_name"},
      {"no_woc_commit",
       [](const fs::path& p) { Edit(p, [](hid_t f) { H5Adelete(f, "woc_commit"); }); },
       "attribute woc_commit"},
      {"other_format",
       [](const fs::path& p) {
         Edit(p, [](hid_t f) {
           H5Adelete(f, "format");
           const hid_t type = H5Tcopy(H5T_C_S1);
           H5Tset_size(type, 5);
           const hid_t space = H5Screate(H5S_SCALAR);
           const hid_t attribute = H5Acreate2(f, "format", type, space, H5P_DEFAULT, H5P_DEFAULT);
           H5Awrite(attribute, type, "other");
           H5Aclose(attribute);
           H5Sclose(space);
           H5Tclose(type);
         });
       },
       "found 'other'"},
      {"no_sha256_rows",
       [](const fs::path& p) {
         Edit(p, [](hid_t f) { H5Ldelete(f, "rows/sha256", H5P_DEFAULT); });
       },
       "dataset /rows/sha256"},
      {"no_rows_group",
       [](const fs::path& p) { Edit(p, [](hid_t f) { H5Ldelete(f, "rows", H5P_DEFAULT); }); },
       "dataset /rows/id"},
      {"wrong_columns",
       [](const fs::path& p) {
         Edit(p, [](hid_t f) { ReplaceFeatures(f, 6, 5, H5T_IEEE_F32LE); });
       },
       "expected 4 columns"},
      {"wrong_rows",
       [](const fs::path& p) {
         Edit(p, [](hid_t f) { ReplaceFeatures(f, 7, 4, H5T_IEEE_F32LE); });
       },
       "expected 7 entries"},
      {"one_dimensional",
       [](const fs::path& p) {
         Edit(p, [](hid_t f) { ReplaceFeatures(f, 24, 0, H5T_IEEE_F32LE); });
       },
       "expected 2 dimension(s), found 1"},
      {"float64",
       [](const fs::path& p) {
         Edit(p, [](hid_t f) { ReplaceFeatures(f, 6, 4, H5T_IEEE_F64LE); });
       },
       "float32"},
  };
  for (const BrokenCase& broken : cases) {
    TemporaryDirectory dir;
    const fs::path path = dir / (broken.name + ".h5");
    WriteFeatureCache(path, set);
    broken.damage(path);
    for (int reader = 0; reader < 2; ++reader) {
      try {
        if (reader == 0) {
          LoadFeatureCache(path);
        } else {
          ReadFeatureCacheInfo(path);
        }
        ADD_FAILURE() << broken.name << " was accepted";
      } catch (const InputError& error) {
        const std::string message = error.what();
        EXPECT_EQ(error.context().file, path.string()) << broken.name;
        EXPECT_NE(message.find(broken.expected_text), std::string::npos)
            << broken.name << ": " << message;
      }
    }
  }
  TemporaryDirectory dir;
  EXPECT_THROW(LoadFeatureCache(dir / "missing.h5"), IoError);
  const std::string message = testing::ErrorMessage([&] { LoadFeatureCache(dir / "missing.h5"); });
  EXPECT_NE(message.find("missing.h5"), std::string::npos) << message;
}

TEST(FeatureCacheTest, RefusesOutOfRangeLabels) {
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  TemporaryDirectory dir;
  const fs::path path = dir / "labels.h5";
  WriteFeatureCache(path, RandomSet(6, 4, 6));
  Edit(path, [](hid_t f) {
    const hid_t dataset = H5Dopen2(f, "rows/label", H5P_DEFAULT);
    const int32_t labels[6] = {0, 1, 2, 9, 0, 1};
    H5Dwrite(dataset, H5T_NATIVE_INT32, H5S_ALL, H5S_ALL, H5P_DEFAULT, labels);
    // As another writer would leave it: no checksum, which would refuse the edit first.
    H5Adelete(dataset, "values_sha256");
    H5Dclose(dataset);
  });
  const std::string message = testing::ErrorMessage([&] { LoadFeatureCache(path); });
  EXPECT_NE(message.find(path.string()), std::string::npos) << message;
  EXPECT_NE(message.find("found 9"), std::string::npos) << message;
  EXPECT_NE(message.find("img-1003"), std::string::npos) << message;
}

// --- Merging ----------------------------------------------------------------------------------

TEST(FeatureCacheTest, MergeJoinsSortsAndChecksAgreement) {
  TemporaryDirectory dir;
  const FeatureSet all = RandomSet(30, 6, 7);
  FeatureSet first = all, second = all;
  auto keep = [](FeatureSet& set, auto predicate) {
    FeatureSet kept;
    kept.identity = set.identity;
    kept.class_names = set.class_names;
    for (size_t i = 0; i < set.rows.size(); ++i) {
      if (!predicate(i)) continue;
      kept.rows.push_back(set.rows[i]);
      kept.features.push_back(set.features.row(static_cast<int>(i)));
    }
    set = kept;
  };
  keep(first, [](size_t i) { return i % 2 == 1 || i == 4; });  // Row 4 in both.
  keep(second, [](size_t i) { return i % 2 == 0; });
  WriteFeatureCache(dir / "b.h5", first);
  WriteFeatureCache(dir / "a.h5", second);
  const FeatureCacheMergeSummary summary =
      MergeFeatureCaches({dir / "b.h5", dir / "a.h5"}, dir / "merged.h5");
  EXPECT_EQ(summary.rows_read, 31u);
  EXPECT_EQ(summary.rows_duplicate, 1u);
  EXPECT_EQ(summary.rows_written, 30u);
  EXPECT_TRUE(SameFeatureSet(LoadFeatureCache(dir / "merged.h5"), all));

  FeatureSet other_layer = second;
  other_layer.identity.layer = "fc6";
  WriteFeatureCache(dir / "fc6.h5", other_layer);
  std::string message = testing::ErrorMessage([&] {
    MergeFeatureCaches({dir / "b.h5", dir / "fc6.h5"}, dir / "m.h5");
  });
  EXPECT_NE(message.find("fc6.h5"), std::string::npos) << message;
  EXPECT_NE(message.find("another model, layer or preprocessing"), std::string::npos) << message;

  FeatureSet other_classes = second;
  other_classes.class_names = {"forklift", "pallet", "human"};
  WriteFeatureCache(dir / "classes.h5", other_classes);
  message = testing::ErrorMessage([&] {
    MergeFeatureCaches({dir / "b.h5", dir / "classes.h5"}, dir / "m.h5");
  });
  EXPECT_NE(message.find("classes.h5"), std::string::npos) << message;
  EXPECT_NE(message.find("[forklift, human, pallet]"), std::string::npos) << message;

  FeatureSet conflicting = second;
  conflicting.features = second.features.clone();
  conflicting.features.at<float>(2, 0) += 1.0f;  // Row 4, which `first` also has.
  WriteFeatureCache(dir / "conflict.h5", conflicting);
  message = testing::ErrorMessage([&] {
    MergeFeatureCaches({dir / "b.h5", dir / "conflict.h5"}, dir / "m.h5");
  });
  EXPECT_NE(message.find("img-1004"), std::string::npos) << message;
  EXPECT_NE(message.find("different feature values"), std::string::npos) << message;
  conflicting = second;
  conflicting.rows[2].split = "validation";
  WriteFeatureCache(dir / "conflict.h5", conflicting);
  message = testing::ErrorMessage([&] {
    MergeFeatureCaches({dir / "b.h5", dir / "conflict.h5"}, dir / "m.h5");
  });
  EXPECT_NE(message.find("split 'test' vs 'validation'"), std::string::npos) << message;
  EXPECT_FALSE(fs::exists(dir / "m.h5"));
  EXPECT_THROW(MergeFeatureCaches({}, dir / "m.h5"), UsageError);
}

// Over many blocks of rows, from inputs whose rows interleave: the merge reads each input a
// block at a time, and gives the bytes one write of the whole set gives.
TEST(FeatureCacheTest, MergeStreamsManyBlocksToTheSameBytesAsOneWrite) {
  TemporaryDirectory dir;
  const FeatureSet all = RandomSet(2600, 24, 15);
  std::vector<fs::path> parts;
  for (int k = 0; k < 3; ++k) {
    FeatureSet part;
    part.identity = all.identity;
    part.class_names = all.class_names;
    for (size_t i = static_cast<size_t>(k); i < all.rows.size(); i += 3) {
      part.rows.push_back(all.rows[i]);
      part.features.push_back(all.features.row(static_cast<int>(i)));
    }
    parts.push_back(dir / ("part" + std::to_string(k) + ".h5"));
    WriteFeatureCache(parts.back(), part);
  }
  parts.push_back(parts.front());  // A whole input again: every row a duplicate.
  FeatureCacheWriteOptions small_chunks;
  small_chunks.chunk_bytes = 4096;  // 42 rows a chunk: blocks and chunks do not line up.
  FeatureCacheMergeOptions options;
  options.write = small_chunks;
  const auto summary = MergeFeatureCaches(parts, dir / "merged.h5", options);
  EXPECT_EQ(summary.rows_written, 2600u);
  EXPECT_EQ(summary.rows_duplicate, 867u);
  WriteFeatureCache(dir / "all.h5", all, small_chunks);
  EXPECT_TRUE(SameFeatureSet(LoadFeatureCache(dir / "merged.h5"), all));
  EXPECT_TRUE(ReadFile(dir / "merged.h5") == ReadFile(dir / "all.h5")) << "other bytes";
}

// The output of a merge: never an input, by any name; a cache of other features or a file that
// is no cache only when asked; a cache of the same features is replaced.
TEST(FeatureCacheTest, MergeRefusesOutputsThatAreInputsOrNotItsFeatures) {
  TemporaryDirectory dir;
  const FeatureSet set = RandomSet(8, 4, 16);
  WriteFeatureCache(dir / "a.h5", SelectSplit(set, "train"));
  WriteFeatureCache(dir / "b.h5", SelectSplit(set, "test"));
  const std::vector<fs::path> inputs = {dir / "a.h5", dir / "b.h5"};
  const std::string a_bytes = ReadFile(dir / "a.h5");
  fs::create_hard_link(dir / "a.h5", dir / "a-link.h5");
  for (const fs::path& output : {dir / "a.h5", dir / "." / "a.h5", dir / "a-link.h5"}) {
    EXPECT_THROW(MergeFeatureCaches(inputs, output), UsageError) << output;
    const std::string message = testing::ErrorMessage([&] { MergeFeatureCaches(inputs, output); });
    EXPECT_NE(message.find("is also an input"), std::string::npos) << message;
  }
  EXPECT_TRUE(ReadFile(dir / "a.h5") == a_bytes) << "an input changed";

  testing::WriteTextFile(dir / "notes.txt", "my notes\n");
  FeatureSet other = SelectSplit(set, "train");
  other.identity.layer = "fc6";
  WriteFeatureCache(dir / "fc6.h5", other);
  const std::string fc6_bytes = ReadFile(dir / "fc6.h5");
  const std::vector<std::pair<fs::path, std::string>> foreign = {
      {dir / "notes.txt", "not a readable feature cache"},
      {dir / "fc6.h5", "a cache of other features (caffenet/fc6"}};
  for (const auto& [output, why] : foreign) {
    const std::string message = testing::ErrorMessage([&] { MergeFeatureCaches(inputs, output); });
    EXPECT_NE(message.find(output.string()), std::string::npos) << message;
    EXPECT_NE(message.find("refusing to replace a file that is " + why), std::string::npos)
        << message;
    EXPECT_NE(message.find("--force"), std::string::npos) << message;
  }
  EXPECT_EQ(ReadFile(dir / "notes.txt"), "my notes\n");
  EXPECT_TRUE(ReadFile(dir / "fc6.h5") == fc6_bytes) << "the other cache changed";

  MergeFeatureCaches(inputs, dir / "fresh.h5");
  const FeatureSet merged = LoadFeatureCache(dir / "fresh.h5");
  EXPECT_EQ(merged.size(), SelectSplit(set, "train").size() + SelectSplit(set, "test").size());
  FeatureCacheMergeOptions force;
  force.replace_other_output = true;
  MergeFeatureCaches(inputs, dir / "notes.txt", force);
  EXPECT_TRUE(SameFeatureSet(LoadFeatureCache(dir / "notes.txt"), merged));
  MergeFeatureCaches(inputs, dir / "fc6.h5", force);
  EXPECT_TRUE(SameFeatureSet(LoadFeatureCache(dir / "fc6.h5"), merged));
  WriteFeatureCache(dir / "same.h5", SelectSplit(set, "train"));  // The same features.
  MergeFeatureCaches(inputs, dir / "same.h5");
  EXPECT_TRUE(SameFeatureSet(LoadFeatureCache(dir / "same.h5"), merged));

  fs::create_symlink(dir / "elsewhere.h5", dir / "link.h5");
  EXPECT_THROW(MergeFeatureCaches(inputs, dir / "link.h5", force), IoError);
  EXPECT_FALSE(fs::exists(dir / "elsewhere.h5"));
}

// --- Groups -----------------------------------------------------------------------------------

bool HasDataset(const fs::path& path, const char* name) {
  const hid_t file = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  if (file < 0) return false;
  const bool exists = H5Lexists(file, name, H5P_DEFAULT) > 0;
  H5Fclose(file);
  return exists;
}

// Rows 0, 3, 6, ... have no group; the others share a photo two by two.
FeatureSet GroupedSet(size_t rows, uint64_t seed) {
  FeatureSet set = RandomSet(rows, 5, seed);
  for (size_t i = 0; i < set.rows.size(); ++i) {
    set.rows[i].group = i % 3 == 0 ? "" : "photo-" + std::to_string(i / 2);
  }
  return set;
}

TEST(FeatureCacheTest, GroupsRoundTripAndCachesWithoutThemReadAsNone) {
  TemporaryDirectory dir;
  const FeatureSet set = GroupedSet(20, 3);
  WriteFeatureCache(dir / "grouped.h5", set);
  EXPECT_TRUE(HasDataset(dir / "grouped.h5", "rows/group"));
  FeatureCacheInfo info;
  const FeatureSet loaded = LoadFeatureCache(dir / "grouped.h5", &info);
  EXPECT_TRUE(SameFeatureSet(loaded, set));
  EXPECT_EQ(loaded.rows[1].group, "photo-0");
  EXPECT_EQ(loaded.rows[3].group, "");
  const GroupCount expected = CountGroups(set.rows);
  EXPECT_EQ(info.rows_with_group, 13u);
  EXPECT_EQ(info.rows_with_group, expected.rows_with_group);
  EXPECT_EQ(info.groups, expected.groups);
  EXPECT_EQ(ReadFeatureCacheInfo(dir / "grouped.h5").groups, expected.groups);
  const std::string text = FormatFeatureCacheInfo(info);
  EXPECT_NE(
      text.find("groups       " + std::to_string(expected.groups) + " groups over 13 of 20 rows"),
      std::string::npos)
      << text;
  EXPECT_EQ(ToJson(info)["rows_with_group"], 13);
  EXPECT_EQ(ToJson(info)["groups"], expected.groups);

  // A set without groups is written as before groups existed, and such a cache (or one whose
  // groups an older woc never wrote) reads as groups "".
  const FeatureSet plain = RandomSet(20, 5, 3);
  WriteFeatureCache(dir / "plain.h5", plain);
  EXPECT_FALSE(HasDataset(dir / "plain.h5", "rows/group"));
  Edit(dir / "grouped.h5", [](hid_t f) { H5Ldelete(f, "rows/group", H5P_DEFAULT); });
  const FeatureSet old = LoadFeatureCache(dir / "grouped.h5", &info);
  EXPECT_TRUE(SameFeatureSet(old, plain));
  for (const FeatureRow& row : old.rows) EXPECT_EQ(row.group, "") << row.id;
  EXPECT_EQ(info.rows_with_group, 0u);
  EXPECT_NE(FormatFeatureCacheInfo(info).find("groups       none"), std::string::npos);
}

TEST(FeatureCacheTest, GroupsThatDifferAreNotTheSameSet) {
  const FeatureSet set = GroupedSet(6, 1);
  FeatureSet regrouped = set;
  regrouped.rows[1].group = "another photo";
  EXPECT_FALSE(SameFeatureSet(set, regrouped));
  EXPECT_TRUE(SameFeatureSet(set, set));
}

TEST(FeatureCacheTest, MergeKeepsGroupsAndRefusesRowsWhoseGroupsDiffer) {
  TemporaryDirectory dir;
  const FeatureSet all = GroupedSet(12, 5);
  FeatureSet even, odd;
  for (FeatureSet* part : {&even, &odd}) {
    part->identity = all.identity;
    part->class_names = all.class_names;
  }
  for (size_t i = 0; i < all.rows.size(); ++i) {
    FeatureSet& part = i % 2 == 0 ? even : odd;
    part.rows.push_back(all.rows[i]);
    part.features.push_back(all.features.row(static_cast<int>(i)));
  }
  WriteFeatureCache(dir / "even.h5", even);
  WriteFeatureCache(dir / "odd.h5", odd);
  MergeFeatureCaches({dir / "even.h5", dir / "odd.h5"}, dir / "merged.h5");
  EXPECT_TRUE(SameFeatureSet(LoadFeatureCache(dir / "merged.h5"), all));

  FeatureSet conflicting = even;
  conflicting.rows[1].group = "photo-x";  // Row 2 of `all`, which `even` holds with photo-1.
  WriteFeatureCache(dir / "conflict.h5", conflicting);
  const std::string message = testing::ErrorMessage([&] {
    MergeFeatureCaches({dir / "even.h5", dir / "conflict.h5"}, dir / "m.h5");
  });
  EXPECT_NE(message.find("row 'img-1002'"), std::string::npos) << message;
  EXPECT_NE(message.find("group 'photo-1' vs 'photo-x'"), std::string::npos) << message;
}

// A groups file for MakeDataset's images: crops i and i + 1 of a class share a photo; image
// img5 of each class is left out, and one row names an image that does not exist.
std::map<std::string, std::string> WriteGroupsFile(const fs::path& csv,
                                                   const fs::path& dataset,
                                                   int per_class,
                                                   const std::string& prefix) {
  std::map<std::string, std::string> groups;
  std::string text = "path,photo,note\n";
  for (const char* name : {"forklift", "human", "pallet"}) {
    for (int i = 0; i < per_class; ++i) {
      if (i == 5) continue;
      const std::string id = std::string(i % 3 == 0 ? "test" : "train") + "/" + name + "/img" +
                             std::to_string(i) + ".png";
      const std::string photo = prefix + name + "-" + std::to_string(i / 2);
      const fs::path relative = (dataset / id).lexically_relative(csv.parent_path());
      text += FormatCsvRecord({relative.generic_string(), photo, "a, note"});
      groups[id] = photo;
    }
  }
  text += FormatCsvRecord({"elsewhere/none.png", "x", ""});
  testing::WriteTextFile(csv, text);
  return groups;
}

std::map<std::string, std::string> GroupsById(const FeatureSet& set) {
  std::map<std::string, std::string> groups;
  for (const FeatureRow& row : set.rows) {
    if (!row.group.empty()) groups[row.id] = row.group;
  }
  return groups;
}

TEST(FeatureExtractionTest, GroupsComeFromTheGroupsFileAndChangeWithoutRecomputing) {
  TemporaryDirectory dir;
  MakeDataset(dir / "data", 7);
  const auto groups = WriteGroupsFile(dir / "groups.csv", dir / "data", 7, "");
  FeatureExtractionOptions options = Options(dir / "data", dir / "cache.h5");
  options.dataset_options.groups_file = dir / "groups.csv";
  FeatureExtractionSummary summary = ExtractFeatures(options, FakeFactory());
  EXPECT_EQ(GroupsById(LoadFeatureCache(dir / "cache.h5")), groups);
  EXPECT_EQ(summary.rows_with_group, 18u);
  EXPECT_EQ(summary.groups, 12u);
  EXPECT_EQ(summary.groups_file.images_listed, 18u);
  EXPECT_EQ(summary.groups_file.images_unlisted, 3u);
  EXPECT_EQ(summary.groups_file.paths_not_in_dataset, 1u);
  const std::string report = summary.BriefReport();
  EXPECT_NE(report.find("groups   18 of 21 rows in 12 groups\n"), std::string::npos) << report;
  EXPECT_NE(report.find("column \"photo\", 19 rows\n"), std::string::npos) << report;
  EXPECT_NE(report.find("18 images listed, 3 not listed (no group); 1 paths not in the dataset\n"),
            std::string::npos)
      << report;
  EXPECT_EQ(summary.ToJson()["groups_file"]["images_unlisted"], 3);

  // The same groups again: nothing to do.
  summary = ExtractFeatures(options, FakeFactory());
  EXPECT_FALSE(summary.cache_written);
  EXPECT_EQ(summary.rows_regrouped, 0u);

  // New groups: the cache is rewritten with them, and no features are computed.
  const auto renamed = WriteGroupsFile(dir / "groups.csv", dir / "data", 7, "new-");
  summary = ExtractFeatures(options, FakeFactory());
  EXPECT_EQ(summary.rows_computed, 0u);
  EXPECT_EQ(summary.rows_reused, 21u);
  EXPECT_EQ(summary.rows_regrouped, 18u);
  EXPECT_TRUE(summary.cache_written);
  EXPECT_EQ(GroupsById(LoadFeatureCache(dir / "cache.h5")), renamed);

  // Without a groups file the rows lose their groups, and the summary says so.
  summary = ExtractFeatures(Options(dir / "data", dir / "cache.h5"), FakeFactory());
  EXPECT_EQ(summary.rows_regrouped, 18u);
  EXPECT_NE(summary.BriefReport().find("groups   none; 18 kept rows changed group"),
            std::string::npos)
      << summary.BriefReport();
  EXPECT_TRUE(GroupsById(LoadFeatureCache(dir / "cache.h5")).empty());
}

// --- Extraction -------------------------------------------------------------------------------

TEST(FeatureExtractionTest, ComputesWhatTheExtractorGivesForEveryImage) {
  TemporaryDirectory dir;
  MakeDataset(dir / "data", 7);
  const FeatureExtractionSummary summary =
      ExtractFeatures(Options(dir / "data", dir / "cache.h5"), FakeFactory());
  EXPECT_EQ(summary.dataset_images, 21u);
  EXPECT_EQ(summary.rows_computed, 21u);
  EXPECT_EQ(summary.rows_written, 21u);
  EXPECT_TRUE(summary.cache_written);
  EXPECT_TRUE(summary.failures.empty());
  EXPECT_FALSE(fs::exists(dir / "cache.h5.journal"));
  const FeatureSet set = LoadFeatureCache(dir / "cache.h5");
  const ImageDataset dataset = ReadImageDataset(dir / "data");
  EXPECT_EQ(set.class_names, dataset.class_names);
  ASSERT_EQ(set.size(), dataset.images.size());
  for (size_t i = 0; i < set.size(); ++i) {
    const DatasetImage& image = dataset.images[i];
    EXPECT_EQ(set.rows[i].id, image.id);
    EXPECT_EQ(set.rows[i].path, image.relative_path);
    EXPECT_EQ(set.rows[i].split, image.split);
    EXPECT_EQ(set.rows[i].label, image.label);
    EXPECT_EQ(set.rows[i].sha256, Sha256OfFile(image.path));
    // The expected values, computed here from the decoded image.
    const std::vector<float> expected = testing::FakeFeatures(cv::imread(image.path.string()));
    for (int j = 0; j < FakeFeatureExtractor::kDimension; ++j) {
      EXPECT_FLOAT_EQ(set.features.at<float>(static_cast<int>(i), j), expected[j]) << image.id;
    }
  }
}

TEST(FeatureExtractionTest, RerunComputesNothingAndKeepsTheBytes) {
  TemporaryDirectory dir;
  MakeDataset(dir / "data", 5);
  ExtractFeatures(Options(dir / "data", dir / "cache.h5"), FakeFactory());
  const std::string before = ReadFile(dir / "cache.h5");
  const auto modified = fs::last_write_time(dir / "cache.h5");
  const FeatureExtractionSummary again =
      ExtractFeatures(Options(dir / "data", dir / "cache.h5", 2), FakeFactory());
  EXPECT_EQ(again.rows_computed, 0u);
  EXPECT_EQ(again.rows_reused, 15u);
  EXPECT_EQ(again.rows_dropped, 0u);
  EXPECT_FALSE(again.cache_written);
  EXPECT_EQ(ReadFile(dir / "cache.h5"), before);
  EXPECT_EQ(fs::last_write_time(dir / "cache.h5"), modified);
}

TEST(FeatureExtractionTest, UpdatesOnlyNewChangedAndGoneImages) {
  TemporaryDirectory dir;
  MakeDataset(dir / "data", 6);
  ExtractFeatures(Options(dir / "data", dir / "cache.h5"), FakeFactory());
  fs::remove(dir / "data/train/human/img1.png");
  testing::WriteRandomPng(dir / "data/train/pallet/img2.png", 999, 29, 21);  // Changed.
  testing::WriteRandomPng(dir / "data/test/forklift/new.png", 1001);
  testing::WriteRandomPng(dir / "data/train/human/new.png", 1002);
  const FeatureExtractionSummary summary =
      ExtractFeatures(Options(dir / "data", dir / "cache.h5"), FakeFactory());
  EXPECT_EQ(summary.rows_computed, 3u);
  EXPECT_EQ(summary.rows_changed, 1u);
  EXPECT_EQ(summary.rows_reused, 16u);
  EXPECT_EQ(summary.rows_dropped, 1u);
  EXPECT_EQ(summary.rows_written, 19u);
  // The same as computing the current dataset from scratch.
  ExtractFeatures(Options(dir / "data", dir / "clean.h5"), FakeFactory());
  EXPECT_TRUE(
      SameFeatureSet(LoadFeatureCache(dir / "cache.h5"), LoadFeatureCache(dir / "clean.h5")));
}

TEST(FeatureExtractionTest, WorkerCountDoesNotChangeTheResult) {
  TemporaryDirectory dir;
  MakeDataset(dir / "data", 9);
  FeatureExtractionOptions one = Options(dir / "data", dir / "one.h5", 1);
  one.batch_size = 5;
  FeatureExtractionOptions three = Options(dir / "data", dir / "three.h5", 3);
  three.batch_size = 2;
  const auto summary = ExtractFeatures(three, FakeFactory("stats", 2));
  EXPECT_EQ(summary.workers, 3);
  ExtractFeatures(one, FakeFactory());
  EXPECT_EQ(ReadFile(dir / "one.h5"), ReadFile(dir / "three.h5"));
}

TEST(FeatureExtractionTest, NeverMixesOtherFeatures) {
  TemporaryDirectory dir;
  MakeDataset(dir / "data", 3);
  ExtractFeatures(Options(dir / "data", dir / "cache.h5"), FakeFactory("stats"));
  const std::string before = ReadFile(dir / "cache.h5");
  FeatureExtractionOptions options = Options(dir / "data", dir / "cache.h5");
  try {
    ExtractFeatures(options, FakeFactory("other"));
    ADD_FAILURE() << "mixed features were accepted";
  } catch (const InputError& error) {
    const std::string message = error.what();
    EXPECT_EQ(error.context().file, (dir / "cache.h5").string());
    EXPECT_NE(message.find("fake/stats"), std::string::npos) << message;
    EXPECT_NE(message.find("fake/other"), std::string::npos) << message;
  }
  EXPECT_EQ(ReadFile(dir / "cache.h5"), before);
  options.replace_mismatched = true;
  const auto summary = ExtractFeatures(options, FakeFactory("other"));
  EXPECT_TRUE(summary.replaced_mismatched);
  EXPECT_EQ(summary.rows_computed, 9u);
  EXPECT_EQ(LoadFeatureCache(dir / "cache.h5").identity.layer, "other");

  testing::WriteTextFile(dir / "notes.h5", "my notes");
  options = Options(dir / "data", dir / "notes.h5");
  const std::string message =
      testing::ErrorMessage([&] { ExtractFeatures(options, FakeFactory()); });
  EXPECT_NE(message.find("not a readable feature cache"), std::string::npos) << message;
  EXPECT_EQ(ReadFile(dir / "notes.h5"), "my notes");
}

TEST(FeatureExtractionTest, RecordsFailedImagesAndKeepsTheRest) {
  TemporaryDirectory dir;
  MakeDataset(dir / "data", 4);
  testing::WriteTextFile(dir / "data/train/pallet/broken.png", "<html>not found</html>");
  testing::WriteRandomPng(dir / "data/train/pallet/throws.png", 5, testing::kThrowingWidth, 20);
  testing::WriteRandomPng(dir / "data/test/human/nan.png", 6, testing::kNonFiniteWidth, 20);
  const FeatureExtractionSummary summary =
      ExtractFeatures(Options(dir / "data", dir / "cache.h5"), FakeFactory());
  EXPECT_EQ(summary.rows_written, 12u);
  ASSERT_EQ(summary.failures.size(), 3u);
  EXPECT_EQ(summary.failures_by_reason.at("undecodable"), 1u);
  EXPECT_EQ(summary.failures_by_reason.at("extractor"), 1u);
  EXPECT_EQ(summary.failures_by_reason.at("non_finite"), 1u);
  std::map<std::string, std::string> reasons;
  for (const FailedImage& failure : summary.failures) reasons[failure.path] = failure.message;
  EXPECT_NE(reasons["train/pallet/throws.png"].find("refuses"), std::string::npos);
  EXPECT_EQ(summary.ToJson()["failures"].size(), 3u);
  EXPECT_NE(summary.BriefReport().find("3 images"), std::string::npos) << summary.BriefReport();
  const FeatureSet set = LoadFeatureCache(dir / "cache.h5");
  for (const FeatureRow& row : set.rows) EXPECT_EQ(reasons.count(row.path), 0u) << row.path;
}

TEST(FeatureExtractionTest, DecompressionBombsAreFailedRowsNotDecoded) {
  TemporaryDirectory dir;
  MakeDataset(dir / "data", 3);
  testing::WriteTextFile(dir / "data/train/human/bomb.png", testing::PngBomb(30000, 30000));
  testing::WriteTextFile(dir / "data/train/pallet/bomb.jpg", testing::JpegBomb(30000, 30000));
  FeatureExtractionOptions options = Options(dir / "data", dir / "cache.h5");
  const FeatureExtractionSummary summary = ExtractFeatures(options, FakeFactory());
  EXPECT_EQ(summary.rows_written, 9u);
  ASSERT_EQ(summary.failures.size(), 2u);
  EXPECT_EQ(summary.failures_by_reason.at("too_large_pixels"), 2u);
  for (const FailedImage& failure : summary.failures) {
    EXPECT_EQ(failure.message,
              "image is 30000x30000 (900 Mpx), above the limit of 64 Mpx (--max-pixels)");
  }
  const FeatureSet cache = LoadFeatureCache(dir / "cache.h5");
  for (const FeatureRow& row : cache.rows) EXPECT_EQ(row.id.find("bomb"), std::string::npos);
  EXPECT_NE(summary.BriefReport().find("2 too_large_pixels"), std::string::npos)
      << summary.BriefReport();

  // The limit is an option: below the dataset's largest image, those are refused too.
  options.output = dir / "strict.h5";
  options.max_pixels = 20 * 18;
  const FeatureExtractionSummary strict = ExtractFeatures(options, FakeFactory());
  EXPECT_GT(strict.failures_by_reason.at("too_large_pixels"), 2u);
  EXPECT_LT(strict.rows_written, 9u);
}

TEST(FeatureExtractionTest, ReadsTheIndexAndChecksItsDigests) {
  TemporaryDirectory dir;
  std::string index;
  for (int i = 0; i < 6; ++i) {
    const std::string path = "images/" + std::to_string(i) + ".png";
    testing::WriteRandomPng(dir / "data" / path, 50 + i, 21 + i, 19);
    const std::string digest = i == 5 ? Sha256Hex("stale") : Sha256OfFile(dir / "data" / path);
    index += "{\"id\":\"im" + std::to_string(i) + "\",\"class\":\"" + (i % 2 ? "human" : "pallet") +
             "\",\"split\":\"train\",\"path\":\"" + path + "\",\"sha256\":\"" + digest + "\"}\n";
  }
  index +=
      "{\"id\":\"gone\",\"class\":\"human\",\"split\":\"test\",\"path\":\"images/gone.png\","
      "\"sha256\":\"" +
      Sha256Hex("gone") + "\"}\n";
  testing::WriteTextFile(dir / "data/index.jsonl", index);
  const auto summary = ExtractFeatures(Options(dir / "data", dir / "cache.h5"), FakeFactory());
  EXPECT_EQ(summary.rows_written, 5u);
  EXPECT_EQ(summary.failures_by_reason.at("sha256_mismatch"), 1u);
  EXPECT_EQ(summary.failures_by_reason.at("unreadable"), 1u);
  const FeatureSet set = LoadFeatureCache(dir / "cache.h5");
  EXPECT_EQ(set.class_names, (std::vector<std::string>{"human", "pallet"}));
  EXPECT_EQ(set.rows.front().id, "im0");
  EXPECT_EQ(set.rows.front().path, "images/0.png");
}

TEST(FeatureExtractionTest, ShardsMergeToOneRun) {
  TemporaryDirectory dir;
  MakeDataset(dir / "data", 10);
  ExtractFeatures(Options(dir / "data", dir / "all.h5"), FakeFactory());
  std::set<std::string> seen;
  size_t total = 0;
  for (int k = 0; k < 2; ++k) {
    FeatureExtractionOptions options =
        Options(dir / "data", dir / ("shard" + std::to_string(k) + ".h5"));
    options.shard = std::to_string(k) + "/2";
    const auto summary = ExtractFeatures(options, FakeFactory());
    EXPECT_EQ(summary.dataset_images, 30u);
    EXPECT_GT(summary.shard_images, 5u);  // Both halves hold a fair part of 30.
    EXPECT_LT(summary.shard_images, 25u);
    total += summary.shard_images;
    const FeatureCacheInfo info = ReadFeatureCacheInfo(options.output);
    EXPECT_EQ(info.shard, options.shard);
    EXPECT_EQ(info.class_names.size(), 3u);  // The full class list, not the shard's.
    for (const FeatureRow& row : LoadFeatureCache(options.output).rows) {
      EXPECT_TRUE(seen.insert(row.id).second) << row.id << " in two shards";
    }
  }
  EXPECT_EQ(total, 30u);
  MergeFeatureCaches({dir / "shard1.h5", dir / "shard0.h5"}, dir / "merged.h5");
  EXPECT_TRUE(
      SameFeatureSet(LoadFeatureCache(dir / "merged.h5"), LoadFeatureCache(dir / "all.h5")));
  EXPECT_EQ(ReadFile(dir / "merged.h5"), ReadFile(dir / "all.h5"));

  EXPECT_EQ(ParseShard("3/4"), (Shard{3, 4}));
  EXPECT_EQ(ToString(ParseShard("")), "");
  for (const char* bad : {"4/4", "1", "a/2", "-1/2", "1/0", "1/2/3", " 1/2"}) {
    EXPECT_THROW(ParseShard(bad), UsageError) << bad;
  }
}

TEST(FeatureExtractionTest, CancelledRunResumesFromTheJournal) {
  TemporaryDirectory dir;
  MakeDataset(dir / "data", 4);
  ExtractFeatures(Options(dir / "data", dir / "cache.h5"), FakeFactory());
  const FeatureSet before = LoadFeatureCache(dir / "cache.h5");
  MakeDataset(dir / "data", 12, 8);  // Rewrites the first 4 per class with new content too.
  CancellationToken token;
  CancelAfter progress(token, 3);
  EXPECT_THROW(
      ExtractFeatures(Options(dir / "data", dir / "cache.h5"), FakeFactory(), &progress, &token),
      CancelledError);
  EXPECT_TRUE(SameFeatureSet(LoadFeatureCache(dir / "cache.h5"), before));
  ASSERT_TRUE(fs::exists(dir / "cache.h5.journal"));

  const auto resumed = ExtractFeatures(Options(dir / "data", dir / "cache.h5"), FakeFactory());
  EXPECT_GE(progress.batches(), 3u);
  EXPECT_EQ(resumed.rows_resumed, 4 * progress.batches());  // Batches of four.
  EXPECT_EQ(resumed.rows_computed, 36u - 4 * progress.batches());
  EXPECT_EQ(resumed.rows_dropped, 0u);
  EXPECT_FALSE(fs::exists(dir / "cache.h5.journal"));
  ExtractFeatures(Options(dir / "data", dir / "clean.h5"), FakeFactory());
  EXPECT_TRUE(
      SameFeatureSet(LoadFeatureCache(dir / "cache.h5"), LoadFeatureCache(dir / "clean.h5")));
}

TEST(FeatureExtractionTest, TornOrForeignJournalsAreHandled) {
  TemporaryDirectory dir;
  MakeDataset(dir / "data", 8);
  CancellationToken token;
  CancelAfter progress(token, 4);
  EXPECT_THROW(
      ExtractFeatures(Options(dir / "data", dir / "cache.h5"), FakeFactory(), &progress, &token),
      CancelledError);
  EXPECT_FALSE(fs::exists(dir / "cache.h5"));
  // Cut the last record in half, as a kill in the middle of a write would.
  const std::string journal = ReadFile(dir / "cache.h5.journal");
  const size_t size = fs::file_size(dir / "cache.h5.journal");
  fs::resize_file(dir / "cache.h5.journal", size - 100);
  auto summary = ExtractFeatures(Options(dir / "data", dir / "cache.h5"), FakeFactory());
  EXPECT_EQ(summary.rows_resumed, 4 * (progress.batches() - 1));  // All but the torn batch.
  EXPECT_EQ(summary.rows_computed, 24u - summary.rows_resumed);

  // A journal of other features is discarded, never replayed.
  CancellationToken other_token;
  CancelAfter other_progress(other_token, 2);
  FeatureExtractionOptions other = Options(dir / "data", dir / "other.h5");
  EXPECT_THROW(ExtractFeatures(other, FakeFactory("other"), &other_progress, &other_token),
               CancelledError);
  summary = ExtractFeatures(other, FakeFactory("stats"));
  EXPECT_TRUE(summary.journal_discarded);
  EXPECT_EQ(summary.rows_resumed, 0u);
  EXPECT_EQ(summary.rows_computed, 24u);

  // Garbage where the journal should be is discarded too.
  testing::WriteTextFile(dir / "third.h5.journal", journal.substr(0, 5) + "garbage");
  summary = ExtractFeatures(Options(dir / "data", dir / "third.h5"), FakeFactory());
  EXPECT_TRUE(summary.journal_discarded);
  EXPECT_TRUE(
      SameFeatureSet(LoadFeatureCache(dir / "third.h5"), LoadFeatureCache(dir / "cache.h5")));
}

TEST(FeatureExtractionTest, RefusesAJournalLockedByAnotherRun) {
  TemporaryDirectory dir;
  MakeDataset(dir / "data", 2);
  const int fd = ::open((dir / "cache.h5.journal").c_str(), O_RDWR | O_CREAT, 0644);
  ASSERT_GE(fd, 0);
  ASSERT_EQ(::flock(fd, LOCK_EX), 0);
  // flock locks belong to the open file description: a child process holds this one.
  const pid_t child = ::fork();
  if (child == 0) {
    ::sleep(30);
    ::_exit(0);
  }
  ::close(fd);
  const std::string message = testing::ErrorMessage(
      [&] { ExtractFeatures(Options(dir / "data", dir / "cache.h5"), FakeFactory()); });
  ::kill(child, SIGKILL);
  ::waitpid(child, nullptr, 0);
  EXPECT_NE(message.find("another run"), std::string::npos) << message;
  EXPECT_NE(message.find("cache.h5.journal"), std::string::npos) << message;
  EXPECT_NO_THROW(ExtractFeatures(Options(dir / "data", dir / "cache.h5"), FakeFactory()));
}

TEST(FeatureExtractionTest, RefusesBadOptions) {
  // The message of the UsageError that `change` makes Check() throw; "(accepted)" when none.
  FeatureExtractionOptions valid;
  valid.dataset = "data";
  valid.output = "cache.h5";
  const auto refusal = [&](auto change) { return testing::CheckRefusal(valid, change); };
  const auto expect_refusal = [&](auto change, const std::string& expected) {
    const std::string message = refusal(change);
    EXPECT_NE(message.find(expected), std::string::npos) << message;
  };
  EXPECT_EQ(refusal([](FeatureExtractionOptions&) {}), "(accepted)");
  EXPECT_EQ(refusal([](FeatureExtractionOptions& o) { o.shard = "1/2"; }), "(accepted)");
  expect_refusal([](FeatureExtractionOptions& o) { o.dataset.clear(); },
                 "expected a dataset folder, found none");
  expect_refusal([](FeatureExtractionOptions& o) { o.output.clear(); },
                 "expected an output cache file, found none");
  expect_refusal([](FeatureExtractionOptions& o) { o.output = "caches/"; },
                 "expected an output file name, found 'caches/'");
  for (const std::string shard : {"2/2", "1", "a/2", "0/0", "-1/2"}) {
    expect_refusal([&](FeatureExtractionOptions& o) { o.shard = shard; },
                   "expected a shard K/N with 0 <= K < N, e.g. 0/4, found '" + shard + "'");
  }
  expect_refusal([](FeatureExtractionOptions& o) { o.workers = -1; },
                 "expected 0 or more workers, found -1");
  expect_refusal([](FeatureExtractionOptions& o) { o.batch_size = 0; },
                 "expected a batch size of at least 1, found 0");
  expect_refusal([](FeatureExtractionOptions& o) { o.max_pixels = 0; },
                 "expected a pixel limit (--max-pixels) of at least 1, found 0");
  // The nested dataset and cache-writing options are checked too.
  expect_refusal(
      [](FeatureExtractionOptions& o) {
        o.dataset_options.class_names = {"a", "a"};
      },
      "expected each class name once, found 'a' twice");
  expect_refusal([](FeatureExtractionOptions& o) { o.dataset_options.extensions = {"PNG"}; },
                 "expected an extension in lower case with its dot, e.g. '.png', found 'PNG'");
  expect_refusal([](FeatureExtractionOptions& o) { o.write_options.deflate_level = 10; },
                 "expected a deflate level in 0..9, found 10");
  expect_refusal([](FeatureExtractionOptions& o) { o.write_options.chunk_bytes = 1000; },
                 "expected a chunk size of at least 1024 bytes, found 1000");
}

// --- A real kill ------------------------------------------------------------------------------

struct Child {
  pid_t pid = -1;
  int out = -1;  // Read end of the child's stdout.
};

Child StartHelper(const std::vector<std::string>& args) {
  int pipe_fds[2];
  if (::pipe(pipe_fds) != 0) throw std::runtime_error("pipe failed");
  Child child;
  child.pid = ::fork();
  if (child.pid == 0) {
    ::dup2(pipe_fds[1], STDOUT_FILENO);
    const int null_fd = ::open("/dev/null", O_WRONLY);
    ::dup2(null_fd, STDERR_FILENO);
    ::close(pipe_fds[0]);
    ::close(pipe_fds[1]);
    std::vector<char*> argv;
    for (const std::string& arg : args) argv.push_back(const_cast<char*>(arg.c_str()));
    argv.push_back(nullptr);
    ::execv(argv[0], argv.data());
    ::_exit(127);
  }
  ::close(pipe_fds[1]);
  child.out = pipe_fds[0];
  return child;
}

// Reads the child's stdout until `lines` "committed" lines were seen or it closed.
size_t WaitForCommits(const Child& child, size_t lines) {
  size_t seen = 0;
  std::string buffer;
  char chunk[256];
  while (seen < lines) {
    const ssize_t n = ::read(child.out, chunk, sizeof(chunk));
    if (n <= 0) break;
    buffer.append(chunk, static_cast<size_t>(n));
    size_t newline;
    while ((newline = buffer.find('\n')) != std::string::npos) {
      if (buffer.compare(0, 10, "committed ") == 0) ++seen;
      buffer.erase(0, newline + 1);
    }
  }
  return seen;
}

int KillAndReap(Child& child) {
  ::kill(child.pid, SIGKILL);
  int status = 0;
  ::waitpid(child.pid, &status, 0);
  ::close(child.out);
  return WIFSIGNALED(status) ? WTERMSIG(status) : -1;
}

std::vector<std::string> HelperArgs(const fs::path& data, const fs::path& out, int delay_ms) {
  return {WOC_FEATURE_CACHE_HELPER,
          data.string(),
          out.string(),
          "--delay-ms",
          std::to_string(delay_ms),
          "--batch",
          "3"};
}

TEST(FeatureExtractionKillTest, SigkillMidRunKeepsTheOldCacheAndTheRerunResumes) {
  TemporaryDirectory dir;
  MakeDataset(dir / "data", 3);
  const fs::path cache = dir / "cache.h5";
  auto first = testing::RunProcess(HelperArgs(dir / "data", cache, 0));
  ASSERT_EQ(first.exit_code, 0) << first.err;
  const std::string old_bytes = ReadFile(cache);
  MakeDataset(dir / "data", 15, 9);  // 45 images, all new content.

  // 150 ms per batch: the eleven batches left take far longer than the kill needs to land.
  Child child = StartHelper(HelperArgs(dir / "data", cache, 150));
  ASSERT_EQ(WaitForCommits(child, 4), 4u);  // Four batches are safe; the fifth is in flight.
  ASSERT_EQ(KillAndReap(child), SIGKILL);
  EXPECT_EQ(ReadFile(cache), old_bytes);
  EXPECT_NO_THROW(LoadFeatureCache(cache));
  ASSERT_TRUE(fs::exists(dir / "cache.h5.journal"));

  const auto rerun = testing::RunProcess(HelperArgs(dir / "data", cache, 0));
  ASSERT_EQ(rerun.exit_code, 0) << rerun.err;
  // The summary is the last line.
  const std::string out = rerun.out.substr(0, rerun.out.size() - 1);
  const auto summary = nlohmann::json::parse(out.substr(out.rfind('\n') + 1));
  EXPECT_GE(summary["rows_resumed"].get<size_t>(), 12u);
  EXPECT_EQ(summary["rows_resumed"].get<size_t>() + summary["rows_computed"].get<size_t>(), 45u);
  ExtractFeatures(Options(dir / "data", dir / "clean.h5"), FakeFactory());
  EXPECT_EQ(ReadFile(cache), ReadFile(dir / "clean.h5"));
  EXPECT_FALSE(fs::exists(dir / "cache.h5.journal"));
}

// Kills at many moments, including while the cache is being written: the cache on disk is always
// either the old one or the finished new one, and a rerun always ends equal to a clean run.
TEST(FeatureExtractionKillTest, SigkillAtAnyMomentLeavesAValidCache) {
  TemporaryDirectory dir;
  MakeDataset(dir / "data", 2);
  const fs::path cache = dir / "cache.h5";
  ASSERT_EQ(testing::RunProcess(HelperArgs(dir / "data", cache, 0)).exit_code, 0);
  const FeatureSet old_set = LoadFeatureCache(cache);
  MakeDataset(dir / "data", 8, 11);
  ExtractFeatures(Options(dir / "data", dir / "clean.h5"), FakeFactory());
  const FeatureSet clean = LoadFeatureCache(dir / "clean.h5");
  std::mt19937 random(7);
  for (int attempt = 0; attempt < 8; ++attempt) {
    Child child = StartHelper(HelperArgs(dir / "data", cache, 5));
    std::this_thread::sleep_for(std::chrono::microseconds(random() % 120000));
    KillAndReap(child);
    const FeatureSet now = LoadFeatureCache(cache);
    EXPECT_TRUE(SameFeatureSet(now, old_set) || SameFeatureSet(now, clean)) << attempt;
  }
  ASSERT_EQ(testing::RunProcess(HelperArgs(dir / "data", cache, 0)).exit_code, 0);
  EXPECT_TRUE(SameFeatureSet(LoadFeatureCache(cache), clean));
  for (const auto& entry : fs::directory_iterator(dir.path())) {
    const std::string name = entry.path().filename().string();
    EXPECT_EQ(name.find(".tmp-"), std::string::npos) << name << " left behind";
  }
}

// --- Checksums over the values --------------------------------------------------------------

// Where the first stored chunk of /features lies in the file, and its size (with the checksum).
std::pair<haddr_t, hsize_t> FirstFeatureChunk(const fs::path& path) {
  const hid_t file = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  const hid_t dataset = H5Dopen2(file, "features", H5P_DEFAULT);
  const hid_t space = H5Dget_space(dataset);
  haddr_t address = 0;
  hsize_t size = 0;
  EXPECT_GE(H5Dget_chunk_info(dataset, space, 0, nullptr, nullptr, &address, &size), 0);
  H5Sclose(space);
  H5Dclose(dataset);
  H5Fclose(file);
  return {address, size};
}

void FlipBit(const fs::path& path, size_t offset, int bit) {
  std::string bytes = ReadFile(path);
  ASSERT_LT(offset, bytes.size());
  bytes[offset] = static_cast<char>(bytes[offset] ^ (1 << bit));
  std::ofstream(path, std::ios::binary | std::ios::trunc) << bytes;
}

void ExpectChecksumFailure(const fs::path& path) {
  const std::string message = testing::ErrorMessage([&] { LoadFeatureCache(path); });
  EXPECT_NE(message.find(path.string()), std::string::npos) << message;
  EXPECT_NE(message.find("/features"), std::string::npos) << message;
  EXPECT_NE(message.find("feature values fail their checksum: the cache is corrupt; delete it "
                         "and rerun woc features"),
            std::string::npos)
      << message;
}

TEST(FeatureCacheTest, AFlippedBitInACompressedChunkFailsTheChecksum) {
  TemporaryDirectory dir;
  const fs::path path = dir / "cache.h5";
  WriteFeatureCache(path, RandomSet(40, 16, 9));
  const FeatureCacheInfo info = ReadFeatureCacheInfo(path);
  EXPECT_TRUE(info.checksummed);
  EXPECT_EQ(ToJson(info)["checksum"], "fletcher32");
  EXPECT_NE(FormatFeatureCacheInfo(info).find("fletcher32"), std::string::npos);
  const auto [address, size] = FirstFeatureChunk(path);
  ASSERT_GT(size, 8u);
  FlipBit(path, static_cast<size_t>(address + size / 2), 3);
  ExpectChecksumFailure(path);
  EXPECT_EQ(ReadFeatureCacheInfo(path).rows, 40u);  // Only the values are damaged.
}

TEST(FeatureCacheTest, AFlippedBitInAStoredFloatFailsTheChecksum) {
  TemporaryDirectory dir;
  FeatureSet set = RandomSet(30, 8, 10);
  const float marker = 12345.678f;  // Bytes that occur once in the file.
  set.features.at<float>(17, 5) = marker;
  FeatureCacheWriteOptions plain;
  plain.deflate_level = 0;  // The float's bytes are then stored as they are.
  const fs::path path = dir / "cache.h5";
  WriteFeatureCache(path, set, plain);
  const std::string bytes = ReadFile(path);
  const std::string pattern(reinterpret_cast<const char*>(&marker), sizeof(marker));
  const size_t at = bytes.find(pattern);
  ASSERT_NE(at, std::string::npos);
  ASSERT_EQ(bytes.find(pattern, at + 1), std::string::npos);
  FlipBit(path, at, 0);  // The lowest mantissa bit: a plausible, silently wrong value.
  ExpectChecksumFailure(path);
}

// Replaces /features by an unfiltered copy of its values, as woc wrote caches before checksums.
void RemoveChecksum(const fs::path& path) {
  const FeatureSet set = LoadFeatureCache(path);
  Edit(path, [&](hid_t file) {
    H5Ldelete(file, "features", H5P_DEFAULT);
    const hsize_t dims[2] = {static_cast<hsize_t>(set.features.rows),
                             static_cast<hsize_t>(set.features.cols)};
    const hid_t space = H5Screate_simple(2, dims, nullptr);
    const hid_t dataset =
        H5Dcreate2(file, "features", H5T_IEEE_F32LE, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    H5Dwrite(dataset, H5T_NATIVE_FLOAT, H5S_ALL, H5S_ALL, H5P_DEFAULT, set.features.ptr<float>());
    H5Dclose(dataset);
    H5Sclose(space);
  });
}

TEST(FeatureExtractionTest, CachesWithoutChecksumStillReadAndGainOneOnTheNextRun) {
  TemporaryDirectory dir;
  MakeDataset(dir / "data", 4);
  const fs::path cache = dir / "cache.h5";
  ExtractFeatures(Options(dir / "data", cache), FakeFactory());
  const FeatureSet before = LoadFeatureCache(cache);
  RemoveChecksum(cache);
  ASSERT_FALSE(ReadFeatureCacheInfo(cache).checksummed);
  EXPECT_TRUE(SameFeatureSet(LoadFeatureCache(cache), before));

  const FeatureExtractionSummary summary =
      ExtractFeatures(Options(dir / "data", cache), FakeFactory());
  EXPECT_EQ(summary.rows_computed, 0u);
  EXPECT_EQ(summary.rows_reused, before.size());
  EXPECT_TRUE(summary.cache_written);
  EXPECT_TRUE(ReadFeatureCacheInfo(cache).checksummed);
  EXPECT_TRUE(SameFeatureSet(LoadFeatureCache(cache), before));
}

// --- Checksums over the rows -----------------------------------------------------------------

// Where the values of a contiguous dataset (e.g. /rows/label) lie in the file.
haddr_t DatasetOffset(const fs::path& path, const char* name) {
  const hid_t file = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  const hid_t dataset = H5Dopen2(file, name, H5P_DEFAULT);
  const haddr_t offset = H5Dget_offset(dataset);
  H5Dclose(dataset);
  H5Fclose(file);
  return offset;
}

// The refusal of every reader of a cache whose `dataset` was altered: the loader that training
// and evaluation use, the one `features info` uses, and a merge.
void ExpectRowChecksumFailure(const fs::path& path, const std::string& dataset) {
  TemporaryDirectory out;
  WriteFeatureCache(out / "other.h5", RandomSet(2, 4, 77));
  const std::vector<std::function<void()>> readers = {
      [&] { LoadFeatureCache(path); },
      [&] { ReadFeatureCacheInfo(path); },
      [&] {
        MergeFeatureCaches({out / "other.h5", path}, out / "merged.h5");
      },
  };
  for (const auto& read : readers) {
    const std::string message = testing::ErrorMessage(read);
    EXPECT_NE(message.find(path.string()), std::string::npos) << message;
    EXPECT_NE(message.find(dataset + " fails its checksum: the cache is corrupt"),
              std::string::npos)
        << message;
  }
  EXPECT_FALSE(fs::exists(out / "merged.h5"));
}

TEST(FeatureCacheTest, AFlippedByteInTheRowsFailsTheirChecksum) {
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  TemporaryDirectory dir;
  const FeatureSet set = RandomSet(6, 4, 12);
  const fs::path labels = dir / "labels.h5";
  WriteFeatureCache(labels, set);
  const FeatureCacheInfo info = ReadFeatureCacheInfo(labels);
  EXPECT_TRUE(info.rows_checksummed);
  EXPECT_EQ(ToJson(info)["rows_checksum"], "sha256");
  // Row 0's label 0 becomes 1: a valid class, so only the checksum can tell.
  FlipBit(labels, static_cast<size_t>(DatasetOffset(labels, "rows/label")), 0);
  ExpectRowChecksumFailure(labels, "/rows/label");

  // An id's bytes live in HDF5's heap, outside the dataset: "img-1003" becomes "img-100X".
  const fs::path ids = dir / "ids.h5";
  WriteFeatureCache(ids, set);
  const std::string bytes = ReadFile(ids);
  size_t at = bytes.find("img-1003");
  while (at != std::string::npos && at > 0 && bytes[at - 1] == '/') {
    at = bytes.find("img-1003", at + 1);  // Skip the path "images/img-1003.png".
  }
  ASSERT_NE(at, std::string::npos);
  std::string damaged = bytes;
  damaged[at + 7] = 'X';
  std::ofstream(ids, std::ios::binary | std::ios::trunc) << damaged;
  ExpectRowChecksumFailure(ids, "/rows/id");
}

// Caches of a woc before the rows had checksums still read, as they were written.
TEST(FeatureCacheTest, CachesWithoutRowChecksumsStillRead) {
  TemporaryDirectory dir;
  const FeatureSet set = GroupedSet(9, 13);
  const fs::path path = dir / "old.h5";
  WriteFeatureCache(path, set);
  Edit(path, [](hid_t file) {
    for (const char* name : {"class_names",
                             "rows/id",
                             "rows/path",
                             "rows/split",
                             "rows/sha256",
                             "rows/group",
                             "rows/label"}) {
      const hid_t dataset = H5Dopen2(file, name, H5P_DEFAULT);
      H5Adelete(dataset, "values_sha256");
      H5Dclose(dataset);
    }
  });
  const FeatureCacheInfo info = ReadFeatureCacheInfo(path);
  EXPECT_FALSE(info.rows_checksummed);
  EXPECT_TRUE(info.checksummed);
  EXPECT_NE(FormatFeatureCacheInfo(info).find("rows: none (written by an older woc)"),
            std::string::npos);
  EXPECT_TRUE(SameFeatureSet(LoadFeatureCache(path), set));
}

// Attributes are shown, not obeyed: escape codes and endless values come out quoted and cut.
TEST(FeatureCacheTest, InfoShowsTamperedStringsAsPrintableExcerpts) {
  TemporaryDirectory dir;
  FeatureSet set = RandomSet(3, 4, 14);
  set.identity.model_name = "caffenet\x1b[2J\x1b[31mred";
  set.identity.preprocessing = std::string(100000, 'p');
  set.class_names[1] = "hu\x07man";
  WriteFeatureCache(dir / "cache.h5", set);
  const std::string text = FormatFeatureCacheInfo(ReadFeatureCacheInfo(dir / "cache.h5"));
  EXPECT_EQ(text.find('\x1b'), std::string::npos) << text;
  EXPECT_EQ(text.find('\x07'), std::string::npos) << text;
  EXPECT_NE(text.find("  model        \"caffenet\\u001b[2J"), std::string::npos) << text;
  EXPECT_LT(text.size(), 4000u);
  EXPECT_NE(text.find("\nforklift "), std::string::npos) << text;  // Plain names stay as they are.
}

// --- The engine record ------------------------------------------------------------------------

// The fake's features, as if a network run by `engine` had computed them.
class EngineFakeExtractor : public FakeFeatureExtractor {
 public:
  explicit EngineFakeExtractor(std::string engine) : engine_(std::move(engine)) {}
  std::string engine() const override { return engine_; }

 private:
  std::string engine_;
};

FeatureExtractorFactory EngineFactory(const std::string& engine) {
  return [engine] { return std::make_unique<EngineFakeExtractor>(engine); };
}

TEST(FeatureCacheTest, CombinesEngineRecordsSortedWithoutRepeats) {
  EXPECT_EQ(CombineFeatureEngines("opencv", "opencv"), "opencv");
  EXPECT_EQ(CombineFeatureEngines("opencv", "onednn"), "onednn+opencv");
  EXPECT_EQ(CombineFeatureEngines("onednn+opencv", "opencv"), "onednn+opencv");
  EXPECT_EQ(CombineFeatureEngines("", "onednn"), "onednn");
  EXPECT_EQ(CombineFeatureEngines("", ""), "");
  EXPECT_EQ(CombineFeatureEngines(std::nullopt, "onednn"), std::nullopt);
  EXPECT_EQ(CombineFeatureEngines("onednn", std::nullopt), std::nullopt);
  EXPECT_EQ(DescribeFeatureEngine("onednn"), "onednn");
  EXPECT_EQ(DescribeFeatureEngine(""), "none (no network)");
  EXPECT_EQ(DescribeFeatureEngine(std::nullopt), "unknown (not recorded)");
}

TEST(FeatureCacheTest, RecordsTheEngineAndReadsCachesWithoutOneAsUnknown) {
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  TemporaryDirectory dir;
  const FeatureSet set = RandomSet(9, 4, 3);
  FeatureCacheWriteOptions options;
  options.engine = "onednn";
  WriteFeatureCache(dir / "cache.h5", set, options);
  FeatureCacheInfo info;
  EXPECT_TRUE(SameFeatureSet(LoadFeatureCache(dir / "cache.h5", &info), set));
  EXPECT_EQ(info.engine, "onednn");
  EXPECT_EQ(info.rows, 9u);
  EXPECT_EQ(ReadFeatureCacheInfo(dir / "cache.h5").engine, "onednn");
  EXPECT_NE(FormatFeatureCacheInfo(info).find("  engine       onednn\n"), std::string::npos)
      << FormatFeatureCacheInfo(info);
  EXPECT_EQ(ToJson(info)["engine"], "onednn");

  // A cache of an older woc has no attribute: unknown, not an error.
  Edit(dir / "cache.h5", [](hid_t f) { H5Adelete(f, "engine"); });
  info = ReadFeatureCacheInfo(dir / "cache.h5");
  EXPECT_EQ(info.engine, std::nullopt);
  EXPECT_NE(FormatFeatureCacheInfo(info).find("  engine       unknown (not recorded)\n"),
            std::string::npos)
      << FormatFeatureCacheInfo(info);
  EXPECT_TRUE(ToJson(info)["engine"].is_null());
  EXPECT_TRUE(SameFeatureSet(LoadFeatureCache(dir / "cache.h5"), set));
  WriteFeatureCache(dir / "unrecorded.h5", set);  // Writing without an engine writes no attribute.
  EXPECT_EQ(ReadFeatureCacheInfo(dir / "unrecorded.h5").engine, std::nullopt);

  options.engine = "";  // No network, e.g. HOG.
  WriteFeatureCache(dir / "hog.h5", set, options);
  info = ReadFeatureCacheInfo(dir / "hog.h5");
  EXPECT_EQ(info.engine, "");
  EXPECT_NE(FormatFeatureCacheInfo(info).find("engine       none (no network)"), std::string::npos);

  // Present but not text: refused like any other mistyped attribute.
  Edit(dir / "hog.h5", [](hid_t f) {
    H5Adelete(f, "engine");
    const hid_t space = H5Screate(H5S_SCALAR);
    const hid_t attribute = H5Acreate2(f, "engine", H5T_STD_I32LE, space, H5P_DEFAULT, H5P_DEFAULT);
    const int32_t value = 1;
    H5Awrite(attribute, H5T_NATIVE_INT32, &value);
    H5Aclose(attribute);
    H5Sclose(space);
  });
  const std::string message = testing::ErrorMessage([&] { ReadFeatureCacheInfo(dir / "hog.h5"); });
  EXPECT_NE(message.find("hog.h5"), std::string::npos) << message;
  EXPECT_NE(message.find("attribute engine"), std::string::npos) << message;
}

TEST(FeatureCacheTest, MergeRecordsTheInputsEnginesCombined) {
  TemporaryDirectory dir;
  const FeatureSet all = RandomSet(10, 4, 9);
  FeatureSet first = SelectSplit(all, "train"), second = SelectSplit(all, "test");
  FeatureCacheWriteOptions options;
  options.engine = "opencv";
  WriteFeatureCache(dir / "opencv.h5", first, options);
  options.engine = "onednn";
  WriteFeatureCache(dir / "onednn.h5", second, options);
  WriteFeatureCache(dir / "unrecorded.h5", second);

  FeatureCacheMergeSummary summary =
      MergeFeatureCaches({dir / "opencv.h5", dir / "onednn.h5"}, dir / "merged.h5");
  EXPECT_EQ(summary.engine, "onednn+opencv");
  EXPECT_EQ(ReadFeatureCacheInfo(dir / "merged.h5").engine, "onednn+opencv");
  FeatureCacheMergeOptions merge_options;
  merge_options.write = options;  // Says onednn.
  summary = MergeFeatureCaches({dir / "opencv.h5"}, dir / "one.h5", merge_options);
  EXPECT_EQ(ReadFeatureCacheInfo(dir / "one.h5").engine, "opencv");
  summary = MergeFeatureCaches({dir / "opencv.h5", dir / "unrecorded.h5"}, dir / "unknown.h5");
  EXPECT_EQ(summary.engine, std::nullopt);
  EXPECT_EQ(ReadFeatureCacheInfo(dir / "unknown.h5").engine, std::nullopt);
}

TEST(FeatureExtractionTest, TheCacheNamesEveryEngineThatComputedItsRows) {
  TemporaryDirectory dir;
  MakeDataset(dir / "data", 3);
  const fs::path cache = dir / "cache.h5";
  FeatureExtractionSummary summary =
      ExtractFeatures(Options(dir / "data", cache), EngineFactory("opencv"));
  EXPECT_EQ(summary.engine, "opencv");
  EXPECT_EQ(summary.engine_note, "");
  EXPECT_EQ(summary.cache_engine, "opencv");
  EXPECT_EQ(ReadFeatureCacheInfo(cache).engine, "opencv");
  EXPECT_NE(summary.BriefReport().find("  engine   opencv\n"), std::string::npos)
      << summary.BriefReport();
  EXPECT_EQ(summary.ToJson()["engine"], "opencv");

  // Nothing to compute: another engine changes nothing, not even the record.
  const std::string before = ReadFile(cache);
  summary = ExtractFeatures(Options(dir / "data", cache), EngineFactory("onednn"));
  EXPECT_FALSE(summary.cache_written);
  EXPECT_EQ(summary.cache_engine, "opencv");
  EXPECT_EQ(ReadFile(cache), before);

  // New images computed by oneDNN beside the kept rows of OpenCV: both are named.
  MakeDataset(dir / "data", 5);  // The first 3 per class are the same images.
  summary = ExtractFeatures(Options(dir / "data", cache), EngineFactory("onednn"));
  EXPECT_EQ(summary.rows_computed, 6u);
  EXPECT_EQ(summary.rows_reused, 9u);
  EXPECT_EQ(summary.engine, "onednn");
  EXPECT_EQ(summary.cache_engine, "onednn+opencv");
  EXPECT_EQ(ReadFeatureCacheInfo(cache).engine, "onednn+opencv");
  EXPECT_NE(summary.BriefReport().find("rows, written, engine onednn+opencv\n"), std::string::npos)
      << summary.BriefReport();
  EXPECT_EQ(summary.ToJson()["cache_engine"], "onednn+opencv");

  // Every row computed again (--replace of another cache) by one engine: only that one.
  FeatureExtractionOptions fresh = Options(dir / "data", dir / "fresh.h5");
  ExtractFeatures(fresh, EngineFactory("opencv"));
  EXPECT_EQ(ReadFeatureCacheInfo(dir / "fresh.h5").engine, "opencv");
}

TEST(FeatureExtractionTest, RowsOfUnrecordedEnginesMakeTheRecordUnknown) {
  TemporaryDirectory dir;
  MakeDataset(dir / "data", 3);
  const fs::path cache = dir / "cache.h5";
  ExtractFeatures(Options(dir / "data", cache), EngineFactory("onednn"));
  Edit(cache, [](hid_t f) { H5Adelete(f, "engine"); });  // As an older woc wrote it.
  MakeDataset(dir / "data", 4);
  FeatureExtractionSummary summary =
      ExtractFeatures(Options(dir / "data", cache), EngineFactory("onednn"));
  EXPECT_EQ(summary.rows_reused, 9u);
  EXPECT_EQ(summary.cache_engine, std::nullopt);
  EXPECT_EQ(ReadFeatureCacheInfo(cache).engine, std::nullopt);
  EXPECT_NE(summary.BriefReport().find("engine unknown (not recorded)"), std::string::npos)
      << summary.BriefReport();
  EXPECT_TRUE(summary.ToJson()["cache_engine"].is_null());

  // Rows resumed from the journal of an interrupted run keep the engine that computed them.
  MakeDataset(dir / "resumed", 12);
  CancellationToken token;
  CancelAfter progress(token, 2);
  EXPECT_THROW(
      ExtractFeatures(
          Options(dir / "resumed", dir / "resumed.h5"), EngineFactory("opencv"), &progress, &token),
      CancelledError);
  summary = ExtractFeatures(Options(dir / "resumed", dir / "resumed.h5"), EngineFactory("onednn"));
  EXPECT_GT(summary.rows_resumed, 0u);
  EXPECT_GT(summary.rows_computed, 0u);
  EXPECT_EQ(summary.cache_engine, "onednn+opencv");
  EXPECT_EQ(ReadFeatureCacheInfo(dir / "resumed.h5").engine, "onednn+opencv");

  // Without a network (the fake, like HOG) there is no engine to lose.
  MakeDataset(dir / "none", 12);
  CancellationToken again;
  CancelAfter stop(again, 2);
  EXPECT_THROW(
      ExtractFeatures(Options(dir / "none", dir / "none.h5"), FakeFactory(), &stop, &again),
      CancelledError);
  summary = ExtractFeatures(Options(dir / "none", dir / "none.h5"), FakeFactory());
  EXPECT_GT(summary.rows_resumed, 0u);
  EXPECT_EQ(summary.cache_engine, "");
  EXPECT_EQ(ReadFeatureCacheInfo(dir / "none.h5").engine, "");
}

// --- Augmentation (--augment flip) --------------------------------------------------------

// GroupedSet with each odd row the mirror image of the row before it.
FeatureSet AugmentedSet(size_t rows, uint64_t seed) {
  FeatureSet set = GroupedSet(rows, seed);
  for (size_t i = 1; i < set.rows.size(); i += 2) {
    set.rows[i].id = set.rows[i - 1].id + "#flip";
    set.rows[i].augmentation = "flip";
  }
  return set;
}

TEST(FeatureCacheTest, AugmentationsRoundTripAndCachesWithoutThemReadAsNone) {
  TemporaryDirectory dir;
  const FeatureSet set = AugmentedSet(12, 4);
  WriteFeatureCache(dir / "augmented.h5", set);
  EXPECT_TRUE(HasDataset(dir / "augmented.h5", "rows/augmentation"));
  FeatureCacheInfo info;
  const FeatureSet loaded = LoadFeatureCache(dir / "augmented.h5", &info);
  EXPECT_TRUE(SameFeatureSet(loaded, set));
  EXPECT_EQ(loaded.rows[1].augmentation, "flip");
  EXPECT_EQ(loaded.rows[1].id, loaded.rows[0].id + "#flip");
  EXPECT_EQ(loaded.rows[2].augmentation, "");
  EXPECT_EQ(info.rows_augmented, 6u);
  EXPECT_EQ(ToJson(info)["rows_augmented"], 6);
  // Derived rows raise the format version, so a woc that knows only version 1 refuses the cache
  // rather than training on the mirrors as images of their own.
  EXPECT_EQ(info.format_version, kFeatureCacheAugmentedFormatVersion);
  EXPECT_EQ(ReadFeatureCacheInfo(dir / "augmented.h5").format_version, 2);
  EXPECT_NE(FormatFeatureCacheInfo(info).find("  augmented    6 derived rows"), std::string::npos)
      << FormatFeatureCacheInfo(info);

  // A set without augmentations keeps the bytes it had; an older cache reads as "".
  WriteFeatureCache(dir / "plain.h5", GroupedSet(12, 4));
  EXPECT_FALSE(HasDataset(dir / "plain.h5", "rows/augmentation"));
  EXPECT_EQ(ReadFeatureCacheInfo(dir / "plain.h5").format_version, kFeatureCacheFormatVersion);
  Edit(dir / "plain.h5", [](hid_t f) {
    H5Adelete(f, "format_version");
    const hid_t space = H5Screate(H5S_SCALAR);
    const hid_t attribute =
        H5Acreate2(f, "format_version", H5T_STD_I32LE, space, H5P_DEFAULT, H5P_DEFAULT);
    const int32_t value = 3;
    H5Awrite(attribute, H5T_NATIVE_INT32, &value);
    H5Aclose(attribute);
    H5Sclose(space);
  });
  const std::string newer = testing::ErrorMessage([&] { ReadFeatureCacheInfo(dir / "plain.h5"); });
  EXPECT_NE(newer.find("format version 1 or 2 (a newer woc wrote this cache?)"), std::string::npos)
      << newer;
  WriteFeatureCache(dir / "plain.h5", GroupedSet(12, 4));
  EXPECT_EQ(FormatFeatureCacheInfo(ReadFeatureCacheInfo(dir / "plain.h5")).find("augmented"),
            std::string::npos);
  Edit(dir / "augmented.h5", [](hid_t f) { H5Ldelete(f, "rows/augmentation", H5P_DEFAULT); });
  for (const FeatureRow& row : LoadFeatureCache(dir / "augmented.h5").rows) {
    EXPECT_EQ(row.augmentation, "") << row.id;
  }

  FeatureSet other = set;
  other.rows[3].augmentation = "";
  EXPECT_FALSE(SameFeatureSet(set, other));
  WriteFeatureCache(dir / "a.h5", set);
  WriteFeatureCache(dir / "b.h5", other);
  const std::string message =
      testing::ErrorMessage([&] { MergeFeatureCaches({dir / "a.h5", dir / "b.h5"}, dir / "m.h5"); });
  EXPECT_NE(message.find("row '" + set.rows[3].id + "'"), std::string::npos) << message;
  EXPECT_NE(message.find("augmentation 'flip' vs ''"), std::string::npos) << message;
}

TEST(FeatureExtractionTest, AugmentAddsMirrorRowsAndARunWithoutDropsThem) {
  TemporaryDirectory dir;
  MakeDataset(dir / "data", 7);
  WriteGroupsFile(dir / "groups.csv", dir / "data", 7, "");
  FeatureExtractionOptions options = Options(dir / "data", dir / "cache.h5");
  options.dataset_options.groups_file = dir / "groups.csv";
  FeatureExtractionSummary summary = ExtractFeatures(options, FakeFactory());
  EXPECT_EQ(summary.rows_written, 21u);
  EXPECT_EQ(summary.BriefReport().find("augment"), std::string::npos);

  // The cache made without gains the mirror rows; only they are computed.
  FeatureExtractionOptions augmented = options;
  augmented.dataset_options.augmentation = Augmentation::kFlip;
  summary = ExtractFeatures(augmented, FakeFactory());
  EXPECT_EQ(summary.dataset_images, 42u);
  EXPECT_EQ(summary.augmented_images, 21u);
  EXPECT_EQ(summary.rows_computed, 21u);
  EXPECT_EQ(summary.rows_reused, 21u);
  EXPECT_EQ(summary.rows_written, 42u);
  EXPECT_EQ(summary.rows_augmented, 21u);
  EXPECT_EQ(summary.ToJson()["rows_augmented"], 21);
  EXPECT_NE(summary.BriefReport().find("  augment  flip: 21 of the images are mirror images, 21 "
                                       "rows of them in the cache (training rows only)\n"),
            std::string::npos)
      << summary.BriefReport();
  const FeatureSet set = LoadFeatureCache(dir / "cache.h5");
  std::map<std::string, const FeatureRow*> by_id;
  for (const FeatureRow& row : set.rows) by_id[row.id] = &row;
  for (const FeatureRow& row : set.rows) {
    if (row.augmentation.empty()) continue;
    EXPECT_EQ(row.augmentation, "flip");
    const FeatureRow& original = *by_id.at(OriginalImageId(row.id, "flip"));
    EXPECT_EQ(row.group, original.group) << row.id;
    EXPECT_EQ(row.label, original.label) << row.id;
    EXPECT_EQ(row.split, original.split) << row.id;
    EXPECT_EQ(row.sha256, original.sha256) << row.id;
    EXPECT_EQ(row.path, original.path) << row.id;
  }
  EXPECT_EQ(by_id.at("train/forklift/img1.png#flip")->group, "forklift-0");
  EXPECT_EQ(by_id.at("train/forklift/img5.png#flip")->group, "");  // Not in the groups file.

  // Up to date: nothing is computed or written.
  summary = ExtractFeatures(augmented, FakeFactory());
  EXPECT_FALSE(summary.cache_written);
  EXPECT_EQ(summary.rows_computed, 0u);

  // A run without --augment drops them again, and says so.
  summary = ExtractFeatures(options, FakeFactory());
  EXPECT_EQ(summary.rows_dropped, 21u);
  EXPECT_EQ(summary.derived_dropped, 21u);
  EXPECT_EQ(summary.rows_written, 21u);
  EXPECT_NE(summary.BriefReport().find("21 dropped (21 derived rows: this run has no such "
                                       "--augment)"),
            std::string::npos)
      << summary.BriefReport();
  EXPECT_EQ(CountAugmented(LoadFeatureCache(dir / "cache.h5").rows), 0u);
}

// One resume-and-shard scenario for what rows carry besides their features: photo groups (from
// the groups file) and mirror rows (--augment flip) survive the journal of a cancelled run and
// the merge of shards, each ending equal to a clean run.
TEST(FeatureExtractionTest, GroupsAndMirrorRowsSurviveTheJournalAndShardMerges) {
  TemporaryDirectory dir;
  MakeDataset(dir / "data", 12);
  WriteGroupsFile(dir / "groups.csv", dir / "data", 12, "");
  auto grouped_and_flipped = [&](const fs::path& output) {
    FeatureExtractionOptions options = Options(dir / "data", output);
    options.dataset_options.groups_file = dir / "groups.csv";
    options.dataset_options.augmentation = Augmentation::kFlip;
    return options;
  };
  ExtractFeatures(grouped_and_flipped(dir / "clean.h5"), FakeFactory());
  const FeatureSet clean = LoadFeatureCache(dir / "clean.h5");
  // 33 of the 36 images are in the groups file; each mirror row is in its original's group.
  EXPECT_EQ(CountGroups(clean.rows).rows_with_group, 2 * 33u);
  EXPECT_EQ(CountAugmented(clean.rows), 36u);

  CancellationToken token;
  CancelAfter progress(token, 3);
  EXPECT_THROW(
      ExtractFeatures(grouped_and_flipped(dir / "cache.h5"), FakeFactory(), &progress, &token),
      CancelledError);
  const auto resumed = ExtractFeatures(grouped_and_flipped(dir / "cache.h5"), FakeFactory());
  EXPECT_GT(resumed.rows_resumed, 0u);
  EXPECT_TRUE(SameFeatureSet(LoadFeatureCache(dir / "cache.h5"), clean));

  // A mirror image is computed in its original's shard, so each shard trains on its own.
  std::vector<fs::path> shards;
  for (int k = 0; k < 3; ++k) {
    FeatureExtractionOptions options =
        grouped_and_flipped(dir / ("part" + std::to_string(k) + ".h5"));
    options.shard = std::to_string(k) + "/3";
    ExtractFeatures(options, FakeFactory());
    std::set<std::string> ids;
    for (const FeatureRow& row : LoadFeatureCache(options.output).rows) ids.insert(row.id);
    for (const std::string& id : ids) {
      EXPECT_EQ(ids.count(id.find('#') == std::string::npos ? id + "#flip"
                                                             : OriginalImageId(id, "flip")),
                1u)
          << id << " without its twin in shard " << options.shard;
    }
    shards.push_back(options.output);
  }
  MergeFeatureCaches(shards, dir / "merged.h5");
  EXPECT_TRUE(SameFeatureSet(LoadFeatureCache(dir / "merged.h5"), clean));
}

// The features of a mirror row are those of the mirrored file: HOG, whose cells see left from
// right, on an image and on its mirror image written as a second file.
TEST(FeatureExtractionTest, AMirrorRowHasTheFeaturesOfTheMirroredImage) {
  TemporaryDirectory dir;
  testing::WriteRandomPng(dir / "data/train/forklift/a.png", 3, 40, 70);
  testing::WriteRandomPng(dir / "data/train/human/b.png", 4, 40, 70);
  cv::Mat mirrored;
  cv::flip(cv::imread((dir / "data/train/forklift/a.png").string()), mirrored, 1);
  ASSERT_TRUE(cv::imwrite((dir / "data/train/forklift/mirrored.png").string(), mirrored));
  FeatureExtractionOptions options = Options(dir / "data", dir / "hog.h5");
  options.dataset_options.augmentation = Augmentation::kFlip;
  ExtractFeatures(options, [] { return std::make_unique<HogFeatureExtractor>(); });
  const FeatureSet set = LoadFeatureCache(dir / "hog.h5");
  std::map<std::string, int> row_of;
  for (size_t i = 0; i < set.rows.size(); ++i) row_of[set.rows[i].id] = static_cast<int>(i);
  const auto features = [&](const std::string& id) {
    return cv::Mat(set.features.row(row_of.at(id)));
  };
  const cv::Mat flip = features("train/forklift/a.png#flip");
  EXPECT_EQ(cv::norm(flip, features("train/forklift/mirrored.png"), cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(features("train/forklift/mirrored.png#flip"),
                     features("train/forklift/a.png"),
                     cv::NORM_INF),
            0.0);
  EXPECT_GT(cv::norm(flip, features("train/forklift/a.png"), cv::NORM_INF), 0.01);
}

}  // namespace
}  // namespace woc
