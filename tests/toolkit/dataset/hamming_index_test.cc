// The near-duplicate index against comparing every pair: a property test over random and
// clustered hashes at every threshold. Any difference fails with the data set, the threshold
// and the first pair that differs.
#include "woc/toolkit/dataset/hamming_index.h"

#include <gtest/gtest.h>
#include <random>
#include <sstream>
#include <string>

#include "woc/runtime/base/error.h"

namespace woc {
namespace {

std::string PairText(const std::vector<HammingPair>& pairs, size_t k) {
  if (k >= pairs.size()) return "(none: the list ends here)";
  std::ostringstream text;
  text << "(" << pairs[k].first << ", " << pairs[k].second << ", distance " << pairs[k].distance
       << ")";
  return text.str();
}

// Fails with where the index and the all-pairs scan part, not just that they do.
// Returns how many pairs the all-pairs search found.
size_t ExpectSameAsAllPairs(const std::vector<uint64_t>& hashes,
                            int max_distance,
                            const std::string& data) {
  const std::vector<HammingPair> expected = FindHammingPairsAllPairs(hashes, max_distance);
  const std::vector<HammingPair> found = FindHammingPairs(hashes, max_distance);
  if (found == expected) return expected.size();
  size_t k = 0;
  while (k < found.size() && k < expected.size() && found[k] == expected[k]) ++k;
  ADD_FAILURE() << "FindHammingPairs differs from the all-pairs search on " << data << " ("
                << hashes.size() << " hashes), distance " << max_distance << ": " << found.size()
                << " pairs instead of " << expected.size() << "; first difference at pair " << k
                << ": found " << PairText(found, k) << ", expected " << PairText(expected, k);
  return expected.size();
}

std::vector<uint64_t> RandomHashes(size_t n, std::mt19937_64& random) {
  std::vector<uint64_t> hashes(n);
  for (uint64_t& hash : hashes) hash = random();
  return hashes;
}

// Copies of a few centres, each with up to `spread` random bits flipped, some exact copies,
// shuffled among random hashes: many pairs at every small distance.
std::vector<uint64_t> ClusteredHashes(size_t n, int spread, std::mt19937_64& random) {
  std::vector<uint64_t> centres = RandomHashes(1 + n / 20, random);
  std::uniform_int_distribution<size_t> centre(0, centres.size() - 1);
  std::uniform_int_distribution<int> flips(0, spread);
  std::uniform_int_distribution<int> bit(0, 63);
  std::vector<uint64_t> hashes;
  for (size_t i = 0; i < n; ++i) {
    if (i % 5 == 4) {
      hashes.push_back(random());
      continue;
    }
    uint64_t hash = centres[centre(random)];
    for (int f = flips(random); f > 0; --f) hash ^= uint64_t{1} << bit(random);
    hashes.push_back(hash);
  }
  return hashes;
}

TEST(HammingIndexTest, FindsTheKnownPairsInOrder) {
  const std::vector<uint64_t> hashes = {0x0, 0xff, 0x1, 0x0, 0x3, ~uint64_t{0}};
  const std::vector<HammingPair> expected = {
      {0, 2, 1}, {0, 3, 0}, {0, 4, 2}, {2, 3, 1}, {2, 4, 1}, {3, 4, 2}};
  EXPECT_EQ(FindHammingPairs(hashes, 2), expected);
  EXPECT_EQ(FindHammingPairsAllPairs(hashes, 2), expected);
  EXPECT_EQ(FindHammingPairs(hashes, 64).size(), hashes.size() * (hashes.size() - 1) / 2);
  EXPECT_TRUE(FindHammingPairs({}, 6).empty());
  EXPECT_TRUE(FindHammingPairs({42}, 6).empty());
}

TEST(HammingIndexTest, RefusesDistancesOutside0To64) {
  for (const int distance : {-1, 65}) {
    try {
      FindHammingPairs({1, 2}, distance);
      ADD_FAILURE() << "distance " << distance << " was accepted";
    } catch (const UsageError& error) {
      EXPECT_NE(std::string(error.what()).find("a Hamming distance in 0..64"), std::string::npos)
          << error.what();
    }
  }
}

// Large enough lists that the index (not the all-pairs fallback) answers for small distances.
TEST(HammingIndexTest, PropertySameAsAllPairsOnRandomAndClusteredHashes) {
  size_t pairs_checked = 0;
  for (const uint64_t seed : {1u, 2u, 3u}) {
    std::mt19937_64 random(seed);
    for (const size_t n : {size_t{2}, size_t{37}, size_t{600}, size_t{3000}}) {
      const std::vector<uint64_t> uniform = RandomHashes(n, random);
      const std::vector<uint64_t> clustered = ClusteredHashes(n, 12, random);
      for (int distance = 0; distance <= 64; ++distance) {
        // Beyond 16 bits the all-pairs fallback answers and most pairs match: the smaller lists
        // cover those thresholds.
        if (n > 1000 && distance > 16 && distance != 24 && distance != 32) continue;
        const std::string tag = " seed " + std::to_string(seed);
        if ((n >= 600 && distance <= 7) || (n >= 3000 && distance <= 11)) {
          EXPECT_GT(HammingIndexChunkCount(n, distance), 0)
              << "the index, not the all-pairs scan, should answer " << n << " hashes at distance "
              << distance;
        }
        ExpectSameAsAllPairs(uniform, distance, "random hashes" + tag);
        const size_t pairs = ExpectSameAsAllPairs(clustered, distance, "clustered hashes" + tag);
        if (distance <= 12) pairs_checked += pairs;
        if (testing::Test::HasFailure()) return;  // One clear report, not thousands.
      }
    }
  }
  // The clustered data must give the comparison pairs to disagree on.
  EXPECT_GT(pairs_checked, 10000u);
}

// Chunk counts the chooser does not pick for these sizes, so that probing at a radius above 0
// (which the chosen counts use only for lists of 10k and more) is checked too. Above 21 chunks
// a chunk is 3 bits or less and its buckets hold most of the list: slow, and no new case.
TEST(HammingIndexTest, PropertySameAsAllPairsForManyChunkCounts) {
  std::mt19937_64 random(11);
  const std::vector<uint64_t> clustered = ClusteredHashes(500, 16, random);
  const std::vector<uint64_t> uniform = RandomHashes(300, random);
  for (const int chunks : {4, 5, 6, 7, 8, 9, 10, 11, 12, 16, 21}) {
    for (int distance = 0; distance <= 24; ++distance) {
      if (distance / chunks > 3) continue;  // Radius 4 and more: too many probes for a test.
      for (const auto* data : {&clustered, &uniform}) {
        const std::vector<HammingPair> expected = FindHammingPairsAllPairs(*data, distance);
        const std::vector<HammingPair> found = FindHammingPairsWithChunks(*data, distance, chunks);
        ASSERT_EQ(found.size(), expected.size())
            << (data == &clustered ? "clustered" : "random") << " hashes, " << chunks
            << " chunks, distance " << distance;
        ASSERT_TRUE(found == expected)
            << "same count, different pairs: " << chunks << " chunks, distance " << distance;
      }
    }
  }
  EXPECT_THROW(FindHammingPairsWithChunks(uniform, 6, 3), UsageError);
  EXPECT_THROW(FindHammingPairsWithChunks(uniform, 6, 65), UsageError);
}

// Hashes that agree on whole chunks but differ spread over the others: the pigeonhole bound
// is tight here, so a chunk boundary or radius off by one loses pairs.
TEST(HammingIndexTest, PropertySameAsAllPairsAtTheChunkBoundaries) {
  std::mt19937_64 random(7);
  for (int distance = 0; distance <= 16; ++distance) {
    std::vector<uint64_t> hashes;
    const uint64_t base = random();
    hashes.push_back(base);
    for (int copy = 0; copy < 800; ++copy) {
      uint64_t hash = base;
      std::uniform_int_distribution<int> bits(distance, distance + 1);
      const int flips = bits(random);
      // Flip `flips` distinct bits, spread evenly over the word.
      for (int f = 0; f < flips; ++f) {
        hash ^= uint64_t{1} << ((f * 64 / flips + static_cast<int>(random() % 3)) % 64);
      }
      hashes.push_back(hash);
    }
    // Unrelated hashes around them, so that the list is long enough for the index to answer.
    for (int other = 0; other < 2200; ++other) hashes.push_back(random());
    if (distance <= 11) {
      ASSERT_GT(HammingIndexChunkCount(hashes.size(), distance), 0) << "distance " << distance;
    }
    EXPECT_GT(ExpectSameAsAllPairs(hashes, distance, "spread flips"), 0u);
    ASSERT_FALSE(testing::Test::HasFailure());
  }
}

}  // namespace
}  // namespace woc
