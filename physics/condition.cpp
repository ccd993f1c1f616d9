#include "physics/condition.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <limits>
#include <sstream>
#include <tuple>

#include <opencv2/imgproc.hpp>

#include "io/config.h"
#include "io/error.h"
#include "physics/autocorr.h"

namespace iic {

namespace {

// Round-off of an exact autocorrelation, relative to its largest value:
// float32 files round at ~1e-7 (is_exact_autocorrelation).
constexpr double kExactTolerance = 1e-6;

double median_of(std::vector<double> v) {
  if (v.empty()) return 0.0;
  const size_t k = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + k, v.end());
  double m = v[k];
  if (v.size() % 2 == 0) m = 0.5 * (m + *std::max_element(v.begin(), v.begin() + k));
  return m;
}

struct BackgroundStats {
  double median = 0, sigma = 0;
  size_t count = 0;  // pixels in the corner region
};

// Median and MAD-based sigma of the pixels of `a` in the corner region.
BackgroundStats background_stats(const cv::Mat& a, double radius) {
  const int cr = a.rows / 2, cc = a.cols / 2;
  std::vector<double> vals;
  for (int r = 0; r < a.rows; ++r)
    for (int c = 0; c < a.cols; ++c) {
      const double dr = double(r - cr) / std::max(1, cr), dc = double(c - cc) / std::max(1, cc);
      if (std::hypot(dr, dc) > radius) vals.push_back(a.at<double>(r, c));
    }
  if (vals.size() < 8) return {};
  const double med = median_of(vals);
  double mean = 0, sq = 0;
  for (double v : vals) mean += v, sq += v * v;
  mean /= vals.size();
  const double sd = std::sqrt(std::max(0.0, sq / vals.size() - mean * mean));
  for (auto& v : vals) v = std::abs(v - med);
  const double mad = 1.4826 * median_of(vals);
  // 8-bit data can put most background pixels on one value (MAD = 0): fall
  // back to the standard deviation then.
  return {med, mad > 0 ? mad : sd, vals.size()};
}

std::string fmt(double v) {
  std::ostringstream s;
  s.precision(4);
  s << v;
  return s.str();
}

// Robust z-score of the centre line's excess over its neighbours, against
// the same statistic for every other line. `rows`: test rows (else columns).
// Only the outer part of each line counts (|lag| > 0.8 of the half-size):
// fixed-pattern noise from the sensor's readout runs through the whole
// estimate, while a genuine ridge of the object's autocorrelation (a long
// stroke) ends inside the support.
double centre_line_z(const cv::Mat& a, bool rows) {
  const cv::Mat m = rows ? a : cv::Mat(a.t());
  const int n = m.rows, c0 = n / 2;
  if (n < 7) return 0.0;
  const int inner = int(0.8 * (m.cols / 2));
  std::vector<double> stat(n, 0.0);
  for (int r = 1; r < n - 1; ++r) {
    std::vector<double> d;
    for (int c = 0; c < m.cols; ++c)
      if (std::abs(c - m.cols / 2) > inner) d.push_back(m.at<double>(r, c) - 0.5 * (m.at<double>(r - 1, c) + m.at<double>(r + 1, c)));
    stat[r] = median_of(d);
  }
  std::vector<double> others;
  for (int r = 1; r < n - 1; ++r)
    if (std::abs(r - c0) > 1) others.push_back(stat[r]);
  const double med = median_of(others);
  for (auto& v : others) v = std::abs(v - med);
  // A floor relative to the data keeps round-off on clean input from
  // counting as a line.
  const double sig = std::max(1.4826 * median_of(others), 1e-9 * cv::norm(a, cv::NORM_INF));
  if (sig <= 0) return 0.0;
  return (stat[c0] - med) / sig;
}

void check_condition_input(const cv::Mat& input) {
  if (input.empty() || input.type() != CV_64FC1) throw InputError("condition: expected a non-empty single-channel image");
  if (input.rows < 3 || input.cols < 3)
    throw InputError("condition: autocorrelation of " + std::to_string(input.cols) + " x " + std::to_string(input.rows) +
                     " px is too small (at least 3 x 3)");
  for (int r = 0; r < input.rows; ++r)
    for (int c = 0; c < input.cols; ++c)
      if (!std::isfinite(input.at<double>(r, c))) throw InputError("condition: autocorrelation holds NaN or Inf");
}

// A real object's autocorrelation is centrosymmetric: average the two halves
// only when the data are not (round-off aside), and say by how much.
void symmetrize_step(Conditioned& out) {
  cv::Mat& a = out.autocorr;
  const cv::Mat flipped = rotate180(a);
  const double scale = cv::norm(a);
  out.report.asymmetry = scale > 0 ? cv::norm(a - flipped) / scale : 0.0;
  if (out.report.asymmetry <= 1e-12) {
    out.report.steps.push_back("already centrosymmetric: not symmetrized");
    return;
  }
  a = 0.5 * (a + flipped);
  out.report.symmetrized = true;
  out.report.steps.push_back("centrosymmetrized: A = (A(x) + A(-x)) / 2 (relative asymmetry " +
                             fmt(out.report.asymmetry) + ")");
}

// The offset is subtracted only when the data show one: the corners'
// median differs from 0 by more than three standard errors. The standard
// error of a median is 1.25 sigma / sqrt(n); neighbouring lags are
// correlated, so n counts 3 x 3 cells rather than pixels.
void background_step(Conditioned& out, const ConditionOptions& opt) {
  ConditionReport& rep = out.report;
  const BackgroundStats bg = background_stats(out.autocorr, opt.background_radius);
  rep.noise_sigma = rep.exact ? 0.0 : bg.sigma;
  if (!opt.background || rep.exact) return;
  const double standard_error = 1.2533 * bg.sigma / std::sqrt(std::max(1.0, bg.count / 9.0));
  if (!(std::abs(bg.median) > 3 * standard_error)) {
    rep.steps.push_back("no background: corner median " + fmt(bg.median) + " within 3 standard errors (" +
                        fmt(standard_error) + ") of 0, not subtracted");
    return;
  }
  out.autocorr -= bg.median;
  rep.background = bg.median;
  rep.steps.push_back("subtracted background " + fmt(bg.median) + " (median beyond radius " +
                      fmt(opt.background_radius) + ", " + fmt(std::abs(bg.median) / standard_error) +
                      " standard errors), noise sigma " + fmt(bg.sigma));
}

// The 8 neighbours of (r, q), which must not be on the border.
std::array<double, 8> neighbours(const cv::Mat& a, int r, int q) {
  std::array<double, 8> nb{};
  int k = 0;
  for (int dr = -1; dr <= 1; ++dr)
    for (int dq = -1; dq <= 1; ++dq)
      if (dr || dq) nb[k++] = a.at<double>(r + dr, q + dq);
  return nb;
}

// Median over the strongest off-centre local maxima of peak / largest
// neighbour. A sparse object (a few points) has an autocorrelation of
// isolated peaks, its zero lag among them; an extended object's peaks are
// smooth (ratio near 1). 0 when there are fewer than two such maxima.
double off_centre_peak_sharpness(const cv::Mat& a, double noise_sigma) {
  const int n = a.rows, c = n / 2;
  const double floor = std::max(10 * noise_sigma, 1e-9 * std::abs(a.at<double>(c, c)));
  std::vector<std::pair<double, double>> peaks;  // (value, sharpness)
  for (int r = 1; r < n - 1; ++r)
    for (int q = 1; q < n - 1; ++q) {
      if (std::abs(r - c) <= 1 && std::abs(q - c) <= 1) continue;
      const double v = a.at<double>(r, q);
      if (!(v > floor)) continue;
      const auto nb = neighbours(a, r, q);
      const double nmax = *std::max_element(nb.begin(), nb.end());
      if (v > nmax) peaks.push_back({v, nmax > 0 ? v / nmax : std::numeric_limits<double>::max()});
    }
  if (peaks.size() < 2) return 0.0;
  const size_t k = std::min<size_t>(peaks.size(), 16);
  std::partial_sort(peaks.begin(), peaks.begin() + k, peaks.end(), std::greater<>());
  std::vector<double> sharp;
  for (size_t i = 0; i < k; ++i) sharp.push_back(peaks[i].second);
  return median_of(sharp);
}

// The largest lag but the zero lag.
double largest_other_lag(const cv::Mat& a) {
  const int c = a.rows / 2;
  double top = -std::numeric_limits<double>::infinity();
  for (int r = 0; r < a.rows; ++r)
    for (int q = 0; q < a.cols; ++q)
      if (r != c || q != c) top = std::max(top, a.at<double>(r, q));
  return top;
}

// An object's zero lag, its sum of squares, is its autocorrelation's
// largest value (Cauchy-Schwarz), so one below another lag by the spike
// factor, where that lag stands out of the noise as a point cloud's peaks
// do, was removed. The neighbours' test misses such a zero lag where they
// are near zero too: a sparse object has few pairs of adjacent pixels.
bool removed_zero_lag(double v0, double top, double noise_sigma, const ConditionOptions& opt) {
  return top > opt.support_peak_sigma * noise_sigma && v0 < top / opt.spike_factor;
}

void zero_lag_step(Conditioned& out, const ConditionOptions& opt) {
  cv::Mat& a = out.autocorr;
  ConditionReport& rep = out.report;
  const int c = a.rows / 2;
  const auto nb = neighbours(a, c, c);
  const double v0 = a.at<double>(c, c);
  const double nmax = *std::max_element(nb.begin(), nb.end());
  const double nmin = *std::min_element(nb.begin(), nb.end());
  rep.zero_lag_original = v0;
  // Removed (below the largest other lag) before spiked: a removed zero
  // lag can still stand above neighbours near zero.
  const double top = largest_other_lag(a);
  const bool below_neighbours = nmin > 0 && v0 < nmin / opt.spike_factor;
  std::string kind = "none", why;
  if (below_neighbours || removed_zero_lag(v0, top, rep.noise_sigma, opt)) kind = "zeroed";
  else if (nmax > 0 && v0 > opt.spike_factor * nmax) kind = "spike";
  // The fill: a lower bound of the zero lag, the autocorrelation's maximum.
  // The largest neighbour where they tell (a spike; a hole in a smooth
  // object), the largest lag where only it does.
  double fill = nmax;
  if (kind == "zeroed" && !below_neighbours)
    fill = top, why = ", below the largest other lag, " + fmt(top) + ", which no object's zero lag is";
  if (kind == "spike") {
    rep.peak_sharpness = off_centre_peak_sharpness(a, rep.noise_sigma);
    if (rep.peak_sharpness > opt.spike_factor) {
      // The sum of the squares of a few points stands above its neighbours
      // like every other peak does: the object's own, kept.
      rep.zero_lag = "sparse";
      rep.steps.push_back("zero lag stands out (" + fmt(v0) + ") as the off-centre peaks do (median sharpness " +
                          fmt(rep.peak_sharpness) + "): a sparse object's, kept");
      return;
    }
  }
  if (kind == "none") return;
  a.at<double>(c, c) = fill;
  out.mask.at<double>(c, c) = 0;
  rep.zero_lag = kind;
  rep.zero_lag_filled = fill;
  rep.steps.push_back("zero lag was " + std::string(kind == "spike" ? "a spike" : "zeroed") + " (" + fmt(v0) + why +
                      "); filled with " + fmt(fill) + " and masked");
}

// Masks the band of rows c - w .. c + w (columns when `rows` is false),
// filled by linear interpolation between the rows just outside it.
void mask_centre_band(Conditioned& out, int w, bool rows) {
  cv::Mat& a = out.autocorr;
  const int n = a.rows, c = n / 2, lo = c - w - 1, hi = c + w + 1;
  auto at = [&](cv::Mat& m, int line, int q) -> double& { return rows ? m.at<double>(line, q) : m.at<double>(q, line); };
  for (int line = c - w; line <= c + w; ++line) {
    const double f = double(line - lo) / double(hi - lo);
    for (int q = 0; q < n; ++q) {
      at(a, line, q) = (1 - f) * at(a, lo, q) + f * at(a, hi, q);
      at(out.mask, line, q) = 0;
    }
  }
}

void lines_step(Conditioned& out, const ConditionOptions& opt) {
  const cv::Mat& a = out.autocorr;
  ConditionReport& rep = out.report;
  const int w = std::clamp(opt.line_halfwidth, 0, a.rows / 2 - 2);
  const std::string band = w > 0 ? " and " + std::to_string(w) + " on each side of it" : std::string();
  rep.row_z = centre_line_z(a, true);
  rep.col_z = centre_line_z(a, false);
  if (rep.row_z > opt.line_sigma) {
    rep.row_masked = true;
    mask_centre_band(out, w, true);
    rep.steps.push_back("masked the centre row" + band + " (z = " + fmt(rep.row_z) + "), filled from its neighbours");
  }
  if (rep.col_z > opt.line_sigma) {
    rep.col_masked = true;
    mask_centre_band(out, w, false);
    rep.steps.push_back("masked the centre column" + band + " (z = " + fmt(rep.col_z) + "), filled from its neighbours");
  }
}

// Half-extents (rows, cols) of the lags above `thr` in `smooth`: of the
// connected region around the zero lag, and of every other region whose
// peak exceeds `peak_thr` (a sparse object's autocorrelation is isolated
// peaks, each as much part of the support as the centre). -1: none.
struct SupportRegions {
  int centre_rows = -1, centre_cols = -1, peaks_rows = -1, peaks_cols = -1;
};
SupportRegions support_regions(const cv::Mat& smooth, double thr, double peak_thr) {
  const int n = smooth.rows, c = n / 2;
  cv::Mat labels;
  const int count = cv::connectedComponents(smooth > thr, labels, 8, CV_32S);
  std::vector<double> label_peak(count, -std::numeric_limits<double>::infinity());
  for (int r = 0; r < n; ++r)
    for (int q = 0; q < n; ++q) {
      const int l = labels.at<int>(r, q);
      label_peak[l] = std::max(label_peak[l], smooth.at<double>(r, q));
    }
  const int centre = labels.at<int>(c, c);
  SupportRegions s;
  for (int r = 0; r < n; ++r)
    for (int q = 0; q < n; ++q) {
      const int l = labels.at<int>(r, q);
      if (l == 0) continue;
      if (l == centre) s.centre_rows = std::max(s.centre_rows, std::abs(r - c)), s.centre_cols = std::max(s.centre_cols, std::abs(q - c));
      else if (label_peak[l] > peak_thr)
        s.peaks_rows = std::max(s.peaks_rows, std::abs(r - c)), s.peaks_cols = std::max(s.peaks_cols, std::abs(q - c));
    }
  return s;
}

// The lags above a threshold end short of the true support, the more so
// the lower the SNR. A stroke of length L in an object whose zero lag is A0
// gives an autocorrelation ridge along it that falls linearly, w (L - lag),
// with w L <= A0; where it crosses the threshold r A0, at lag t, w (L - t) =
// r A0 >= r w L, so L >= t / (1 - r) (equal for a lone stroke). So the
// region around the zero lag (r = threshold / its smoothed centre, < 1
// there) is widened by 1 / (1 - r), capped at the input's half-size, when
// it is the whole support; where isolated peaks count too, they give the
// extent, where they are, and nothing is widened. At
// high SNR (r small) this changes little; uncorrected, the short exposures
// of the real series gave half the long exposures' extent at SNR 8 and a
// few pixels at SNR 2: a latent too small for the object.
std::pair<int, int> widened_half_extent(const SupportRegions& s, double r, int cap, ConditionReport& rep) {
  int hr = std::max(0, s.peaks_rows), hc = std::max(0, s.peaks_cols);
  if (s.centre_rows < 0) return {hr, hc};
  // Isolated peaks: a sparse or fragmented object, its extent that of the
  // outermost peaks, and the region around the zero lag no stroke's ridge
  // (for a point cloud, the zero lag's blob alone).
  if (s.peaks_rows >= 0) return {std::max(hr, s.centre_rows), std::max(hc, s.centre_cols)};
  rep.support_threshold_ratio = r;
  auto widen = [&](int h) { return std::min(cap, int(std::lround(h / (1 - r)))); };  // lags are whole
  const int wr = widen(s.centre_rows), wc = widen(s.centre_cols);
  if (wr != s.centre_rows || wc != s.centre_cols)
    rep.steps.push_back("support: the region around the zero lag spans " + std::to_string(s.centre_cols) + " x " +
                        std::to_string(s.centre_rows) + " lags above the threshold, widened by 1 / (1 - " + fmt(r) +
                        ") for the tail below it to " + std::to_string(wc) + " x " + std::to_string(wr));
  return {std::max(hr, wr), std::max(hc, wc)};
}

void support_step(Conditioned& out, const ConditionOptions& opt) {
  cv::Mat& a = out.autocorr;
  ConditionReport& rep = out.report;
  const int n = a.rows, c = n / 2;
  cv::Mat smooth;
  cv::GaussianBlur(a, smooth, cv::Size(5, 5), 1.0, 1.0, cv::BORDER_REFLECT);
  const double sig_s = background_stats(smooth, opt.background_radius).sigma;
  const double peak = smooth.at<double>(c, c);
  double thr = std::max(opt.support_sigma * sig_s, 1e-3 * std::abs(peak));
  double peak_thr = std::max(opt.support_peak_sigma * sig_s, 1e-3 * std::abs(peak));
  // Exact: every lag above round-off is the object's (a faint far glint
  // too), and the unsmoothed lags say where.
  if (rep.exact) thr = peak_thr = kExactTolerance * std::abs(a.at<double>(c, c));
  const SupportRegions regions = support_regions(rep.exact ? cv::Mat(cv::abs(a)) : smooth, thr, peak_thr);
  int hr, hc;
  if (regions.centre_rows < 0 && regions.peaks_rows < 0) {
    // Nothing above the threshold: the object's extent cannot be seen.
    hr = hc = c;
    rep.steps.push_back("support: no lag stands above the threshold (" + fmt(thr) + ", the smoothed zero lag " +
                        fmt(peak) + "): the extent cannot be seen; the whole input kept");
  } else if (rep.exact) {
    hr = std::max(regions.centre_rows, regions.peaks_rows), hc = std::max(regions.centre_cols, regions.peaks_cols);
  } else {
    std::tie(hr, hc) = widened_half_extent(regions, thr / peak, c, rep);
  }
  hr += opt.support_margin, hc += opt.support_margin;
  rep.support_half_rows = std::min(hr, c);
  rep.support_half_cols = std::min(hc, c);
  rep.object_extent_rows = rep.support_half_rows + 1;
  rep.object_extent_cols = rep.support_half_cols + 1;
  int N = std::max({int(std::ceil(opt.support_slack * std::max(rep.object_extent_rows, rep.object_extent_cols))),
                    opt.min_latent});
  N = std::min(N, c + 1);
  rep.latent_size = N;
  if (2 * N - 1 >= n) {
    rep.steps.push_back("support fills the input; no crop (latent " + std::to_string(N) + ")");
    return;
  }
  const cv::Rect box(c - (N - 1), c - (N - 1), 2 * N - 1, 2 * N - 1);
  a = a(box).clone();
  out.mask = out.mask(box).clone();
  rep.steps.push_back("support: half-extent " + std::to_string(rep.support_half_cols) + " x " +
                      std::to_string(rep.support_half_rows) + " lags (threshold " + fmt(thr) + "); cropped to " +
                      std::to_string(2 * N - 1) + " x " + std::to_string(2 * N - 1) + " (latent " + std::to_string(N) +
                      ")");
}

// An exact autocorrelation has no defect to find, and every test for one
// would take an unusual object (sparse, bright, with faint far glints) for
// a defect. Exact: noise-free, whole, no offset (is_exact_autocorrelation),
// and no pedestal under its spectrum beyond 1 % of its zero lag (a spike
// added to the zero lag is one; a genuine object's spectrum comes near 0),
// or else a sparse object's (whose few unequal points carry one).
void exactness_step(Conditioned& out, const ConditionOptions& opt) {
  const cv::Mat& a = out.autocorr;
  ConditionReport& rep = out.report;
  double pedestal = 0;
  if (!is_exact_autocorrelation(a, kExactTolerance, &pedestal)) return;
  const int c = a.rows / 2;
  const double zero_lag = a.at<double>(c, c);
  const bool sparse = off_centre_peak_sharpness(a, 0) > opt.spike_factor;
  if (pedestal > 0.01 * zero_lag && !sparse) {
    rep.steps.push_back("noise-free, but its spectrum stands on a pedestal of " + fmt(pedestal) + " (" +
                        fmt(100 * pedestal / zero_lag) + " % of the zero lag): a spike, checked below");
    return;
  }
  rep.exact = true;
  rep.steps.push_back("exact autocorrelation (power spectrum >= 0 and an outer lag 0, to round-off): no noise, offset, "
                      "spike or line to remove; kept as it is");
}

void spectrum_floor_step(Conditioned& out, const ConditionOptions& opt) {
  ConditionReport& rep = out.report;
  FlooredSpectrum f = floor_power_spectrum(out.autocorr, opt.spectrum_floor);
  rep.spectrum_sigma = f.sigma, rep.spectrum_floor = f.floor, rep.spectrum_zeroed = f.zeroed_fraction;
  if (f.floor <= 0) {
    rep.steps.push_back("power spectrum has no negative frequencies: no floor");
    return;
  }
  out.autocorr = f.autocorr;
  rep.steps.push_back("power spectrum floored at " + fmt(f.floor) + " (" + fmt(opt.spectrum_floor) +
                      " x its noise sigma " + fmt(f.sigma) + "): " + fmt(100 * f.zeroed_fraction) +
                      "% of the frequencies set to 0");
}

}  // namespace

