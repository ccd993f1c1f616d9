#include "recon/torus.h"

#include <cmath>

namespace iic {

int64_t recentring_shift(const std::vector<double>& profile) {
  const int64_t n = int64_t(profile.size());
  double s = 0, c = 0, total = 0;
  for (int64_t i = 0; i < n; ++i) {
    const double angle = 2 * M_PI * double(i) / double(n);
    s += profile[i] * std::sin(angle), c += profile[i] * std::cos(angle), total += std::abs(profile[i]);
  }
  // A uniform profile's resultant is round-off: no centre to move.
  if (!(std::hypot(s, c) > 1e-9 * total)) return 0;
  auto wrap = [&](double x) { return x - double(n) * std::round(x / double(n)); };  // the nearer way round
  auto at = [&](int64_t i) { return profile[size_t(((i % n) + n) % n)]; };
  // The mass beside the edge after a shift: the elements that land at 0 and n - 1.
  auto edge = [&](int64_t shift) { return at(-shift) + at(-shift - 1); };
  const double offset = wrap(std::atan2(s, c) * double(n) / (2 * M_PI) - double(n - 1) / 2);  // centre less middle
  // The circular mean of an object with two heavy ends further apart than
  // half the latent (a sigma's bars) lies in the gap between them the other
  // way round: its opposite is then the object's centre, and the edge it
  // leaves is the lighter.
  const double opposite = wrap(offset + double(n) / 2);
  const double chosen = edge(-std::lround(opposite)) < edge(-std::lround(offset)) ? opposite : offset;
  return std::abs(chosen) >= 1 ? -int64_t(std::lround(chosen)) : 0;
}

std::pair<int64_t, int64_t> recentring_shifts(const double* image, int n) {
  std::vector<double> rows(n, 0.0), cols(n, 0.0);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) rows[i] += image[i * n + j], cols[j] += image[i * n + j];
  return {recentring_shift(rows), recentring_shift(cols)};
}

}  // namespace iic
