#include "recon/torus.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <string>

// Prototype (reverted): the rules tried for the torus's shift, chosen by
// IIC_TORUS_RULE (docs/real-data.md, "The latent read as a torus"):
// A the circular mean; B the cut at the least mass, moved when the edge
// holds twice that; C A, moved only where it lightens the edge; F the cut
// at the least mass, then the linear centre of mass above the floor;
// G (the default, landed) A or its opposite, whichever leaves the lighter edge.

namespace iic {

namespace {

double wrap(double x, double n) { return x - n * std::round(x / n); }

double circular_offset(const std::vector<double>& p, bool* ok) {
  const double n = double(p.size());
  double s = 0, c = 0, total = 0;
  for (size_t i = 0; i < p.size(); ++i) {
    const double angle = 2 * M_PI * double(i) / n;
    s += p[i] * std::sin(angle), c += p[i] * std::cos(angle), total += std::abs(p[i]);
  }
  *ok = std::hypot(s, c) > 1e-9 * total;
  return wrap(std::atan2(s, c) * n / (2 * M_PI) - (n - 1) / 2, n);
}

int64_t rule_B(const std::vector<double>& p) {
  const int n = int(p.size());
  auto at = [&](int c) { return p[(c - 1 + n) % n] + p[c]; };
  int best = 0;
  for (int c = 1; c < n; ++c)
    if (at(c) < at(best)) best = c;
  if (!(at(0) > 2 * at(best))) return 0;
  return -int64_t(best);
}

int64_t rule_F(const std::vector<double>& profile) {
  const int64_t n = int64_t(profile.size());
  auto at = [&](int64_t i) { return profile[size_t(((i % n) + n) % n)]; };
  int64_t gap = 0;
  double least = at(-1) + at(0) + at(1);
  for (int64_t g = 1; g < n; ++g) {
    const double m = at(g - 1) + at(g) + at(g + 1);
    if (m < least) least = m, gap = g;
  }
  double floor = at(0);
  for (int64_t k = 1; k < n; ++k) floor = std::min(floor, at(k));
  double mass = 0, moment = 0;
  for (int64_t k = 0; k < n; ++k) {
    const double v = at(gap + k) - floor;
    mass += v, moment += double(k) * v;
  }
  if (!(mass > 0) || !std::isfinite(moment)) return 0;
  const double offset = wrap(double(gap) + moment / mass - double(n - 1) / 2, double(n));
  return std::abs(offset) >= 1 ? -int64_t(std::lround(offset)) : 0;
}

}  // namespace

int64_t recentring_shift(const std::vector<double>& profile) {
  static const std::string rule = std::getenv("IIC_TORUS_RULE") ? std::getenv("IIC_TORUS_RULE") : "G";
  const int64_t n = int64_t(profile.size());
  if (rule == "B") return rule_B(profile);
  if (rule == "F") return rule_F(profile);
  bool ok = false;
  const double offset = circular_offset(profile, &ok);
  if (!ok) return 0;
  auto at = [&](int64_t i) { return profile[size_t(((i % n) + n) % n)]; };
  auto edge = [&](int64_t shift) { return at(-shift) + at(-shift - 1); };
  double chosen = offset;
  if (rule == "G") {
    const double opposite = wrap(offset + double(n) / 2, double(n));
    if (edge(-std::lround(opposite)) < edge(-std::lround(offset))) chosen = opposite;
  }
  if (std::abs(chosen) < 1) return 0;
  const int64_t shift = -int64_t(std::lround(chosen));
  if (rule == "C") return edge(shift) < edge(0) ? shift : 0;
  return shift;
}

std::pair<int64_t, int64_t> recentring_shifts(const double* image, int n) {
  std::vector<double> rows(n, 0.0), cols(n, 0.0);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) rows[i] += image[i * n + j], cols[j] += image[i * n + j];
  return {recentring_shift(rows), recentring_shift(cols)};
}

}  // namespace iic
