#include "recon/hio.h"

#include <atomic>
#include <chrono>
#include <cmath>
#include <exception>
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
  o.size = int(s.get_int("size", o.size));
  o.iterations = int(s.get_int("iterations", o.iterations));
  o.er_iterations = int(s.get_int("er_iterations", o.er_iterations));
  o.beta = s.get_double("beta", o.beta);
  o.starts = int(s.get_int("starts", o.starts));
  o.seed = uint64_t(s.get_int("seed", long(o.seed)));
  o.support = s.get_string("support", o.support);
  o.support_threshold = s.get_double("support_threshold", o.support_threshold);
  o.shrinkwrap = s.get_bool("shrinkwrap", o.shrinkwrap);
  o.shrinkwrap_every = int(s.get_int("shrinkwrap_every", o.shrinkwrap_every));
  o.shrinkwrap_sigma = s.get_double("shrinkwrap_sigma", o.shrinkwrap_sigma);
  o.shrinkwrap_threshold = s.get_double("shrinkwrap_threshold", o.shrinkwrap_threshold);
  o.trace_every = int(s.get_int("trace_every", o.trace_every));
  o.threads = int(s.get_int("threads", o.threads));
  o.support_rows = int(s.get_int("support_rows", o.support_rows));
  o.support_cols = int(s.get_int("support_cols", o.support_cols));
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

