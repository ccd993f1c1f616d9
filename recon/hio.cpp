#include "recon/hio.h"

#include <chrono>
#include <limits>
#include <cmath>
#include <random>
#include <sstream>

#include <opencv2/imgproc.hpp>

#include "io/config.h"
#include "io/error.h"
#include "io/interrupt.h"
#include "io/progress.h"
#include "physics/autocorr.h"
#include "physics/fftw_plan.h"
#include "recon/metrics.h"

namespace iic {

const std::vector<std::string>& HioOptions::keys() {
  static const std::vector<std::string> k = {"size", "iterations", "er_iterations", "beta", "starts", "seed", "support",
                                             "support_threshold", "shrinkwrap", "shrinkwrap_every",
                                             "shrinkwrap_sigma", "shrinkwrap_threshold", "trace_every"};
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
  return o;
}

void HioOptions::validate(int M) const {
  auto bad = [](const std::string& k, const std::string& m) { throw InputError("hio." + k + ": " + m); };
  if (size < 0) bad("size", "must be >= 0 (0 = automatic)");
  const int N = size > 0 ? size : (M + 1) / 2;
  if (2 * N - 1 > M) bad("size", "latent " + std::to_string(N) + " needs a " + std::to_string(2 * N - 1) + " x " +
                                     std::to_string(2 * N - 1) + " autocorrelation; this one is " + std::to_string(M));
  if (iterations < 0 || er_iterations < 0) bad("iterations", "must be >= 0");
  if (!(beta > 0) || beta > 2) bad("beta", "must be in (0, 2]");
  if (starts < 1) bad("starts", "must be >= 1");
  if (support != "box" && support != "autocorr") bad("support", "expected box or autocorr, got '" + support + "'");
  if (!(support_threshold > 0 && support_threshold < 1)) bad("support_threshold", "must be in (0, 1)");
  if (shrinkwrap_every < 1) bad("shrinkwrap_every", "must be >= 1");
  if (trace_every < 1) bad("trace_every", "must be >= 1");
}

std::string HioSummary::brief_report() const {
  std::ostringstream s;
  s << "HIO: " << iterations << " iterations in all; best start " << best_start << ", Fourier error " << fourier_error << ", " << seconds << " s; " << termination;
  return s.str();
}

namespace {

// The Fourier magnitude |F| on a P x P grid from a centred autocorrelation:
// zero lag moved to [0, 0], transformed, negatives clipped, square root.
void magnitude_from_autocorr(const cv::Mat& ac, int P, const FftPlan2D& fwd, RealBuffer& buf, ComplexBuffer& spec,
                             std::vector<double>& mag, std::vector<double>& mhat) {
  const int M = ac.rows, c = M / 2, Ph = P / 2 + 1;
  for (size_t i = 0; i < buf.size(); ++i) buf[i] = 0.0;
  for (int r = 0; r < M; ++r)
    for (int q = 0; q < M; ++q) {
      const int rr = ((r - c) % P + P) % P, qq = ((q - c) % P + P) % P;
      buf[size_t(rr) * P + qq] += ac.at<double>(r, q);
    }
  fwd.r2c(buf.data(), spec.data());
  mag.resize(size_t(P) * Ph);
  mhat.resize(mag.size());
  for (size_t i = 0; i < mag.size(); ++i) {
    mhat[i] = spec[i][0];  // real: the autocorrelation is centrosymmetric
    mag[i] = std::sqrt(std::max(0.0, spec[i][0]));
  }
}

}  // namespace

HioSummary solve_hio(const cv::Mat& ac_in, const HioOptions& opt, const cv::Mat& mask, const cv::Mat& truth) {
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
  // FFTW_ESTIMATE: measured plans (even from wisdom) gave results that
  // differed in the last bits between two solves in one process, and a
  // fixed seed must reproduce a result exactly. At these sizes it costs little.
  FftPlan2D fwd(FftPlan2D::Kind::kR2C, P, P), inv(FftPlan2D::Kind::kC2R, P, P);
  RealBuffer g(n), gp(n), buf(n);
  ComplexBuffer G(nh), spec(nh);
  std::vector<double> mag, mhat;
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
  cv::Mat ac_work = ac_start.clone();
  magnitude_from_autocorr(ac_work, P, fwd, buf, spec, mag, mhat);
  double mag_norm = 0;
  for (size_t i = 0; i < nh; ++i) mag_norm += mag[i] * mag[i];
  mag_norm = std::sqrt(mag_norm);

  // Support: N x N box at the origin, or half the thresholded autocorrelation's extent.
  std::vector<uint8_t> support0(n, 0);
  int sup_n = N;
  if (opt.support == "autocorr") {
    int h = 0;
    const int c = ac.rows / 2;
    for (int r = 0; r < ac.rows; ++r)
      for (int q = 0; q < ac.cols; ++q)
        if (ac.at<double>(r, q) > opt.support_threshold * acmax) h = std::max({h, std::abs(r - c), std::abs(q - c)});
    sup_n = std::clamp(h + 1 + 2, 1, N);  // faint tails fall under any threshold: a margin
  }
  for (int r = 0; r < sup_n; ++r)
    for (int q = 0; q < sup_n; ++q) support0[size_t(r) * P + q] = 1;

  const double inv_n = 1.0 / double(n);
  const bool with_truth = !truth.empty();
  HioSummary sum;
  sum.termination = "completed all iterations";
  const auto t0 = std::chrono::steady_clock::now();
  auto elapsed = [&] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(); };
  const long per_start = long(opt.iterations) + opt.er_iterations;
  Progress progress("hio", per_start * opt.starts);
  std::mt19937_64 rng(opt.seed);
  double best_err = 1e300;
  cv::Mat estimate(N, N, CV_64F);