std::vector<KeyDoc> ConditionOptions::describe(const ConditionOptions& d) {
  return {
      {"check_input", "bool", default_text(d.check_input), "refuse an input not shaped like an autocorrelation (asymmetric beyond its noise, or its maximum far from the zero lag)"},
      {"symmetrize", "bool", default_text(d.symmetrize), "average A(x) and A(-x) when the input is measurably asymmetric"},
      {"background", "bool", default_text(d.background), "subtract the corners' median offset when it is significant"},
      {"background_radius", "number", default_text(d.background_radius), "lags beyond this fraction of the half-size are background"},
      {"zero_lag", "bool", default_text(d.zero_lag), "fill and mask a spiked or zeroed centre (kept when the object is sparse)"},
      {"spike_factor", "number", default_text(d.spike_factor), "centre above factor x its neighbours (or below 1/factor of them, or of the largest lag where that stands out of the noise): a spike (a hole)"},
      {"lines", "bool", default_text(d.lines), "mask a fixed-pattern bright centre row or column"},
      {"line_sigma", "number", default_text(d.line_sigma), "robust z-score above which a centre line is an artifact"},
      {"line_halfwidth", "int", default_text(d.line_halfwidth), "lags masked on each side of a detected centre line, besides it"},
      {"support", "bool", default_text(d.support), "estimate the support and crop to 2N-1 (sets the latent size)"},
      {"support_sigma", "number", default_text(d.support_sigma), "support threshold, in noise sigmas"},
      {"support_peak_sigma", "number", default_text(d.support_peak_sigma), "an isolated region counts when its peak exceeds this many sigmas (>= support_sigma)"},
      {"support_margin", "int", default_text(d.support_margin), "pixels added to the support half-extent"},
      {"support_slack", "number", default_text(d.support_slack), "latent N = slack x the estimated object extent (>= 1)"},
      {"min_latent", "int", default_text(d.min_latent), "never crop below a (2 min_latent - 1) autocorrelation"},
      {"spectrum_floor", "number", default_text(d.spectrum_floor), "last: the power spectrum less this many noise sigmas, clipped at 0 (0: off)"},
  };
}

