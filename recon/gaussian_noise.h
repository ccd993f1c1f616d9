#pragma once
// Gaussian noise as a function of (key, index) alone: counter-based, so a
// value does not depend on how the range is split over threads, and
// computed with plain float arithmetic (no libm, no fused multiply-adds),
// so every CPU and every vector width gives the same bits. The DIP's input
// noise draws half a million values a step at N = 128; LibTorch's sampler
// (a sequential Mersenne twister, libm's log, sin and cos) took 4 % of the
// step.
#include <cstdint>

namespace iic {

// The key of one draw: `seed` and the draw's number mixed (splitmix64).
uint64_t noise_key(uint64_t seed, uint64_t draw);

// out[i] = z[i] + sigma * g(key, i) for i in [begin, end), where g(key, i)
// is a standard normal variate (Box-Muller on two hashed 32-bit counters
// per pair of indices; tails to 5.8 sigma). end must be below 2^31.
void add_gaussian_noise(const float* z, float* out, int64_t begin, int64_t end, float sigma, uint64_t key);

}  // namespace iic
