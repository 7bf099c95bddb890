// Counter-based random numbers (DESIGN.md "Determinism"): every draw is a pure function of
// (seed, index, draw), so results do not depend on thread count or evaluation order.
// Mixer: SplitMix64 finaliser (Steele, Lea, Flood 2014) applied to a combined key.
#pragma once

#include <cmath>
#include <cstdint>

namespace tongs {

constexpr uint64_t Mix64(uint64_t z) {
  z += 0x9E3779B97F4A7C15ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

/// 64 random bits keyed by (seed, index, draw).
constexpr uint64_t RandomBits(uint64_t seed, uint64_t index, uint64_t draw = 0) {
  return Mix64(Mix64(Mix64(seed) ^ index) ^ (draw * 0xD1B54A32D192ED03ull));
}

/// Uniform float in [0, 1) with 24 random bits.
constexpr float RandomUniform(uint64_t seed, uint64_t index, uint64_t draw = 0) {
  return static_cast<float>(RandomBits(seed, index, draw) >> 40) * 0x1.0p-24f;
}

/// Uniform integer in [0, n) (Lemire's multiply-shift; bias < n / 2^32).
constexpr uint32_t RandomBelow(uint32_t n, uint64_t seed, uint64_t index, uint64_t draw = 0) {
  return static_cast<uint32_t>(((RandomBits(seed, index, draw) >> 32) * uint64_t{n}) >> 32);
}

/// Standard normal by Box-Muller from draws (2*draw, 2*draw+1).
inline float RandomNormal(uint64_t seed, uint64_t index, uint64_t draw = 0) {
  const double u1 = (static_cast<double>(RandomBits(seed, index, 2 * draw) >> 11) + 1.0) * 0x1.0p-53;
  const double u2 = static_cast<double>(RandomBits(seed, index, 2 * draw + 1) >> 11) * 0x1.0p-53;
  return static_cast<float>(std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2));
}

}  // namespace tongs
