#include "recon/hio.h"

#include <atomic>
#include <chrono>
#include <cmath>
#include <exception>
#include <functional>
#include <limits>
#include <mutex>
#include <random>
#include <sstream>
#include <thread>

#include <opencv2/imgproc.hpp>

#include "io/config.h"
#include "io/error.h"
#include "io/interrupt.h"
#include "io/progress.h"
#include "physics/autocorr.h"
#include "physics/fftw_plan.h"
#include "recon/metrics.h"

namespace iic {

std::vector<KeyDoc> HioOptions::describe(const HioOptions& d) {
  return {
      {"size", "int", default_text(d.size), "latent N (0: (M+1)/2 for an M x M autocorrelation)"},
      {"iterations", "int", default_text(d.iterations), "HIO iterations per start"},
      {"er_iterations", "int", default_text(d.er_iterations), "error-reduction iterations that finish each start"},
      {"beta", "number", default_text(d.beta), "HIO feedback"},
      {"starts", "int", default_text(d.starts), "random starts; the lowest final Fourier error wins"},
      {"seed", "int", default_text(d.seed), "seeds the random starts"},
      {"support", "string", default_text(d.support), "box (support_rows x support_cols, else N x N) or autocorr (half the thresholded autocorrelation)"},
      {"support_threshold", "number", default_text(d.support_threshold), "fraction of the peak, for support: autocorr (plus a 2-pixel margin)"},
      {"shrinkwrap", "bool", default_text(d.shrinkwrap), "refine the support from the blurred estimate"},
      {"shrinkwrap_every", "int", default_text(d.shrinkwrap_every), "iterations between shrink-wrap updates"},
      {"shrinkwrap_sigma", "number", default_text(d.shrinkwrap_sigma), "blur (px) of the shrink-wrap estimate"},
      {"shrinkwrap_threshold", "number", default_text(d.shrinkwrap_threshold), "fraction of the blurred peak kept as support"},
      {"trace_every", "int", default_text(d.trace_every), "data (and image) error recorded every so many iterations"},
      {"threads", "int", default_text(d.threads), "starts run in parallel on this many threads (0: all cores; `--threads`)"},
      {"fft_plan", "string", default_text(d.fft_plan), "measure (wisdom-cached, faster) or estimate"},
      {"support_rows", "int", default_text(d.support_rows), "support box rows (0: N; set from the conditioned support by default)"},
      {"support_cols", "int", default_text(d.support_cols), "support box columns (0: N)"},
      {"noise_floor", "number", default_text(d.noise_floor), "enforce sqrt(max(0, S - k sigma)), sigma the spectrum's noise level (0: no floor)"},
  };
}

const std::vector<KeyDoc>& HioOptions::reference() {
  static const std::vector<KeyDoc> k = describe(HioOptions{});
  return k;
}

const std::vector<std::string>& HioOptions::keys() {
  static const std::vector<std::string> k = key_names(reference());
  return k;
}

HioOptions hio_options_from_config(const ConfigSection& s) {
  s.check_keys(HioOptions::keys());
  HioOptions o;
  o.size = s.get_int32("size", o.size);
  o.iterations = s.get_int32("iterations", o.iterations);
  o.er_iterations = s.get_int32("er_iterations", o.er_iterations);
  o.beta = s.get_double("beta", o.beta);
  o.starts = s.get_int32("starts", o.starts);
  o.seed = uint64_t(s.get_int("seed", long(o.seed)));
  o.support = s.get_string("support", o.support);
  o.support_threshold = s.get_double("support_threshold", o.support_threshold);
  o.shrinkwrap = s.get_bool("shrinkwrap", o.shrinkwrap);
  o.shrinkwrap_every = s.get_int32("shrinkwrap_every", o.shrinkwrap_every);
  o.shrinkwrap_sigma = s.get_double("shrinkwrap_sigma", o.shrinkwrap_sigma);
  o.shrinkwrap_threshold = s.get_double("shrinkwrap_threshold", o.shrinkwrap_threshold);
  o.trace_every = s.get_int32("trace_every", o.trace_every);
  o.threads = s.get_int32("threads", o.threads);
  o.support_rows = s.get_int32("support_rows", o.support_rows);
  o.support_cols = s.get_int32("support_cols", o.support_cols);
  o.fft_plan = s.get_string("fft_plan", o.fft_plan);
  o.noise_floor = s.get_double("noise_floor", o.noise_floor);
  return o;
}

void HioOptions::validate(int M) const {
  auto bad = [](const std::string& k, const std::string& m) { throw InputError("hio." + k + ": " + m); };
  if (size < 0) bad("size", "must be >= 0 (0 = automatic)");
  const int N = size > 0 ? size : (M + 1) / 2;
  if (2 * N - 1 > M) bad("size", "latent " + std::to_string(N) + " needs a " + std::to_string(2 * N - 1) + " x " +
                                     std::to_string(2 * N - 1) + " autocorrelation; this one is " + std::to_string(M));
  if (iterations < 0 || er_iterations < 0) bad("iterations", "must be >= 0");
  require_trace_fits((double(iterations) + er_iterations) * std::max(starts, 1), "hio.iterations");
  if (!(noise_floor >= 0) || noise_floor > 100) bad("noise_floor", "must be in [0, 100] (noise standard deviations)");
  if (!(beta > 0) || beta > 2) bad("beta", "must be in (0, 2]");
  if (starts < 1) bad("starts", "must be >= 1");
  if (support != "box" && support != "autocorr") bad("support", "expected box or autocorr, got '" + support + "'");
  if (!(support_threshold > 0 && support_threshold < 1)) bad("support_threshold", "must be in (0, 1)");
  if (shrinkwrap_every < 1) bad("shrinkwrap_every", "must be >= 1");
  if (trace_every < 1) bad("trace_every", "must be >= 1");
  if (threads < 0) bad("threads", "must be >= 0 (0 = all cores)");
  if (support_rows < 0 || support_rows > N) bad("support_rows", "must be in [0, " + std::to_string(N) + "] (0 = N)");
  if (support_cols < 0 || support_cols > N) bad("support_cols", "must be in [0, " + std::to_string(N) + "] (0 = N)");
  if (fft_plan != "measure" && fft_plan != "estimate") bad("fft_plan", "expected measure or estimate, got '" + fft_plan + "'");
}

std::string HioSummary::brief_report() const {
  std::ostringstream s;
  s << "HIO: " << iterations << " iterations in all on " << threads << " thread(s); best start " << best_start << ", Fourier error " << fourier_error;
  if (floor > 0) s << " (power spectrum floored at " << floor << ")";
  s << ", " << seconds << " s; " << termination;
  return s.str();
}

namespace {

// The Fourier magnitudes HIO enforces from a measured power spectrum S:
// sqrt(max(0, S - floor)).
void magnitudes_from_spectrum(const std::vector<double>& S, double floor, std::vector<double>& mag) {
  mag.resize(S.size());
  for (size_t i = 0; i < S.size(); ++i) mag[i] = std::sqrt(std::max(0.0, S[i] - floor));
}

// Fourier-magnitude projection on the half spectrum: |G| <- mag with the
// phase kept; `inv_n` folds the inverse transform's 1/n into the same pass.
// Returns sum (|G| - mag)^2. Branch-free so the compiler vectorises it.
double project_fourier(fftw_complex* G, const double* mag, double inv_n, size_t nh) {
  double fe = 0;
  double* z = &G[0][0];
#pragma omp simd reduction(+ : fe)
  for (size_t i = 0; i < nh; ++i) {
    const double re = z[2 * i], im = z[2 * i + 1];
    const double a = std::sqrt(re * re + im * im);
    const double d = a - mag[i];
    fe += d * d;
    const bool ok = a > 1e-300;  // a zero coefficient gets the magnitude with phase 0
    const double f = mag[i] * inv_n / (ok ? a : 1.0);
    z[2 * i] = ok ? re * f : mag[i] * inv_n;
    z[2 * i + 1] = ok ? im * f : 0.0;
  }
  return fe;
}

// Object-domain step: keep gp where it is on the support and non-negative;
// elsewhere HIO feeds back g - beta * gp, error reduction sets 0.
void object_step(double* g, const double* gp, const double* support, double beta, bool hio, size_t n) {
  if (hio) {
#pragma omp simd
    for (size_t i = 0; i < n; ++i) {
      const double v = gp[i];
      const double feedback = g[i] - beta * v;
      g[i] = ((support[i] > 0) & (v >= 0)) ? v : feedback;
    }
  } else {
#pragma omp simd
    for (size_t i = 0; i < n; ++i) {
      const double v = gp[i];
      g[i] = ((support[i] > 0) & (v >= 0)) ? v : 0.0;
    }
  }
}

}  // namespace

cv::Mat support_from_image(const cv::Mat& image, double fraction, int grow) {
  double peak = 0;
  cv::minMaxLoc(image, nullptr, &peak);
  cv::Mat on = image > fraction * peak;
  if (grow > 0) cv::dilate(on, on, cv::getStructuringElement(cv::MORPH_RECT, cv::Size(2 * grow + 1, 2 * grow + 1)));
  return on;
}

cv::Mat locator_support(const cv::Mat& autocorr, const cv::Mat& image, double ac_fraction, double core_fraction) {
  const int N = image.rows;
  if (image.cols != N || autocorr.rows != 2 * N - 1 || autocorr.cols != 2 * N - 1)
    throw InputError("locator_support: expected an N x N image and a (2N-1) x (2N-1) autocorrelation");
  double ac_peak = 0, image_peak = 0;
  cv::minMaxLoc(autocorr, nullptr, &ac_peak);
  cv::minMaxLoc(image, nullptr, &image_peak);
  cv::Mat lags = autocorr > ac_fraction * ac_peak;
  cv::dilate(lags, lags, cv::getStructuringElement(cv::MORPH_RECT, cv::Size(3, 3)));
  cv::Mat on(N, N, CV_8U, cv::Scalar(255));
  if (!(image_peak > 0)) return on;
  for (int yr = 0; yr < N; ++yr)
    for (int yc = 0; yc < N; ++yc) {
      if (!(image.at<double>(yr, yc) > core_fraction * image_peak)) continue;
      for (int r = 0; r < N; ++r) {
        const uchar* lag_row = lags.ptr<uchar>(r - yr + N - 1) + (N - 1 - yc);
        uchar* out = on.ptr<uchar>(r);
        for (int c = 0; c < N; ++c) out[c] &= lag_row[c];
      }
    }
  return on;
}

namespace {

// Masked lags start from their unmasked neighbours (nearest along the row
// and the column, averaged) and are refined from the iterate later.
cv::Mat fill_masked_lags(const cv::Mat& ac, const cv::Mat& w) {
  cv::Mat filled = ac.clone();
  for (int r = 0; r < ac.rows; ++r)
    for (int q = 0; q < ac.cols; ++q) {
      if (w.at<double>(r, q) != 0) continue;
      double sum_v = 0;
      int cnt = 0;
      for (auto [dr, dq] : {std::pair{1, 0}, {-1, 0}, {0, 1}, {0, -1}})
        for (int k = 1; k < ac.rows; ++k) {
          const int rr = r + k * dr, qq = q + k * dq;
          if (rr < 0 || qq < 0 || rr >= ac.rows || qq >= ac.cols) break;
          if (w.at<double>(rr, qq) != 0) {
            sum_v += ac.at<double>(rr, qq), ++cnt;
            break;
          }
        }
      filled.at<double>(r, q) = cnt ? sum_v / cnt : 0.0;
    }
  return filled;
}

// What every start shares, read-only: the measurement on the latent's
// 2N-1 grid, its power spectrum and enforced magnitudes, the support, and
// the transforms (FFTW's new-array execute is thread-safe).
struct HioProblem {
  int N = 0, P = 0, Ph = 0;  // latent, transform grid (>= 2N), its half spectrum's columns
  size_t n = 0, nh = 0;      // P x P and P x Ph
  cv::Mat ac, w;             // measured autocorrelation and mask (empty: all measured)
  bool masked = false;
  double acmax = 0;
  cv::Mat ac_start;                   // ac with masked lags filled in
  std::vector<double> mhat0, mag0;    // its power spectrum, and the magnitudes HIO enforces
  double spectrum_sigma = 0, floor = 0, mag_norm = 0;
  std::vector<double> support0;       // 1 on the support, 0 off it (P x P)
  cv::Mat start;                      // the starting image (empty: random starts)
  long per_start = 0;                 // iterations per start, HIO then error reduction
  const FftPlan2D* fwd = nullptr;
  const FftPlan2D* inv = nullptr;
};

// The measured power spectrum, its noise level and the magnitudes HIO
// enforces: sqrt(max(0, S - noise_floor * sigma)).
void measure_magnitudes(HioProblem& p, const HioOptions& opt) {
  {
    RealBuffer buf(p.n);
    ComplexBuffer spec(p.nh);
    autocorr_power_spectrum(p.ac_start, *p.fwd, buf, spec, p.mhat0);
  }
  p.spectrum_sigma = power_spectrum_noise_sigma(p.mhat0.data(), p.mhat0.size());
  p.floor = opt.noise_floor * p.spectrum_sigma;
  magnitudes_from_spectrum(p.mhat0, p.floor, p.mag0);
  double mag_norm = 0;
  for (size_t i = 0; i < p.nh; ++i) mag_norm += p.mag0[i] * p.mag0[i];
  p.mag_norm = std::sqrt(mag_norm);
  if (p.floor > 0 && !(p.mag_norm > 0))
    throw InputError("hio: every frequency of the power spectrum is below the noise floor (" +
                     std::to_string(opt.noise_floor) + " x its noise sigma " + std::to_string(p.spectrum_sigma) +
                     "): nothing above the noise to retrieve (hio.noise_floor: 0 imposes the noisy magnitudes)");
}

// Support: a box at the origin (N x N, or support_rows x support_cols), or
// half the thresholded autocorrelation's extent.
void box_support(HioProblem& p, const HioOptions& opt) {
  int sup_n = p.N;
  if (opt.support == "autocorr") {
    int h = 0;
    const int c = p.ac.rows / 2;
    for (int r = 0; r < p.ac.rows; ++r)
      for (int q = 0; q < p.ac.cols; ++q)
        if (p.ac.at<double>(r, q) > opt.support_threshold * p.acmax) h = std::max({h, std::abs(r - c), std::abs(q - c)});
    sup_n = std::clamp(h + 1 + 2, 1, p.N);  // faint tails fall under any threshold: a margin
  }
  const int sup_r = std::min(sup_n, opt.support_rows > 0 ? opt.support_rows : p.N);
  const int sup_c = std::min(sup_n, opt.support_cols > 0 ? opt.support_cols : p.N);
  p.support0.assign(p.n, 0.0);
  for (int r = 0; r < sup_r; ++r)
    for (int q = 0; q < sup_c; ++q) p.support0[size_t(r) * p.P + q] = 1.0;
}

// From a starting image: on its support (given, or what the image
// suggests), within the box.
void restrict_to_start(HioProblem& p, const cv::Mat& start, const cv::Mat& start_support) {
  const int N = p.N;
  if (start.type() != CV_64FC1 || start.rows != N || start.cols != N)
    throw InputError("hio: the starting image must be " + std::to_string(N) + " x " + std::to_string(N) + " (double)");
  double smax = 0;
  cv::minMaxLoc(start, nullptr, &smax);
  if (!(smax > 0) || !cv::checkRange(start)) throw InputError("hio: the starting image has no finite positive value");
  if (!start_support.empty() && (start_support.type() != CV_8UC1 || start_support.size() != start.size()))
    throw InputError("hio: the starting support must be an 8-bit mask of the starting image's size");
  const cv::Mat on = start_support.empty() ? support_from_image(start) : start_support;
  for (int r = 0; r < N; ++r)
    for (int q = 0; q < N; ++q)
      if (!on.at<uchar>(r, q)) p.support0[size_t(r) * p.P + q] = 0.0;
  p.start = start;
}

HioProblem make_problem(const cv::Mat& ac_in, const HioOptions& opt, const cv::Mat& mask, const cv::Mat& start,
                        const cv::Mat& start_support) {
  HioProblem p;
  const int M = ac_in.rows;
  p.N = opt.size > 0 ? opt.size : (M + 1) / 2;
  p.ac = crop_center(ac_in, 2 * p.N - 1, 2 * p.N - 1);
  p.w = mask.empty() ? cv::Mat() : crop_center(mask, 2 * p.N - 1, 2 * p.N - 1);
  p.masked = !p.w.empty() && cv::countNonZero(p.w == 0) > 0;
  cv::minMaxLoc(p.ac, nullptr, &p.acmax);
  if (!(p.acmax > 0)) throw InputError("hio: the autocorrelation has no positive value; nothing to retrieve");
  p.P = next_fast_size(2 * p.N), p.Ph = p.P / 2 + 1;
  p.n = size_t(p.P) * p.P, p.nh = size_t(p.P) * p.Ph;
  p.ac_start = p.masked ? fill_masked_lags(p.ac, p.w) : p.ac.clone();
  p.per_start = long(opt.iterations) + opt.er_iterations;
  box_support(p, opt);
  if (!start.empty()) restrict_to_start(p, start, start_support);
  return p;
}

// One start's outcome.
struct StartResult {
  std::vector<IterationRecord> records;
  cv::Mat estimate;
  double fourier_error = 1;
  bool interrupted = false;
  long stopped_at = 0;
};

// Shared by the starts running in parallel: the clock and the progress line.
struct StartsProgress {
  explicit StartsProgress(Progress& p) : t0(std::chrono::steady_clock::now()), progress(p) {}
  std::chrono::steady_clock::time_point t0;
  Progress& progress;
  std::atomic<long> done{0};
  std::mutex mutex;
  double elapsed() const { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(); }
};

// One start, start to finish, on buffers of its own, seeded from (seed,
// start): the result does not depend on how many threads run the starts.
class StartRun {
 public:
  StartRun(const HioProblem& p, const HioOptions& opt, const cv::Mat& truth, int s, StartsProgress& shared)
      : p_(p), opt_(opt), truth_(truth), s_(s), shared_(shared), g_(p.n), gp_(p.n), buf_(p.n), G_(p.nh), spec_(p.nh),
        mag_(p.mag0), mhat_(p.mhat0), ac_work_(p.ac_start.clone()), estimate_(p.N, p.N, CV_64F), support_(p.support0) {}