const std::vector<KeyDoc>& ConditionOptions::reference() {
  static const std::vector<KeyDoc> k = describe(ConditionOptions{});
  return k;
}

const std::vector<std::string>& ConditionOptions::keys() {
  static const std::vector<std::string> k = key_names(reference());
  return k;
}

ConditionOptions condition_options_from_config(const ConfigSection& s) {
  s.check_keys(ConditionOptions::keys());
  ConditionOptions o;
  o.check_input = s.get_bool("check_input", o.check_input);
  o.symmetrize = s.get_bool("symmetrize", o.symmetrize);
  o.background = s.get_bool("background", o.background);
  o.background_radius = s.get_double("background_radius", o.background_radius);
  o.zero_lag = s.get_bool("zero_lag", o.zero_lag);
  o.spike_factor = s.get_double("spike_factor", o.spike_factor);
  o.lines = s.get_bool("lines", o.lines);
  o.line_sigma = s.get_double("line_sigma", o.line_sigma);
  o.line_halfwidth = s.get_int32("line_halfwidth", o.line_halfwidth);
  o.support = s.get_bool("support", o.support);
  o.support_sigma = s.get_double("support_sigma", o.support_sigma);
  o.support_peak_sigma = s.get_double("support_peak_sigma", o.support_peak_sigma);
  o.support_margin = s.get_int32("support_margin", o.support_margin);
  o.min_latent = s.get_int32("min_latent", o.min_latent);
  o.support_slack = s.get_double("support_slack", o.support_slack);
  o.spectrum_floor = s.get_double("spectrum_floor", o.spectrum_floor);
  if (!(o.spectrum_floor >= 0 && o.spectrum_floor <= 100)) s.fail("spectrum_floor", "noise sigmas in [0, 100] (0: off)");
  if (o.support_slack < 1) s.fail("support_slack", "a factor >= 1");
  if (o.background_radius <= 0 || o.background_radius >= 1.414) s.fail("background_radius", "a number in (0, 1.414)");
  if (o.spike_factor <= 1) s.fail("spike_factor", "a number > 1");
  if (!(o.support_peak_sigma >= o.support_sigma)) s.fail("support_peak_sigma", "a number >= support_sigma");
  if (o.support_margin < 0) s.fail("support_margin", "an integer >= 0");
  if (o.line_halfwidth < 0 || o.line_halfwidth > 16) s.fail("line_halfwidth", "an integer in [0, 16]");
  if (o.min_latent < 2) s.fail("min_latent", "an integer >= 2");
  return o;
}

