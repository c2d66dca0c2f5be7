// The manifests shipped in manifests/ (written by scripts/make_public_manifests.py): they parse
// with woc's own parser, every record has a source and a licence, the counts in their headers
// are right, they match the real crops they describe, and the WordNet IDs that
// manifests/README.md names are the ones ImageNet and WordNet publish.
#include <algorithm>
#include <filesystem>
#include <fstream>
#include <gtest/gtest.h>
#include <map>
#include <regex>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "test_support.h"

#include "woc/toolkit/dataset/manifest.h"

namespace woc {
namespace {

namespace fs = std::filesystem;

const std::vector<std::string>& ExpectedClasses() {
  static const std::vector<std::string> classes = {"forklift", "pallet", "human"};
  return classes;
}

fs::path ManifestsDir() { return testing::SourceDir() / "manifests"; }

std::vector<fs::path> ShippedManifests() {
  std::vector<fs::path> paths;
  for (const fs::directory_entry& entry : fs::directory_iterator(ManifestsDir())) {
    if (entry.is_regular_file() && entry.path().extension() == ".jsonl") {
      paths.push_back(entry.path());
    }
  }
  std::sort(paths.begin(), paths.end());
  return paths;
}

std::vector<std::string> ReadLines(const fs::path& path) {
  std::ifstream in(path);
  EXPECT_TRUE(in.good()) << "cannot open " << path;
  std::vector<std::string> lines;
  std::string line;
  while (std::getline(in, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    lines.push_back(line);
  }
  return lines;
}

struct Counts {
  size_t records = 0;
  size_t boxes = 0;
  bool operator==(const Counts& other) const = default;
};

std::ostream& operator<<(std::ostream& out, const Counts& counts) {
  return out << "records=" << counts.records << " boxes=" << counts.boxes;
}

// What a generated manifest's comment header states: "# class: NAME" and
// "# counts SPLIT: records=N boxes=M" (SPLIT "all" for the whole file).
struct Header {
  std::string class_name;
  std::map<std::string, Counts> counts;
};

Header ReadHeader(const fs::path& path) {
  static const std::regex kClass(R"(^# class: (\S+)$)");
  static const std::regex kCounts(R"(^# counts (\S+): records=(\d+) boxes=(\d+)$)");
  Header header;
  for (const std::string& line : ReadLines(path)) {
    std::smatch match;
    if (std::regex_match(line, match, kClass)) {
      header.class_name = match[1];
    } else if (std::regex_match(line, match, kCounts)) {
      header.counts[match[1]] = {std::stoul(match[2]), std::stoul(match[3])};
    }
  }
  return header;
}

// Splits one line of RFC 4180 CSV (quoted fields, "" for a quote inside one).
std::vector<std::string> SplitCsvLine(const std::string& line) {
  std::vector<std::string> fields(1);
  bool quoted = false;
  for (size_t i = 0; i < line.size(); ++i) {
    const char c = line[i];
    if (quoted) {
      if (c == '"' && i + 1 < line.size() && line[i + 1] == '"') {
        fields.back() += '"';
        ++i;
      } else if (c == '"') {
        quoted = false;
      } else {
        fields.back() += c;
      }
    } else if (c == '"') {
      quoted = true;
    } else if (c == ',') {
      fields.emplace_back();
    } else {
      fields.back() += c;
    }
  }
  return fields;
}

TEST(ShippedManifestsTest, EveryRecordParsesWithASourceALicenceAndValidBoxes) {
  const std::vector<fs::path> paths = ShippedManifests();
  for (const std::string& class_name : ExpectedClasses()) {
    EXPECT_TRUE(fs::is_regular_file(ManifestsDir() / (class_name + ".jsonl")))
        << "manifests/" << class_name << ".jsonl is missing";
  }
  std::map<std::string, std::string> file_of_id;
  std::set<std::string> classes;
  for (const fs::path& path : paths) {
    SCOPED_TRACE(path.string());
    const Manifest manifest = ReadManifest(path);  // Throws, failing the test, on a bad record.
    EXPECT_FALSE(manifest.records.empty());
    // The generated class files say their class in a header; other manifests may not.
    const Header header = ReadHeader(path);
    const bool class_file =
        std::find(ExpectedClasses().begin(), ExpectedClasses().end(), path.stem().string()) !=
        ExpectedClasses().end();
    if (class_file) {
      EXPECT_EQ(header.class_name, path.stem().string()) << "'# class:' header";
    }
    for (const ManifestRecord& record : manifest.records) {
      SCOPED_TRACE("line " + std::to_string(record.line) + ", record " + record.id);
      classes.insert(record.class_name);
      if (!header.class_name.empty()) {
        EXPECT_EQ(record.class_name, header.class_name);
      }
      EXPECT_FALSE(ToString(record.source).empty());
      EXPECT_NE(record.license.find_first_not_of(" \t"), std::string::npos) << "no licence";
      EXPECT_FALSE(record.attribution.empty());
      // Shipped manifests are for anyone: the image must be at a public address.
      EXPECT_TRUE(record.url.rfind("https://", 0) == 0 || record.url.rfind("http://", 0) == 0)
          << "not a public URL: '" << record.url << "'";
      for (const PixelBox& box : record.boxes) {
        EXPECT_GE(box.x_min, 0);
        EXPECT_GE(box.y_min, 0);
        EXPECT_GT(box.width(), 0);
        EXPECT_GT(box.height(), 0);
      }
      const auto [it, inserted] = file_of_id.emplace(record.id, path.filename().string());
      EXPECT_TRUE(inserted) << "id " << record.id << " is also in " << it->second;
    }
  }
  for (const std::string& class_name : ExpectedClasses()) {
    EXPECT_EQ(classes.count(class_name), 1u) << "no record of class " << class_name;
  }
}

TEST(ShippedManifestsTest, CountsPerSplitMatchTheFileHeaders) {
  for (const std::string& class_name : ExpectedClasses()) {
    const fs::path path = ManifestsDir() / (class_name + ".jsonl");
    SCOPED_TRACE(path.string());
    std::map<std::string, Counts> counted;
    for (const ManifestRecord& record : ReadManifest(path).records) {
      const std::string split = record.split.empty() ? "unassigned" : record.split;
      for (const std::string& key : {split, std::string("all")}) {
        ++counted[key].records;
        counted[key].boxes += record.boxes.size();
      }
    }
    const Header header = ReadHeader(path);
    ASSERT_EQ(header.counts.count("all"), 1u) << "no '# counts all:' header line";
    for (const auto& [split, counts] : header.counts) {
      EXPECT_EQ(counts, counted[split]) << "the header's counts of split " << split;
    }
    for (const auto& [split, counts] : counted) {
      EXPECT_EQ(header.counts.count(split), 1u) << "the header has no counts of split " << split;
    }
  }
}

TEST(ShippedManifestsTest, RecordsAreTheRealCropsPhotos) {
  const auto real_data = testing::RealDataDir();
  if (!real_data) GTEST_SKIP() << testing::RealDataMissingMessage();
  const std::vector<std::string> lines = ReadLines(*real_data / "crops.csv");
  ASSERT_GT(lines.size(), 1u);
  const std::vector<std::string> columns = SplitCsvLine(lines[0]);
  std::map<std::string, size_t> column;
  for (size_t i = 0; i < columns.size(); ++i) column[columns[i]] = i;
  for (const char* name : {"split",
                           "class",
                           "width",
                           "height",
                           "box_in_photo",
                           "repo",
                           "commit",
                           "original_path",
                           "licence"}) {
    ASSERT_EQ(column.count(name), 1u) << "crops.csv has no column " << name;
  }

  std::map<std::pair<std::string, std::string>, ManifestRecord> by_class_and_url;
  std::map<std::string, size_t> manifest_boxes;
  for (const fs::path& path : ShippedManifests()) {
    for (const ManifestRecord& record : ReadManifest(path).records) {
      by_class_and_url[{record.class_name, record.url}] = record;
      manifest_boxes[record.class_name] += record.boxes.size();
    }
  }

  std::map<std::string, size_t> crops;
  for (size_t n = 1; n < lines.size(); ++n) {
    if (lines[n].empty()) continue;
    SCOPED_TRACE("crops.csv line " + std::to_string(n + 1));
    const std::vector<std::string> row = SplitCsvLine(lines[n]);
    ASSERT_EQ(row.size(), columns.size());
    const auto field = [&](const char* name) { return row[column.at(name)]; };
    ++crops[field("class")];
    const std::string url = "https://raw.githubusercontent.com/" + field("repo") + "/" +
                            field("commit") + "/" + field("original_path");
    const auto found = by_class_and_url.find({field("class"), url});
    ASSERT_NE(found, by_class_and_url.end()) << "no " << field("class") << " record for " << url;
    const ManifestRecord& record = found->second;
    EXPECT_EQ(record.split, field("split"));
    EXPECT_EQ(record.license, field("licence"));
    PixelBox box;
    char comma1 = 0, comma2 = 0, comma3 = 0;
    std::istringstream corners(field("box_in_photo"));
    corners >> box.x_min >> comma1 >> box.y_min >> comma2 >> box.x_max >> comma3 >> box.y_max;
    ASSERT_TRUE(corners && comma1 == ',' && comma2 == ',' && comma3 == ',')
        << field("box_in_photo");
    EXPECT_EQ(box.width(), std::stoi(field("width"))) << "box corners are not x_min..x_max";
    EXPECT_EQ(box.height(), std::stoi(field("height")));
    EXPECT_TRUE(std::find(record.boxes.begin(), record.boxes.end(), box) != record.boxes.end())
        << record.id << " lacks box " << field("box_in_photo");
  }
  // Every crop is a box of a record, and no record has a box that is not a crop.
  EXPECT_EQ(manifest_boxes, crops);
}

TEST(ShippedManifestsTest, BingQueryListHasQueriesForEveryClass) {
  const std::vector<std::string> lines = ReadLines(ManifestsDir() / "bing-queries.txt");
  std::string comments;
  std::map<std::string, std::set<std::string>> queries;
  for (size_t n = 0; n < lines.size(); ++n) {
    const std::string& line = lines[n];
    if (line.empty()) continue;
    if (line[0] == '#') {
      comments += line + "\n";
      continue;
    }
    SCOPED_TRACE("bing-queries.txt line " + std::to_string(n + 1) + ": " + line);
    const auto tab = line.find('\t');
    ASSERT_NE(tab, std::string::npos) << "expected CLASS<TAB>QUERY";
    EXPECT_EQ(line.find('\t', tab + 1), std::string::npos) << "more than one tab";
    const std::string class_name = line.substr(0, tab);
    const std::string query = line.substr(tab + 1);
    EXPECT_TRUE(std::find(ExpectedClasses().begin(), ExpectedClasses().end(), class_name) !=
                ExpectedClasses().end())
        << "unknown class " << class_name;
    EXPECT_FALSE(query.empty());
    EXPECT_TRUE(queries[class_name].insert(query).second) << "query listed twice";
  }
  for (const std::string& class_name : ExpectedClasses()) {
    EXPECT_FALSE(queries[class_name].empty()) << "no query for " << class_name;
  }
  EXPECT_NE(comments.find("retired in August 2025"), std::string::npos) << comments;
  EXPECT_NE(comments.find("woc dataset import --from bing"), std::string::npos) << comments;
}

// ---- WordNet IDs ----

constexpr char kImageNetSynsets[] = "/usr/share/darknet/data/imagenet.labels.list";
constexpr char kWordNetNouns[] = "/usr/share/wordnet/data.noun";

// WordNet 3.0 data.noun: "OFFSET LEX_FILE n W_CNT(hex) WORD LEX_ID ... | GLOSS".
struct Synset {
  std::vector<std::string> words;
  std::string gloss;
};

std::map<std::string, Synset> ReadSynsets(const std::set<std::string>& wnids) {
  std::map<std::string, Synset> found;
  std::ifstream in(kWordNetNouns);
  std::string line;
  while (std::getline(in, line)) {
    if (line.size() < 9 || line[8] != ' ') continue;
    const std::string wnid = "n" + line.substr(0, 8);
    if (wnids.count(wnid) == 0) continue;
    std::istringstream fields(line);
    std::string offset, lex_file, type, word_count, word, lex_id;
    fields >> offset >> lex_file >> type >> word_count;
    Synset synset;
    const unsigned long words = std::stoul(word_count, nullptr, 16);
    for (unsigned long i = 0; i < words && fields >> word >> lex_id; ++i) {
      synset.words.push_back(word);
    }
    const auto bar = line.find(" | ");
    if (bar != std::string::npos) synset.gloss = line.substr(bar + 3);
    found[wnid] = synset;
  }
  return found;
}

// The WNIDs of manifests/README.md's table "The paper's classes and their sources", by class.
std::map<std::string, std::set<std::string>> WnidsInReadmeTable() {
  static const std::regex kWnid(R"(`(n\d{8})`)");
  std::map<std::string, std::set<std::string>> wnids;
  bool in_section = false;
  for (const std::string& line : ReadLines(ManifestsDir() / "README.md")) {
    if (line.rfind("## ", 0) == 0) in_section = line == "## The paper's classes and their sources";
    if (!in_section || line.rfind("| ", 0) != 0) continue;
    const std::string class_name = line.substr(2, line.find(" |", 2) - 2);
    for (auto it = std::sregex_iterator(line.begin(), line.end(), kWnid);
         it != std::sregex_iterator();
         ++it) {
      wnids[class_name].insert((*it)[1]);
    }
  }
  return wnids;
}

TEST(ShippedManifestsTest, WordNetIdsAreInWordNetAndImageNetsSynsetList) {
  for (const char* file : {kImageNetSynsets, kWordNetNouns}) {
    if (!fs::is_regular_file(file)) {
      GTEST_SKIP() << file << " is missing (Debian packages darknet and wordnet-base, see "
                   << "scripts/setup.sh); the WNID look-ups are skipped";
    }
  }
  std::vector<std::string> imagenet;  // In file order: the first 1000 are ILSVRC-2012's.
  for (const std::string& line : ReadLines(kImageNetSynsets)) {
    if (!line.empty()) imagenet.push_back(line);
  }
  // The README describes this file as the fall-2011 release's 21,842 synsets.
  ASSERT_EQ(imagenet.size(), 21842u);
  const auto imagenet_index = [&imagenet](const std::string& wnid) {
    return static_cast<size_t>(std::find(imagenet.begin(), imagenet.end(), wnid) -
                               imagenet.begin());
  };

  const std::map<std::string, std::set<std::string>> table = WnidsInReadmeTable();
  ASSERT_EQ(table.count("forklift"), 1u) << "README table names no WNID for forklift";
  ASSERT_EQ(table.count("pallet"), 1u) << "README table names no WNID for pallet";

  // WNIDs of ImageNet records, from their id, URL or attribution (e.g. n03384352_1042).
  static const std::regex kWnid(R"(n\d{8})");
  std::set<std::string> record_wnids;
  for (const fs::path& path : ShippedManifests()) {
    for (const ManifestRecord& record : ReadManifest(path).records) {
      if (record.source != ImageSource::kImageNet) continue;
      std::smatch match;
      const std::string text = record.id + " " + record.url + " " + record.attribution;
      ASSERT_TRUE(std::regex_search(text, match, kWnid))
          << path << ":" << record.line << ": an imagenet record names no WNID";
      record_wnids.insert(match[0]);
    }
  }

  std::set<std::string> all = record_wnids;
  all.insert({"n03384352", "n03879582"});  // The documented facts checked at the end.
  for (const auto& [class_name, wnids] : table) all.insert(wnids.begin(), wnids.end());
  const std::map<std::string, Synset> synsets = ReadSynsets(all);

  for (const auto& [class_name, wnids] : table) {
    for (const std::string& wnid : wnids) {
      SCOPED_TRACE(class_name + " " + wnid);
      ASSERT_EQ(synsets.count(wnid), 1u) << "not a WordNet 3.0 noun";
      const std::vector<std::string>& words = synsets.at(wnid).words;
      EXPECT_TRUE(std::find(words.begin(), words.end(), class_name) != words.end())
          << "the synset's words do not include the class name";
    }
  }
  for (const std::string& wnid : record_wnids) {
    EXPECT_EQ(synsets.count(wnid), 1u) << wnid << " is not a WordNet 3.0 noun";
    EXPECT_LT(imagenet_index(wnid), imagenet.size()) << wnid << " is not an ImageNet synset";
  }

  // The documented facts of manifests/README.md and notes: forklift is n03384352, an
  // ILSVRC-2012 class; pallet (the goods platform) is n03879582, absent from fall 2011.
  EXPECT_EQ(table.at("forklift"), std::set<std::string>{"n03384352"});
  EXPECT_EQ(table.at("pallet"), std::set<std::string>{"n03879582"});
  ASSERT_EQ(synsets.count("n03384352"), 1u);
  ASSERT_EQ(synsets.count("n03879582"), 1u);
  EXPECT_NE(synsets.at("n03384352").gloss.find("forked platform"), std::string::npos)
      << synsets.at("n03384352").gloss;
  EXPECT_NE(synsets.at("n03879582").gloss.find("goods that are stacked"), std::string::npos)
      << synsets.at("n03879582").gloss;
  EXPECT_LT(imagenet_index("n03384352"), 1000u) << "forklift is not among ILSVRC-2012's 1000";
  EXPECT_EQ(imagenet_index("n03879582"), imagenet.size())
      << "n03879582 is documented as absent from the fall-2011 list, but it is there";
}

}  // namespace
}  // namespace woc