  StartResult run() {
    StartResult res;
    initial_guess();
    double ferr = 1;
    res.records.reserve(size_t(p_.per_start));
    for (long it = 0; it < p_.per_start; ++it) {
      if (interrupted()) {
        res.interrupted = true;
        res.stopped_at = it;
        break;
      }
      const bool hio_step = it < opt_.iterations;
      ferr = iterate(hio_step);
      if (opt_.shrinkwrap && hio_step && it > 0 && it % opt_.shrinkwrap_every == 0) shrinkwrap();
      if (p_.masked && it >= 100 && it % 50 == 0) reestimate_masked_lags();
      res.records.push_back(record(it, ferr));
    }
    res.fourier_error = ferr;
    res.estimate = extract(g_, support_).clone();
    return res;
  }

 private:
  // The iterate's non-negative values on the support, N x N (a view of estimate_).
  const cv::Mat& extract(const RealBuffer& x, const std::vector<double>& sup) {
    for (int r = 0; r < p_.N; ++r)
      for (int q = 0; q < p_.N; ++q) {
        const size_t i = size_t(r) * p_.P + q;
        estimate_.at<double>(r, q) = sup[i] > 0 ? std::max(0.0, x[i]) : 0.0;
      }
    return estimate_;
  }

  // Random values on the support (or the starting image), scaled so |F|
  // has the right energy: A(0) = sum g^2.
  void initial_guess() {
    std::seed_seq seq{uint32_t(opt_.seed), uint32_t(opt_.seed >> 32), uint32_t(s_)};
    std::mt19937_64 rng(seq);
    std::uniform_real_distribution<double> uni(0.0, 1.0);
    const bool from_image = !p_.start.empty();
    double e = 0;
    for (size_t i = 0; i < p_.n; ++i) {
      const int r = int(i / p_.P), q = int(i % p_.P);
      g_[i] = support_[i] > 0 ? (from_image ? std::max(0.0, p_.start.at<double>(r, q)) : uni(rng)) : 0.0;
      e += g_[i] * g_[i];
    }
    const double sc = e > 0 ? std::sqrt(p_.acmax / e) : 1.0;
    for (size_t i = 0; i < p_.n; ++i) g_[i] *= sc;
  }

