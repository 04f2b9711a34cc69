// The random numbers of training (private to src/train/): doubles from raw 64-bit draws, the
// same on every platform, and one generator for each (seed, purpose, index), so that a run is
// a function of its configuration and a resumed run draws what the uninterrupted one drew.
#pragma once

#include <cmath>
#include <cstdint>
#include <numeric>
#include <random>
#include <utility>
#include <vector>

namespace gfm::training {

// What a generator is for: the second number of stream(seed, purpose, index).
enum Purpose : std::uint64_t {
  kInitialWeights = 1,  // index 0
  kPairOrder = 2,       // index: the epoch
  kAugmentation = 3,    // index: the step
  kRemeshEdge = 4,      // index: FNV-1a of the re-meshed copy's name
  kDropout = 5,         // index: the step (the seed of its dropout masks)
};

// Uniform double in [0, 1) from raw 64-bit draws (the same on every platform).
inline double uniform01(std::mt19937_64& rng) { return static_cast<double>(rng() >> 11) * (1.0 / 9007199254740992.0); }
// A standard normal draw (Box-Muller, the cosine branch).
inline double normal(std::mt19937_64& rng) {
  const double u1 = 1.0 - uniform01(rng), u2 = uniform01(rng);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
}
// A generator for (seed, purpose, index): splitmix64 of the three.
inline std::mt19937_64 stream(std::uint64_t seed, std::uint64_t purpose, std::uint64_t index) {
  std::uint64_t z = seed * 0x9e3779b97f4a7c15ull + purpose * 0xbf58476d1ce4e5b9ull + index * 0x94d049bb133111ebull;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  z ^= z >> 31;
  return std::mt19937_64(z);
}
// A uniform permutation of 0..n-1 (Fisher-Yates from the top).
inline std::vector<int> permutation(int n, std::mt19937_64& rng) {
  std::vector<int> p(static_cast<size_t>(n));
  std::iota(p.begin(), p.end(), 0);
  for (int i = n - 1; i > 0; --i) {
    const int j = static_cast<int>(rng() % static_cast<std::uint64_t>(i + 1));
    std::swap(p[static_cast<size_t>(i)], p[static_cast<size_t>(j)]);
  }
  return p;
}

}  // namespace gfm::training