std::string not_an_autocorrelation(const cv::Mat& input, const ConditionOptions& opt) {
  check_condition_input(input);
  const cv::Mat a = centered_odd_square(input);
  const cv::Mat b = a - background_stats(a, opt.background_radius).median;
  // An autocorrelation's zero lag stands above its far lags: an input
  // with nothing above its corners' median (a constant or all-zero image)
  // holds nothing to retrieve.
  double top_above_background;
  cv::minMaxLoc(b, nullptr, &top_above_background);
  if (!(top_above_background > 0))
    return "nothing in it stands above its background (the median beyond " + fmt(opt.background_radius) +
           " of the half-size): a constant image holds no object";
  const cv::Mat flipped = rotate180(b);
  const double sym = cv::norm(b + flipped), anti = cv::norm(b - flipped);
  // An estimate holds as many lags each way (the front end's are square); a
  // far from square input is two panels side by side, unless it is an
  // elongated object's computed autocorrelation (iic simulate's
  // autocorr_true.tiff: as long as the object each way, and centrosymmetric
  // to float32 round-off), which padding to a square keeps exact.
  const bool far_from_square = std::max(input.rows, input.cols) >= 1.5 * std::min(input.rows, input.cols);
  if (far_from_square && !(anti <= 1e-5 * sym))
    return std::to_string(input.cols) + " x " + std::to_string(input.rows) +
           " px is far from square and not an elongated object's computed autocorrelation (not centrosymmetric to "
           "round-off)";
  // A: the antisymmetric part of an estimate is its noise's (none at all
  // for one computed from a power spectrum), the symmetric part twice the
  // autocorrelation plus as much noise: it is the larger unless the noise's
  // energy exceeds the autocorrelation's.
  if (anti > 0.5 * sym)
    return "not centrosymmetric: its antisymmetric part is " + fmt(sym > 0 ? anti / sym : HUGE_VAL) +
           " x its symmetric part (an estimate's is its noise's)";
  // B: an autocorrelation's peaks come in pairs, at lags x and -x; the
  // brightest lag (smoothed) must have its twin, to within the noise.
  cv::Mat smooth;
  cv::GaussianBlur(b, smooth, cv::Size(5, 5), 1.0, 1.0, cv::BORDER_REFLECT);
  const double sig_s = background_stats(smooth, opt.background_radius).sigma;
  cv::Point at;
  double top;
  cv::minMaxLoc(smooth, nullptr, &top, nullptr, &at);
  const int c = a.rows / 2;
  const double twin = smooth.at<double>(2 * c - at.y, 2 * c - at.x);
  const double gap = top - twin;
  if (gap > 5 * std::sqrt(2.0) * sig_s && gap > 0.1 * std::abs(top)) {
    std::ostringstream why;
    why << "its brightest lag, (" << at.x - c << ", " << at.y - c << "), has no twin at (" << c - at.x << ", "
        << c - at.y << ") (" << fmt(twin) << " against " << fmt(top) << ")";
    return why.str();
  }
  return "";
}