  // One HIO (or error-reduction) iteration; returns the relative Fourier error.
  double iterate(bool hio_step) {
    p_.fwd->r2c(g_.data(), G_.data());  // out-of-place r2c leaves g intact
    // Column 0 and (for even P) column P/2 appear once in the half
    // spectrum, the rest twice; the relative error ignores this weighting.
    const double fe = project_fourier(G_.data(), mag_.data(), 1.0 / double(p_.n), p_.nh);
    const double ferr = p_.mag_norm > 0 ? std::sqrt(fe) / p_.mag_norm : 0.0;
    p_.inv->c2r(G_.data(), gp_.data());
    object_step(g_.data(), gp_.data(), support_.data(), opt_.beta, hio_step, p_.n);
    return ferr;
  }

  // Shrink-wrap: the support becomes the blurred iterate above a fraction of its peak, within the box.
  void shrinkwrap() {
    cv::Mat img(p_.P, p_.P, CV_64F, g_.data()), blurred;
    cv::GaussianBlur(cv::max(img, 0.0), blurred, cv::Size(0, 0), opt_.shrinkwrap_sigma);
    double bmax;
    cv::minMaxLoc(blurred, nullptr, &bmax);
    for (size_t i = 0; i < p_.n; ++i)
      support_[i] = p_.support0[i] > 0 && blurred.at<double>(int(i / p_.P), int(i % p_.P)) > opt_.shrinkwrap_threshold * bmax
                        ? 1.0
                        : 0.0;
  }

