// Pairs of 64-bit hashes within a Hamming distance, found without comparing every pair: the
// near-duplicate search of the dataset builder (perceptual_hash.h makes the hashes).
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace woc {

// Two entries of the searched list: first < second are indices into it.
struct HammingPair {
  size_t first = 0;
  size_t second = 0;
  int distance = 0;  // Differing bits, 0..max_distance.

  bool operator==(const HammingPair& other) const {
    return first == other.first && second == other.second && distance == other.distance;
  }
};

// Every pair of `hashes` at most `max_distance` bits apart, ordered by `first`, then `second`:
// exactly what FindHammingPairsAllPairs returns. Multi-index hashing: the 64 bits are cut into
// m chunks, and two hashes within distance t differ in at most t / m bits of one chunk
// (pigeonhole), so only the hashes whose chunk lies that close to the query's are compared.
// m is chosen from the list size and t; when no m beats the all-pairs scan (large t, few
// hashes) that scan runs. Throws UsageError for a distance outside 0..64.
std::vector<HammingPair> FindHammingPairs(const std::vector<uint64_t>& hashes, int max_distance);

// How many chunks FindHammingPairs cuts the hashes into for n hashes and this distance; 0 when
// it compares all pairs instead.
int HammingIndexChunkCount(size_t n, int max_distance);

// FindHammingPairs with the chunk count given (4..64; UsageError otherwise) instead of chosen,
// for the tests (each count must give the same pairs) and benchmarks.
std::vector<HammingPair> FindHammingPairsWithChunks(const std::vector<uint64_t>& hashes,
                                                    int max_distance,
                                                    int chunk_count);

// The same by comparing all n (n - 1) / 2 pairs: the reference the index is checked against.
std::vector<HammingPair> FindHammingPairsAllPairs(const std::vector<uint64_t>& hashes,
                                                  int max_distance);

}  // namespace woc
