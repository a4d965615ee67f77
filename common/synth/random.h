// Portable deterministic random numbers for the synthetic scene generator.
//
// std::mt19937_64 produces the same sequence everywhere (the standard fixes it), but the std:: distributions
// do not (libstdc++ and libc++ differ), so the distributions are implemented here. Stateless integer hashes
// serve the per-texel and per-pixel noise, which must not depend on evaluation order or thread count.
#pragma once

#include <cstdint>
#include <random>

namespace hislam {

class Random {
 public:
  explicit Random(uint64_t seed) : engine_(seed) {}

  // Uniform in [0, 1) with 53 random bits.
  double Uniform();
  // Uniform in [lo, hi).
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }
  // Uniform integer in [lo, hi] (inclusive), without modulo bias.
  int UniformInt(int lo, int hi);
  // Normal(mean, sigma) by the Box-Muller transform (one value per call).
  double Normal(double mean, double sigma);
  bool Bernoulli(double probability) { return Uniform() < probability; }

 private:
  std::mt19937_64 engine_;
};

// SplitMix64 finaliser: a bijective 64-bit mixer.
uint64_t Mix64(uint64_t x);
// Derives an independent stream seed from a master seed and a stream tag, so each generator component
// (scene, path, noise, ...) draws from its own sequence and adding draws to one does not change the others.
inline uint64_t StreamSeed(uint64_t seed, uint64_t stream) { return Mix64(Mix64(seed) ^ Mix64(stream + 1)); }

// 32-bit hash of an integer lattice point (value noise, texture cells).
inline uint32_t HashLattice(int32_t x, int32_t y, int32_t z, uint32_t seed) {
  uint32_t h = seed ^ (static_cast<uint32_t>(x) * 0x8DA6B343u) ^ (static_cast<uint32_t>(y) * 0xD8163841u) ^
               (static_cast<uint32_t>(z) * 0xCB1AB31Fu);
  h ^= h >> 16;
  h *= 0x85EBCA6Bu;
  h ^= h >> 13;
  h *= 0xC2B2AE35u;
  h ^= h >> 16;
  return h;
}

// Maps the high 24 bits of a hash to [0, 1).
inline float HashToUnit(uint32_t h) { return static_cast<float>(h >> 8) * (1.0f / 16777216.0f); }

// Standard normal value from a 64-bit key (Box-Muller on the two 32-bit halves of Mix64(key)).
double HashToNormal(uint64_t key);

}  // namespace hislam