  // The unmeasured lags from the current iterate, scaled by least squares
  // over the measured ones; then the magnitudes again.
  void reestimate_masked_lags() {
    const cv::Mat ac_now = autocorrelation(extract(g_, support_));
    const double num = p_.ac.dot(p_.w.mul(ac_now)), den = ac_now.dot(p_.w.mul(ac_now));
    const double s_fit = den > 0 ? std::max(0.0, num / den) : 1.0;
    for (int r = 0; r < p_.ac.rows; ++r)
      for (int q = 0; q < p_.ac.cols; ++q)
        if (p_.w.at<double>(r, q) == 0) ac_work_.at<double>(r, q) = s_fit * ac_now.at<double>(r, q);
    autocorr_power_spectrum(ac_work_, *p_.fwd, buf_, spec_, mhat_);
    magnitudes_from_spectrum(mhat_, p_.floor, mag_);
  }

  // min_s ||s A(est) - m|| / ||m|| by Parseval on the P x P grid (>= 2N: no
  // wrap-around), one r2c: A's transform is |F(est)|^2.
  double unmasked_data_error(const cv::Mat& est) {
    for (size_t i = 0; i < p_.n; ++i) buf_[i] = 0.0;
    for (int r = 0; r < p_.N; ++r)
      for (int q = 0; q < p_.N; ++q) buf_[size_t(r) * p_.P + q] = est.at<double>(r, q);
    p_.fwd->r2c(buf_.data(), spec_.data());
    double pm = 0, pp = 0, mm = 0;
    for (size_t i = 0; i < p_.nh; ++i) {
      const size_t col = i % p_.Ph;
      const double wt = (col == 0 || (p_.P % 2 == 0 && col == size_t(p_.P / 2))) ? 1.0 : 2.0;
      const double a = spec_[i][0] * spec_[i][0] + spec_[i][1] * spec_[i][1];
      pm += wt * a * mhat_[i], pp += wt * a * a, mm += wt * mhat_[i] * mhat_[i];
    }
    const double sfit = pp > 0 ? std::max(0.0, pm / pp) : 0.0;
    return mm > 0 ? std::sqrt(std::max(0.0, (sfit * sfit * pp - 2 * sfit * pm + mm) / mm)) : 0.0;
  }

