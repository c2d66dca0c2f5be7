#include "woc/toolkit/dataset/hamming_index.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <string>

#include "woc/runtime/base/error.h"

namespace woc {
namespace {

constexpr int kHashBits = 64;
// At least four chunks keeps each chunk at 16 bits or fewer, so a chunk's buckets are a flat
// table of 2^16 offsets rather than a map.
constexpr int kMinChunks = 4;
// What probing a bucket (a random access) and checking a candidate in it (sequential) cost, in
// all-pairs comparisons: rough figures measured on x86-64 with 10k and 100k hashes. They only
// choose the chunk count, never the answer.
constexpr double kProbeCost = 30;
constexpr double kCandidateCost = 1;

void CheckDistance(int max_distance) {
  if (max_distance < 0 || max_distance > kHashBits) {
    throw UsageError(ExpectedFound("a Hamming distance in 0..64", std::to_string(max_distance)));
  }
}

struct Chunk {
  int shift = 0;
  int width = 0;
  uint64_t Key(uint64_t hash) const { return (hash >> shift) & ((uint64_t{1} << width) - 1); }
};

std::vector<Chunk> Chunks(int count) {
  std::vector<Chunk> chunks;
  for (int k = 0; k < count; ++k) {
    const int begin = k * kHashBits / count;
    const int end = (k + 1) * kHashBits / count;
    chunks.push_back(Chunk{begin, end - begin});
  }
  return chunks;
}

// How many values lie within `radius` bits of one value of `width` bits.
double ValuesWithin(int width, int radius) {
  double total = 0;
  double binomial = 1;  // C(width, k)
  for (int k = 0; k <= std::min(radius, width); ++k) {
    total += binomial;
    binomial = binomial * (width - k) / (k + 1);
  }
  return total;
}

// The chunk count with the least expected work per hash for uniformly random hashes (probes,
// candidates, building the tables), or 0 when comparing all pairs is expected to be cheaper.
int ChooseChunkCount(size_t n, int max_distance) {
  const double size = static_cast<double>(n);
  double best_cost = size / 2;  // All pairs: each hash is compared with half of the others.
  int best = 0;
  for (int count = kMinChunks; count <= kHashBits; ++count) {
    const int radius = max_distance / count;
    double cost = 0;
    for (const Chunk& chunk : Chunks(count)) {
      const double buckets = std::ldexp(1.0, chunk.width);
      const double probes = ValuesWithin(chunk.width, radius);
      cost += probes * (kProbeCost + kCandidateCost * size / buckets) + buckets / size + 1;
    }
    if (cost < best_cost) {
      best_cost = cost;
      best = count;
    }
  }
  return best;
}

// Calls visit(v) once for each v of `width` bits within `radius` bits of `value`, flipping
// bits from `from_bit` upwards only so that no value comes twice.
template <typename Visit>
void ForEachWithin(uint64_t value, int width, int radius, int from_bit, const Visit& visit) {
  visit(value);
  if (radius == 0) return;
  for (int bit = from_bit; bit < width; ++bit) {
    ForEachWithin(value ^ (uint64_t{1} << bit), width, radius - 1, bit + 1, visit);
  }
}

// One chunk's buckets as a counting sort: the hashes with key v are
// members[offsets[v] .. offsets[v + 1]), in ascending index order. A member carries its hash so
// that scanning a bucket reads one run of memory.
struct Member {
  size_t index = 0;
  uint64_t hash = 0;
};

struct ChunkTable {
  Chunk chunk;
  std::vector<size_t> offsets;
  std::vector<Member> members;
};

ChunkTable BuildTable(const std::vector<uint64_t>& hashes, const Chunk& chunk) {
  ChunkTable table{chunk, std::vector<size_t>((size_t{1} << chunk.width) + 1, 0), {}};
  for (const uint64_t hash : hashes) ++table.offsets[chunk.Key(hash) + 1];
  for (size_t v = 1; v < table.offsets.size(); ++v) table.offsets[v] += table.offsets[v - 1];
  table.members.resize(hashes.size());
  std::vector<size_t> next(table.offsets.begin(), table.offsets.end() - 1);
  for (size_t i = 0; i < hashes.size(); ++i) {
    table.members[next[chunk.Key(hashes[i])]++] = Member{i, hashes[i]};
  }
  return table;
}

// Whether a pair that matches in chunk `k` also lies within the radius in an earlier chunk,
// where it was found already.
bool FoundInEarlierChunk(const std::vector<ChunkTable>& tables, size_t k, uint64_t x, int radius) {
  for (size_t earlier = 0; earlier < k; ++earlier) {
    if (std::popcount(tables[earlier].chunk.Key(x)) <= radius) return true;
  }
  return false;
}

}  // namespace

std::vector<HammingPair> FindHammingPairsAllPairs(const std::vector<uint64_t>& hashes,
                                                  int max_distance) {
  CheckDistance(max_distance);
  std::vector<HammingPair> pairs;
  for (size_t i = 0; i < hashes.size(); ++i) {
    for (size_t j = i + 1; j < hashes.size(); ++j) {
      const int distance = std::popcount(hashes[i] ^ hashes[j]);
      if (distance <= max_distance) pairs.push_back({i, j, distance});
    }
  }
  return pairs;
}

int HammingIndexChunkCount(size_t n, int max_distance) {
  CheckDistance(max_distance);
  return ChooseChunkCount(n, max_distance);
}

std::vector<HammingPair> FindHammingPairs(const std::vector<uint64_t>& hashes, int max_distance) {
  const int chunk_count = HammingIndexChunkCount(hashes.size(), max_distance);
  if (chunk_count == 0) return FindHammingPairsAllPairs(hashes, max_distance);
  return FindHammingPairsWithChunks(hashes, max_distance, chunk_count);
}

std::vector<HammingPair> FindHammingPairsWithChunks(const std::vector<uint64_t>& hashes,
                                                    int max_distance,
                                                    int chunk_count) {
  CheckDistance(max_distance);
  if (chunk_count < kMinChunks || chunk_count > kHashBits) {
    throw UsageError(ExpectedFound("a chunk count in 4..64", std::to_string(chunk_count)));
  }
  const size_t n = hashes.size();
  const int radius = max_distance / chunk_count;
  std::vector<ChunkTable> tables;
  for (const Chunk& chunk : Chunks(chunk_count)) tables.push_back(BuildTable(hashes, chunk));

  std::vector<HammingPair> pairs;
  std::vector<HammingPair> found;
  for (size_t i = 0; i < n; ++i) {
    found.clear();
    for (size_t k = 0; k < tables.size(); ++k) {
      const ChunkTable& table = tables[k];
      const auto probe = [&](uint64_t key) {
        const auto begin = table.members.begin() + static_cast<ptrdiff_t>(table.offsets[key]);
        const auto end = table.members.begin() + static_cast<ptrdiff_t>(table.offsets[key + 1]);
        // Each pair is reported from its smaller index, so only later hashes are candidates.
        auto it = std::upper_bound(
            begin, end, i, [](size_t index, const Member& member) { return index < member.index; });
        for (; it != end; ++it) {
          const uint64_t x = hashes[i] ^ it->hash;
          const int distance = std::popcount(x);
          if (distance <= max_distance && !FoundInEarlierChunk(tables, k, x, radius)) {
            found.push_back({i, it->index, distance});
          }
        }
      };
      ForEachWithin(table.chunk.Key(hashes[i]), table.chunk.width, radius, 0, probe);
    }
    std::sort(found.begin(), found.end(), [](const HammingPair& a, const HammingPair& b) {
      return a.second < b.second;
    });
    pairs.insert(pairs.end(), found.begin(), found.end());
  }
  return pairs;
}

}  // namespace woc