  auto extract = [&](const RealBuffer& x, const std::vector<uint8_t>& sup) {
    for (int r = 0; r < N; ++r)
      for (int q = 0; q < N; ++q) {
        const size_t i = size_t(r) * P + q;
        estimate.at<double>(r, q) = sup[i] ? std::max(0.0, x[i]) : 0.0;
      }
    return estimate;
  };

  for (int s = 0; s < opt.starts && !sum.interrupted; ++s) {
    std::vector<uint8_t> support = support0;
    std::uniform_real_distribution<double> uni(0.0, 1.0);
    // Start: random values on the support, scaled so |F| has the right energy.
    double e = 0;
    for (size_t i = 0; i < n; ++i) {
      g[i] = support[i] ? uni(rng) : 0.0;
      e += g[i] * g[i];
    }
    const double target_e = acmax;  // A(0) = sum g^2
    const double sc = e > 0 ? std::sqrt(target_e / e) : 1.0;
    for (size_t i = 0; i < n; ++i) g[i] *= sc;
    if (masked) {
      ac_work = ac_start.clone();
      magnitude_from_autocorr(ac_work, P, fwd, buf, spec, mag, mhat);
    }
    double ferr = 1;
    for (long it = 0; it < per_start; ++it) {
      if (interrupted()) {
        sum.interrupted = true;
        sum.termination = "interrupted (SIGINT) at start " + std::to_string(s) + ", iteration " + std::to_string(it);
        break;
      }
      const bool hio_step = it < opt.iterations;
      fwd.r2c(g.data(), G.data());  // out-of-place r2c leaves g intact
      double fe = 0;
      for (size_t i = 0; i < nh; ++i) {
        const double a = std::sqrt(G[i][0] * G[i][0] + G[i][1] * G[i][1]);
        // Column 0 and (for even P) column P/2 appear once in the half
        // spectrum, the rest twice; the relative error ignores this weighting.
        fe += (a - mag[i]) * (a - mag[i]);
        if (a > 1e-300) {
          const double f = mag[i] / a;
          G[i][0] *= f, G[i][1] *= f;
        } else {
          G[i][0] = mag[i], G[i][1] = 0.0;
        }
      }
      ferr = mag_norm > 0 ? std::sqrt(fe) / mag_norm : 0.0;
      inv.c2r(G.data(), gp.data());
      for (size_t i = 0; i < n; ++i) {
        const double v = gp[i] * inv_n;
        const bool ok = support[i] && v >= 0;
        g[i] = ok ? v : (hio_step ? g[i] - opt.beta * v : 0.0);
      }
      if (opt.shrinkwrap && hio_step && it > 0 && it % opt.shrinkwrap_every == 0) {
        cv::Mat img(P, P, CV_64F, g.data()), blurred;
        cv::GaussianBlur(cv::max(img, 0.0), blurred, cv::Size(0, 0), opt.shrinkwrap_sigma);
        double bmax;
        cv::minMaxLoc(blurred, nullptr, &bmax);
        for (size_t i = 0; i < n; ++i)
          support[i] = support0[i] && blurred.at<double>(int(i / P), int(i % P)) > opt.shrinkwrap_threshold * bmax;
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
        magnitude_from_autocorr(ac_work, P, fwd, buf, spec, mag, mhat);
      }
      IterationRecord rec;
      rec.iter = sum.iterations++;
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
      sum.records.push_back(rec);
      progress.update(s * per_start + it + 1, ferr);
    }
    if (ferr < best_err || sum.best.empty()) {
      best_err = ferr;
      sum.best = extract(g, support).clone();
      sum.best_start = s;
      sum.fourier_error = ferr;
    }
  }
  progress.finish();
  sum.seconds = elapsed();
  return sum;
}

}  // namespace iic