  // The trace record; the data and image errors cost a transform each:
  // every `trace_every` iterations and at the end of the start (NaN between).
  IterationRecord record(long it, double ferr) {
    IterationRecord rec;
    rec.iter = long(s_) * p_.per_start + it;
    rec.start = s_;
    rec.loss = ferr;
    const bool traced = it % opt_.trace_every == 0 || it + 1 == p_.per_start;
    rec.data_error = std::numeric_limits<double>::quiet_NaN();
    if (traced) {
      const cv::Mat est = extract(g_, support_);
      rec.data_error = p_.masked ? data_error(est, p_.ac, p_.w) : unmasked_data_error(est);
      if (!truth_.empty()) rec.image_error = registrar_(est).error;
    }
    rec.seconds = shared_.elapsed();
    const long total = ++shared_.done;
    if (traced) {
      std::lock_guard<std::mutex> lock(shared_.mutex);
      shared_.progress.update(total, ferr);
    }
    return rec;
  }

  const HioProblem& p_;
  const HioOptions& opt_;
  const cv::Mat& truth_;
  const int s_;
  StartsProgress& shared_;
  RealBuffer g_, gp_, buf_;
  ComplexBuffer G_, spec_;
  std::vector<double> mag_, mhat_;
  cv::Mat ac_work_, estimate_;
  std::vector<double> support_;
  TruthRegistrar registrar_{truth_};  // the trace's image errors
};

// Runs `run(s)` for s = 0..count-1 on up to `workers` threads; the first
// exception stops the others after their current start and is rethrown.
void run_in_parallel(int count, int workers, const std::function<void(int)>& run) {
  std::atomic<int> next{0};
  std::vector<std::exception_ptr> errors(static_cast<size_t>(workers));
  auto worker = [&](int id) {
    try {
      for (int s; (s = next++) < count;) run(s);
    } catch (...) {
      errors[size_t(id)] = std::current_exception();
      next = count;
    }
  };
  std::vector<std::thread> pool;
  for (int id = 1; id < workers; ++id) pool.emplace_back(worker, id);
  worker(0);
  for (auto& t : pool) t.join();
  for (auto& e : errors)
    if (e) std::rethrow_exception(e);
}

// The lowest final Fourier error wins (ties: the lower start); every
// start's records go to the trace.
void keep_best_start(std::vector<StartResult>& results, int N, HioSummary& sum) {
  for (int s = 0; s < int(results.size()); ++s) {
    StartResult& r = results[size_t(s)];
    if (r.records.empty() && r.interrupted) continue;  // interrupted before its first iteration
    if (sum.best.empty() || r.fourier_error < sum.fourier_error) {
      sum.best = r.estimate, sum.best_start = s, sum.fourier_error = r.fourier_error;
    }
    if (r.interrupted && !sum.interrupted) {
      sum.interrupted = true;
      sum.termination = "interrupted (SIGINT) at start " + std::to_string(s) + ", iteration " + std::to_string(r.stopped_at);
    }
    sum.iterations += long(r.records.size());
    sum.records.insert(sum.records.end(), r.records.begin(), r.records.end());
  }
  if (sum.best.empty()) {  // interrupted before any iteration: the starting guess of start 0
    sum.best = results[0].estimate.empty() ? cv::Mat::zeros(N, N, CV_64F) : results[0].estimate;
    sum.best_start = 0;
  }
}

}  // namespace

HioSummary solve_hio(const cv::Mat& ac_in, const HioOptions& opt, const cv::Mat& mask, const cv::Mat& truth,
                     const cv::Mat& start, const cv::Mat& start_support) {
  if (ac_in.empty() || ac_in.type() != CV_64FC1 || ac_in.rows != ac_in.cols || ac_in.rows % 2 == 0)
    throw InputError("hio: expected a square, odd-sized, centred autocorrelation");
  opt.validate(ac_in.rows);
  HioProblem p = make_problem(ac_in, opt, mask, start, start_support);
  // Measured plans (1.4x faster than FFTW_ESTIMATE at 128 x 128) are
  // cached as wisdom: only the first run on a machine pays for measuring,
  // and later runs get the same plan, hence the same result. "estimate"
  // does not measure (the same plan on every machine, unless the process
  // has read measured wisdom, which FFTW's estimate planner also uses).
  const bool measure = opt.fft_plan == "measure";
  const FftPlan2D fwd(FftPlan2D::Kind::kR2C, p.P, p.P, measure ? FFTW_MEASURE : FFTW_ESTIMATE, measure);
  const FftPlan2D inv(FftPlan2D::Kind::kC2R, p.P, p.P, measure ? FFTW_MEASURE : FFTW_ESTIMATE, measure);
  p.fwd = &fwd, p.inv = &inv;
  measure_magnitudes(p, opt);

  HioSummary sum;
  sum.termination = "completed all iterations";
  sum.spectrum_sigma = p.spectrum_sigma, sum.floor = p.floor;
  const int starts = p.start.empty() ? opt.starts : 1;
  Progress progress("hio", p.per_start * starts);
  StartsProgress shared(progress);
  std::vector<StartResult> results(static_cast<size_t>(starts));
  const int workers = std::clamp(opt.threads > 0 ? opt.threads : int(std::thread::hardware_concurrency()), 1, starts);
  run_in_parallel(starts, workers, [&](int s) { results[size_t(s)] = StartRun(p, opt, truth, s, shared).run(); });
  keep_best_start(results, p.N, sum);
  sum.threads = workers;
  progress.finish();
  sum.seconds = shared.elapsed();
  return sum;
}

}  // namespace iic
