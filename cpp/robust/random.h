// The randomness of the compiled estimators: xoshiro256** (Blackman & Vigna, "Scrambled
// linear pseudorandom number generators", 2021), seeded through splitmix64 from one 64-bit
// seed the Python side draws from the caller's numpy Generator, so that a seed reproduces
// a run. Bounded integers by Lemire's multiply-shift with rejection (unbiased).
#pragma once

#include <cstdint>

namespace camgeo {

class Random {
 public:
  explicit Random(std::uint64_t seed) {
    for (std::uint64_t& word : state_) {
      seed += 0x9e3779b97f4a7c15ULL;
      std::uint64_t z = seed;
      z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
      z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
      word = z ^ (z >> 31);
    }
  }

  std::uint64_t next() {
    const std::uint64_t result = rotl(state_[1] * 5, 7) * 9;
    const std::uint64_t t = state_[1] << 17;
    state_[2] ^= state_[0];
    state_[3] ^= state_[1];
    state_[1] ^= state_[2];
    state_[0] ^= state_[3];
    state_[2] ^= t;
    state_[3] = rotl(state_[3], 45);
    return result;
  }

  // Uniform in [0, bound), bound >= 1.
  std::int64_t below(std::int64_t bound) {
    const auto range = static_cast<std::uint64_t>(bound);
    unsigned __int128 product = static_cast<unsigned __int128>(next()) * range;
    auto low = static_cast<std::uint64_t>(product);
    if (low < range) {
      const std::uint64_t floor = (0 - range) % range;
      while (low < floor) {
        product = static_cast<unsigned __int128>(next()) * range;
        low = static_cast<std::uint64_t>(product);
      }
    }
    return static_cast<std::int64_t>(product >> 64);
  }

  // A uniformly random permutation of 0..n-1 into out (Fisher-Yates).
  void permutation(std::int64_t n, std::int64_t* out) {
    for (std::int64_t i = 0; i < n; ++i) out[i] = i;
    for (std::int64_t i = n - 1; i > 0; --i) {
      const std::int64_t j = below(i + 1);
      const std::int64_t swap = out[i];
      out[i] = out[j];
      out[j] = swap;
    }
  }

 private:
  static std::uint64_t rotl(std::uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
  std::uint64_t state_[4];
};

}  // namespace camgeo