HioSummary solve_hio(const cv::Mat& ac_in, const HioOptions& opt, const cv::Mat& mask, const cv::Mat& truth,
                     const cv::Mat& start, const cv::Mat& start_support) {
  if (ac_in.empty() || ac_in.type() != CV_64FC1 || ac_in.rows != ac_in.cols || ac_in.rows % 2 == 0)
    throw InputError("hio: expected a square, odd-sized, centred autocorrelation");
  opt.validate(ac_in.rows);
  const int M = ac_in.rows;
  const int N = opt.size > 0 ? opt.size : (M + 1) / 2;
  const cv::Mat ac = crop_center(ac_in, 2 * N - 1, 2 * N - 1);
  const cv::Mat w = mask.empty() ? cv::Mat() : crop_center(mask, 2 * N - 1, 2 * N - 1);
  const bool masked = !w.empty() && cv::countNonZero(w == 0) > 0;
  double acmax;
  cv::minMaxLoc(ac, nullptr, &acmax);
  if (!(acmax > 0)) throw InputError("hio: the autocorrelation has no positive value; nothing to retrieve");

  const int P = next_fast_size(2 * N), Ph = P / 2 + 1;
  const size_t n = size_t(P) * P, nh = size_t(P) * Ph;
  // Measured plans (1.4x faster than FFTW_ESTIMATE at 128 x 128) are
  // cached as wisdom: only the first run on a machine pays for measuring,
  // and later runs get the same plan, hence the same result. "estimate"
  // does not measure (the same plan on every machine, unless the process
  // has read measured wisdom, which FFTW's estimate planner also uses).
  const bool measure = opt.fft_plan == "measure";
  const FftPlan2D fwd(FftPlan2D::Kind::kR2C, P, P, measure ? FFTW_MEASURE : FFTW_ESTIMATE, measure);
  const FftPlan2D inv(FftPlan2D::Kind::kC2R, P, P, measure ? FFTW_MEASURE : FFTW_ESTIMATE, measure);
  // Masked lags start from their unmasked neighbours (nearest along the row
  // and the column, averaged) and are refined from the iterate later.
  cv::Mat ac_start = ac.clone();
  if (masked)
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
        ac_start.at<double>(r, q) = cnt ? sum_v / cnt : 0.0;
      }
  std::vector<double> mag0, mhat0;
  {
    RealBuffer buf(n);
    ComplexBuffer spec(nh);
    autocorr_power_spectrum(ac_start, fwd, buf, spec, mhat0);
  }
  const double spectrum_sigma = power_spectrum_noise_sigma(mhat0.data(), mhat0.size());
  const double floor = opt.noise_floor * spectrum_sigma;
  magnitudes_from_spectrum(mhat0, floor, mag0);
  double mag_norm = 0;
  for (size_t i = 0; i < nh; ++i) mag_norm += mag0[i] * mag0[i];
  mag_norm = std::sqrt(mag_norm);
  if (floor > 0 && !(mag_norm > 0))
    throw InputError("hio: every frequency of the power spectrum is below the noise floor (" +
                     std::to_string(opt.noise_floor) + " x its noise sigma " + std::to_string(spectrum_sigma) +
                     "): nothing above the noise to retrieve (hio.noise_floor: 0 imposes the noisy magnitudes)");

  // Support: N x N box at the origin, or half the thresholded autocorrelation's extent.
  std::vector<double> support0(n, 0.0);  // 1 on the support, 0 off it
  int sup_n = N;
  if (opt.support == "autocorr") {
    int h = 0;
    const int c = ac.rows / 2;
    for (int r = 0; r < ac.rows; ++r)
      for (int q = 0; q < ac.cols; ++q)
        if (ac.at<double>(r, q) > opt.support_threshold * acmax) h = std::max({h, std::abs(r - c), std::abs(q - c)});
    sup_n = std::clamp(h + 1 + 2, 1, N);  // faint tails fall under any threshold: a margin
  }
  const int sup_r = std::min(sup_n, opt.support_rows > 0 ? opt.support_rows : N);
  const int sup_c = std::min(sup_n, opt.support_cols > 0 ? opt.support_cols : N);
  for (int r = 0; r < sup_r; ++r)
    for (int q = 0; q < sup_c; ++q) support0[size_t(r) * P + q] = 1.0;
  // From a starting image: on its support (given, or what the image
  // suggests), within the box; one start.
  const bool from_image = !start.empty();
  if (from_image) {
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
        if (!on.at<uchar>(r, q)) support0[size_t(r) * P + q] = 0.0;
  }
  const int starts = from_image ? 1 : opt.starts;

  const double inv_n = 1.0 / double(n);
  const bool with_truth = !truth.empty();
  HioSummary sum;
  sum.termination = "completed all iterations";
  sum.spectrum_sigma = spectrum_sigma, sum.floor = floor;
  const auto t0 = std::chrono::steady_clock::now();
  auto elapsed = [&] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(); };
  const long per_start = long(opt.iterations) + opt.er_iterations;
  Progress progress("hio", per_start * starts);
  std::atomic<long> done_iterations{0};
  std::mutex progress_mutex;

  // One start, start to finish, on buffers of its own: starts share only
  // read-only data and the plans (FFTW's new-array execute is thread-safe),
  // so they run on parallel threads and each is seeded from (seed, start),
  // which makes the result independent of the thread count.
  struct StartResult {
    std::vector<IterationRecord> records;
    cv::Mat estimate;
    double fourier_error = 1;
    bool interrupted = false;
    long stopped_at = 0;
  };
  std::vector<StartResult> results(static_cast<size_t>(starts));
  auto run_start = [&](int s) {
    StartResult& res = results[size_t(s)];
    RealBuffer g(n), gp(n), buf(n);
    ComplexBuffer G(nh), spec(nh);
    std::vector<double> mag = mag0, mhat = mhat0;
    cv::Mat ac_work = ac_start.clone();
    cv::Mat estimate(N, N, CV_64F);
    auto extract = [&](const RealBuffer& x, const std::vector<double>& sup) {
      for (int r = 0; r < N; ++r)
        for (int q = 0; q < N; ++q) {
          const size_t i = size_t(r) * P + q;
          estimate.at<double>(r, q) = sup[i] > 0 ? std::max(0.0, x[i]) : 0.0;
        }
      return estimate;
    };
    std::vector<double> support = support0;
    std::seed_seq seq{uint32_t(opt.seed), uint32_t(opt.seed >> 32), uint32_t(s)};
    std::mt19937_64 rng(seq);
    std::uniform_real_distribution<double> uni(0.0, 1.0);
    // Start: random values on the support (or the starting image), scaled
    // so |F| has the right energy.
    double e = 0;
    for (size_t i = 0; i < n; ++i) {
      const int r = int(i / P), q = int(i % P);
      g[i] = support[i] > 0 ? (from_image ? std::max(0.0, start.at<double>(r, q)) : uni(rng)) : 0.0;
      e += g[i] * g[i];
    }
    const double target_e = acmax;  // A(0) = sum g^2
    const double sc = e > 0 ? std::sqrt(target_e / e) : 1.0;
    for (size_t i = 0; i < n; ++i) g[i] *= sc;
    double ferr = 1;
    res.records.reserve(size_t(per_start));
    for (long it = 0; it < per_start; ++it) {
      if (interrupted()) {
        res.interrupted = true;
        res.stopped_at = it;
        break;
      }
      const bool hio_step = it < opt.iterations;
      fwd.r2c(g.data(), G.data());  // out-of-place r2c leaves g intact
      // Column 0 and (for even P) column P/2 appear once in the half
      // spectrum, the rest twice; the relative error ignores this weighting.
      const double fe = project_fourier(G.data(), mag.data(), inv_n, nh);
      ferr = mag_norm > 0 ? std::sqrt(fe) / mag_norm : 0.0;
      inv.c2r(G.data(), gp.data());
      object_step(g.data(), gp.data(), support.data(), opt.beta, hio_step, n);
      if (opt.shrinkwrap && hio_step && it > 0 && it % opt.shrinkwrap_every == 0) {
        cv::Mat img(P, P, CV_64F, g.data()), blurred;
        cv::GaussianBlur(cv::max(img, 0.0), blurred, cv::Size(0, 0), opt.shrinkwrap_sigma);
        double bmax;
        cv::minMaxLoc(blurred, nullptr, &bmax);
        for (size_t i = 0; i < n; ++i)
          support[i] = support0[i] > 0 && blurred.at<double>(int(i / P), int(i % P)) > opt.shrinkwrap_threshold * bmax ? 1.0 : 0.0;
      }
      if (masked && it >= 100 && it % 50 == 0) {
        // Re-estimate the unmeasured lags from the current iterate.
        const cv::Mat ac_now = autocorrelation(extract(g, support));
        // Scale by least squares over the measured lags only.
        const double num = ac.dot(w.mul(ac_now)), den = ac_now.dot(w.mul(ac_now));
        const double s_fit = den > 0 ? std::max(0.0, num / den) : 1.0;
        for (int r = 0; r < ac.rows; ++r)
          for (int q = 0; q < ac.cols; ++q)
            if (w.at<double>(r, q) == 0) ac_work.at<double>(r, q) = s_fit * ac_now.at<double>(r, q);
        autocorr_power_spectrum(ac_work, fwd, buf, spec, mhat);
        magnitudes_from_spectrum(mhat, floor, mag);
      }
      IterationRecord rec;
      rec.iter = long(s) * per_start + it;
      rec.start = s;
      rec.loss = ferr;
      // The data and image errors cost a transform each: every
      // `trace_every` iterations and at the end of each start (NaN between).
      const bool traced = it % opt.trace_every == 0 || it + 1 == per_start;
      rec.data_error = std::numeric_limits<double>::quiet_NaN();
      const cv::Mat est = traced ? extract(g, support) : cv::Mat();
      if (!traced) {
      } else if (masked) {
        rec.data_error = data_error(est, ac, w);
      } else {
        // Parseval on the P x P grid (>= 2N: no wrap-around), one r2c:
        // min_s ||s A(est) - m|| / ||m|| with A's transform |F(est)|^2.
        for (size_t i = 0; i < n; ++i) buf[i] = 0.0;
        for (int r = 0; r < N; ++r)
          for (int q = 0; q < N; ++q) buf[size_t(r) * P + q] = est.at<double>(r, q);
        fwd.r2c(buf.data(), spec.data());
        double pm = 0, pp = 0, mm = 0;
        for (size_t i = 0; i < nh; ++i) {
          const size_t col = i % Ph;
          const double wt = (col == 0 || (P % 2 == 0 && col == size_t(P / 2))) ? 1.0 : 2.0;
          const double a = spec[i][0] * spec[i][0] + spec[i][1] * spec[i][1];
          pm += wt * a * mhat[i], pp += wt * a * a, mm += wt * mhat[i] * mhat[i];
        }
        const double sfit = pp > 0 ? std::max(0.0, pm / pp) : 0.0;
        rec.data_error = mm > 0 ? std::sqrt(std::max(0.0, (sfit * sfit * pp - 2 * sfit * pm + mm) / mm)) : 0.0;
      }
      if (with_truth && traced) rec.image_error = register_to_truth(est, truth).error;
      rec.seconds = elapsed();
      res.records.push_back(rec);
      const long total = ++done_iterations;
      if (traced) {
        std::lock_guard<std::mutex> lock(progress_mutex);
        progress.update(total, ferr);
      }
    }
    res.fourier_error = ferr;
    res.estimate = extract(g, support).clone();
  };

  const int workers = std::clamp(opt.threads > 0 ? opt.threads : int(std::thread::hardware_concurrency()), 1, starts);
  std::atomic<int> next_start{0};
  std::vector<std::exception_ptr> errors(static_cast<size_t>(workers));
  auto worker = [&](int id) {
    try {
      for (int s; (s = next_start++) < starts;) run_start(s);
    } catch (...) {
      errors[size_t(id)] = std::current_exception();
      next_start = starts;  // the others finish their current start and stop
    }
  };
  std::vector<std::thread> pool;
  for (int id = 1; id < workers; ++id) pool.emplace_back(worker, id);
  worker(0);
  for (auto& t : pool) t.join();
  for (auto& e : errors)
    if (e) std::rethrow_exception(e);

  // The lowest final Fourier error wins; ties go to the lower start index.
  for (int s = 0; s < starts; ++s) {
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
  sum.threads = workers;
  progress.finish();
  sum.seconds = elapsed();
  return sum;
}

}  // namespace iic
