#include "recon/gaussian_noise.h"

#include <cmath>
#include <cstring>
#include <stdexcept>

#include "net/vector_clones.h"

namespace iic {

namespace {

uint64_t splitmix64(uint64_t x) {
  x += 0x9E3779B97F4A7C15ULL;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ULL;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBULL;
  return x ^ (x >> 31);
}

// A 32-bit integer hash with full avalanche (Wellons' lowbias32): 32-bit
// multiplies, which every vector unit has.
inline uint32_t mix32(uint32_t x) {
  x ^= x >> 16;
  x *= 0x7feb352dU;
  x ^= x >> 15;
  x *= 0x846ca68bU;
  x ^= x >> 16;
  return x;
}

inline uint32_t hashed(uint32_t counter, uint32_t k1, uint32_t k2) { return mix32(mix32(counter + k1) + k2); }

inline float as_float(uint32_t u) {
  float f;
  std::memcpy(&f, &u, sizeof f);
  return f;
}

inline uint32_t as_bits(float f) {
  uint32_t u;
  std::memcpy(&u, &f, sizeof u);
  return u;
}

// ln(u) for u in [2^-24, 1]: u = m 2^e with m in [sqrt(1/2), sqrt(2)), and
// ln m = 2 atanh(s), s = (m - 1) / (m + 1), |s| <= 0.172, by its series to
// s^9 (next term below 1e-8).
inline float log_unit(float u) {
  const uint32_t bits = as_bits(u);
  float m = as_float((bits & 0x007fffffU) | 0x3f800000U);  // [1, 2)
  float e = float(int32_t(bits >> 23) - 127);
  const bool high = m > 1.41421356f;
  m = high ? m * 0.5f : m;
  e = high ? e + 1.0f : e;
  const float s = (m - 1.0f) / (m + 1.0f), s2 = s * s;
  const float series = 1.0f + s2 * (1.0f / 3 + s2 * (1.0f / 5 + s2 * (1.0f / 7 + s2 * (1.0f / 9))));
  return e * 0.693147181f + 2.0f * s * series;
}

// The pair of normal variates of pair p (indices 2p and 2p + 1):
// radius sqrt(-2 ln u1), angle uniform on the circle as a quadrant q and
// an offset t in [-pi/4, pi/4) about its centre q pi/2, whose sine and
// cosine come from their Taylor series (to t^9 and t^10: error below 1e-8).
inline void normal_pair(uint32_t p, uint32_t k1, uint32_t k2, float& g0, float& g1) {
  const uint32_t h1 = hashed(2 * p, k1, k2), h2 = hashed(2 * p + 1, k1, k2);
  const float u1 = float((h1 >> 8) + 1) * (1.0f / 16777216.0f);  // (0, 1]
  const float t = (float(h2 >> 8) * (1.0f / 16777216.0f) - 0.5f) * 1.57079633f;
  const uint32_t q = h2 & 3U;
  const float t2 = t * t;
  const float sn = t * (1.0f - t2 * (1.0f / 6 - t2 * (1.0f / 120 - t2 * (1.0f / 5040 - t2 * (1.0f / 362880)))));
  const float cs = 1.0f - t2 * (0.5f - t2 * (1.0f / 24 - t2 * (1.0f / 720 - t2 * (1.0f / 40320 - t2 * (1.0f / 3628800)))));
  // Rotated by q quarter turns: (c, s), (-s, c), (-c, -s), (s, -c).
  const bool odd = q & 1U;
  const float x = odd ? sn : cs, y = odd ? cs : sn;
  const float r = std::sqrt(-2.0f * log_unit(u1));
  g0 = ((q == 1U || q == 2U) ? -r : r) * x;
  g1 = ((q & 2U) ? -r : r) * y;
}

IIC_VECTOR_CLONES void add_pairs(const float* z, float* out, int64_t p0, int64_t p1, float sigma, uint32_t k1, uint32_t k2) {
#pragma omp simd
  for (int64_t p = p0; p < p1; ++p) {
    float g0, g1;
    normal_pair(uint32_t(p), k1, k2, g0, g1);
    out[2 * p] = z[2 * p] + sigma * g0;
    out[2 * p + 1] = z[2 * p + 1] + sigma * g1;
  }
}

}  // namespace

uint64_t noise_key(uint64_t seed, uint64_t draw) { return splitmix64(seed ^ splitmix64(draw)); }

void add_gaussian_noise(const float* z, float* out, int64_t begin, int64_t end, float sigma, uint64_t key) {
  if (begin < 0 || end > (int64_t(1) << 31) || begin > end) throw std::invalid_argument("add_gaussian_noise: indices in [0, 2^31)");
  const uint32_t k1 = uint32_t(key), k2 = uint32_t(key >> 32);
  auto one = [&](int64_t i) {  // an index whose pair is cut by the range
    float g[2];
    normal_pair(uint32_t(i / 2), k1, k2, g[0], g[1]);
    out[i] = z[i] + sigma * g[i % 2];
  };
  int64_t lo = begin, hi = end;
  if (lo < hi && lo % 2) one(lo++);
  if (lo < hi && hi % 2) one(--hi);
  add_pairs(z, out, lo / 2, hi / 2, sigma, k1, k2);
}

}  // namespace iic