void require_autocorrelation(const cv::Mat& a, const std::string& what, const ConditionOptions& opt,
                             const std::string& go_on) {
  if (!opt.check_input) return;
  const std::string why = not_an_autocorrelation(a, opt);
  if (why.empty()) return;
  std::string hint = "; an autocorrelation is centrosymmetric with its maximum at the zero lag";
  if (a.cols == 2 * a.rows || a.rows == 2 * a.cols)
    hint += " (two panels side by side: the Metzler PNGs need --roi 0,0,127,127)";
  throw InputError(what + ": not an autocorrelation: " + why + hint + "; " + go_on);
}

Conditioned condition_autocorr(const cv::Mat& input, const ConditionOptions& opt) {
  check_condition_input(input);
  Conditioned out;
  ConditionReport& rep = out.report;
  rep.input_rows = input.rows, rep.input_cols = input.cols;
  // Make it odd and square around the zero lag (rows/2, cols/2).
  out.autocorr = centered_odd_square(input);
  if (out.autocorr.size() != input.size())
    rep.steps.push_back("cropped to " + std::to_string(out.autocorr.cols) + " x " + std::to_string(out.autocorr.rows) +
                        " (odd, square, centred)");
  out.mask = cv::Mat::ones(out.autocorr.size(), CV_64F);
  if (opt.symmetrize) symmetrize_step(out);
  exactness_step(out, opt);
  background_step(out, opt);
  if (opt.zero_lag && !rep.exact) zero_lag_step(out, opt);
  if (opt.lines && out.autocorr.rows >= 7 && !rep.exact) lines_step(out, opt);
  if (opt.support) support_step(out, opt);
  else rep.latent_size = out.autocorr.rows / 2 + 1;
  if (opt.spectrum_floor > 0 && !rep.exact) spectrum_floor_step(out, opt);
  const cv::Mat& a = out.autocorr;
  rep.peak = a.at<double>(a.rows / 2, a.cols / 2);
  rep.snr = rep.noise_sigma > 0 ? rep.peak / rep.noise_sigma : 0.0;
  // An autocorrelation's zero lag is its largest value: where even it is
  // not three noise sigmas above zero, nothing in the estimate is.
  if (rep.noise_sigma > 0 && rep.snr < kLowSnr)
    rep.steps.push_back("SNR " + fmt(rep.snr) + " (the zero lag over the noise sigma) is below " + fmt(kLowSnr) +
                        ": not even the brightest lag stands out of the noise; no reconstruction from this "
                        "estimate can be trusted");
  return out;
}

}  // namespace iic
