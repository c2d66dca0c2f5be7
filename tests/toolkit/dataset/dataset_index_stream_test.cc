// ReadDatasetIndex streams an index.jsonl line by line; ParseDatasetIndex parses a text in
// memory. Property: on the fuzz seeds and mutations of them, both give the same records, or
// both refuse with the same message.
#include <algorithm>
#include <filesystem>
#include <fstream>
#include <gtest/gtest.h>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "test_support.h"

#include "woc/runtime/base/error.h"
#include "woc/toolkit/dataset/image_dataset.h"

namespace woc {
namespace {

namespace fs = std::filesystem;

std::vector<std::string> Seeds() {
  std::vector<std::string> seeds;
  const fs::path folder = testing::SourceDir() / "tests" / "fuzz" / "corpus" / "dataset_index";
  for (const fs::directory_entry& entry : fs::directory_iterator(folder)) {
    std::ifstream in(entry.path(), std::ios::binary);
    std::ostringstream text;
    text << in.rdbuf();
    seeds.push_back(text.str());
  }
  std::sort(seeds.begin(), seeds.end());
  return seeds;
}

// The records as text, or the error's message: what a caller can tell apart.
template <typename Read>
std::string Outcome(Read read) {
  try {
    std::string text;
    for (const DatasetIndexRecord& record : read()) {
      text += std::to_string(record.line) + " " + record.id + " " + record.class_name + " " +
              record.split + " " + record.path + " " + record.sha256 + " " + record.group + "\n";
    }
    return text;
  } catch (const InputError& error) {
    return std::string("refused: ") + error.what();
  }
}

std::string Mutated(std::string text, std::mt19937& random) {
  const int changes = 1 + static_cast<int>(random() % 4);
  const char inserts[] = {'\n', '\r', ' ', '"', '}', '{', 'x'};
  for (int i = 0; i < changes && !text.empty(); ++i) {
    const size_t at = random() % text.size();
    switch (random() % 3) {
      case 0:
        text.insert(at, 1, inserts[random() % sizeof(inserts)]);
        break;
      case 1:
        text.erase(at, 1 + random() % 8);
        break;
      default:
        text.resize(at);  // Cut short: no final newline, maybe mid-record.
    }
  }
  return text;
}

TEST(DatasetIndexStreamTest, StreamingReadsAsParsingTheText) {
  testing::TemporaryDirectory dir;
  const fs::path path = dir / "index.jsonl";
  std::mt19937 random(21);
  const std::vector<std::string> seeds = Seeds();
  ASSERT_FALSE(seeds.empty());
  size_t accepted = 0;
  for (const std::string& seed : seeds) {
    for (int round = 0; round < 200; ++round) {
      const std::string text = round == 0 ? seed : Mutated(seed, random);
      testing::WriteTextFile(path, text);
      const std::string parsed = Outcome([&] { return ParseDatasetIndex(text, path.string()); });
      const std::string streamed = Outcome([&] { return ReadDatasetIndex(path); });
      EXPECT_EQ(streamed, parsed) << text;
      accepted += parsed.rfind("refused: ", 0) != 0;
    }
  }
  EXPECT_GT(accepted, seeds.size()) << "the mutations were all refused: a weak property";
}

}  // namespace
}  // namespace woc
