#include "recon/dip.h"

#include <ATen/Parallel.h>
#include <ATen/record_function.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <exception>
#include <mutex>
#include <sstream>
#include <thread>

#include <opencv2/imgproc.hpp>

#include "io/config.h"
#include "io/error.h"
#include "io/heap_reuse.h"
#include "io/interrupt.h"
#include "io/progress.h"
#include "losses/fitted_ssim.h"
#include "losses/losses.h"
#include "net/unet.h"
#include "physics/autocorr.h"
#include "recon/dip_model.h"
#include "recon/ensemble_members.h"
#include "recon/ensemble_stop.h"
#include "recon/fused_adam.h"
#include "recon/gaussian_noise.h"
#include "recon/metrics.h"
#include "recon/torus.h"

namespace iic {

torch::Tensor autocorr_torch(const torch::Tensor& l) {
  const int64_t n = l.size(-2), m = l.size(-1);
  const auto F = torch::fft::rfft2(l, std::vector<int64_t>{2 * n, 2 * m});
  const auto power = torch::view_as_real(F).square().sum(-1);
  const auto ac = torch::fft::irfft2(power, std::vector<int64_t>{2 * n, 2 * m});
  // The centred (2n-1) x (2m-1) window of the circular result (zero lag at
  // [0, 0]): lags n+1..2n-1 (the negative ones) then 0..n-1, per axis. The
  // same values as fftshift + crop, without torch::roll's copies (0.5 ms a step).
  const auto rows = torch::cat({ac.narrow(-2, n + 1, n - 1), ac.narrow(-2, 0, n)}, -2);
  return torch::cat({rows.narrow(-1, m + 1, m - 1), rows.narrow(-1, 0, m)}, -1);
}

torch::Tensor noisy_input(const torch::Tensor& z, double sigma, uint64_t seed, int64_t draw) {
  // Each value a function of (seed, draw, index) alone (recon/gaussian_noise.h):
  // the same whatever the thread count.
  TORCH_CHECK(z.scalar_type() == torch::kFloat32, "noisy_input: float32 z");
  const torch::Tensor zc = z.contiguous().view(-1);
  torch::Tensor out = torch::empty_like(zc);
  const uint64_t key = noise_key(seed, uint64_t(draw));
  const float* in = zc.data_ptr<float>();
  float* o = out.data_ptr<float>();
  at::parallel_for(0, zc.numel(), 1 << 15, [&](int64_t b, int64_t e) { add_gaussian_noise(in, o, b, e, float(sigma), key); });
  return out.view(z.sizes());
}

torch::Tensor normalize_autocorr(const torch::Tensor& a, const std::string& how, const torch::Tensor& weight) {
  if (how == "sum") return a / a.sum().abs().clamp_min(1e-12);
  // "peak_unmasked": the peak over the lags that count. With a masked zero
  // lag the measured peak is a neighbour of it, so the prediction's is taken
  // there too (its own zero lag, sum l^2, is always larger than a filled-in
  // neighbour value).
  if (how == "peak_unmasked" && weight.defined()) return a / (a * weight).amax().clamp_min(1e-12);
  return a / a.amax().clamp_min(1e-12);
}

// sum |grad l| / sum l (anisotropic TV over the mass): scale-free, as the
// normalised autocorrelation is.
torch::Tensor relative_total_variation(const torch::Tensor& l) {
  const int64_t h = l.size(-2), w = l.size(-1);
  const auto dy = (l.narrow(-2, 1, h - 1) - l.narrow(-2, 0, h - 1)).abs().sum();
  const auto dx = (l.narrow(-1, 1, w - 1) - l.narrow(-1, 0, w - 1)).abs().sum();
  return (dx + dy) / l.sum().clamp_min(1e-12);
}

torch::Tensor fit_scale(const torch::Tensor& pred, const torch::Tensor& target, const torch::Tensor& weight) {
  const torch::Tensor w = weight.defined() ? weight : torch::ones_like(target);
  const auto num = (w * pred * target).sum(), den = (w * pred * pred).sum().clamp_min(1e-30);
  return pred * (num / den).clamp_min(0.0);
}

void set_torch_threads(int n) {
  if (n > 0) torch::set_num_threads(n);
}
int torch_threads() { return torch::get_num_threads(); }
std::string torch_version() {
  return std::to_string(TORCH_VERSION_MAJOR) + "." + std::to_string(TORCH_VERSION_MINOR) + "." +
         std::to_string(TORCH_VERSION_PATCH);
}

std::vector<KeyDoc> DipOptions::describe(const DipOptions& d) {
  return {
      {"size", "int", default_text(d.size), "latent N (0: (M+1)/2 for an M x M autocorrelation; conditioning sets it from the support)"},
      {"iterations", "int", default_text(d.iterations), "Adam iterations (at most: the stopping rule may end earlier)"},
      {"lr", "number", default_text(d.lr), "Adam learning rate at the start"},
      {"lr_final", "number", default_text(d.lr_final), "> 0: cosine decay of the rate to this value by the last iteration"},
      {"loss", "string", default_text(d.loss), "a loss of the registry (`iic compare-losses --list`); `ssim` is the paper's"},
      {"seed", "int", default_text(d.seed), "seeds the network, z, the input noise and the held-out lags"},
      {"input_channels", "int", default_text(d.input_channels), "channels of the fixed random input z"},
      {"input_scale", "number", default_text(d.input_scale), "z ~ U(0, input_scale)"},
      {"input_noise", "number", default_text(d.input_noise), "sigma of fresh Gaussian noise added to z each iteration (0: none)"},
      {"output", "string", default_text(d.output), "output non-linearity: sigmoid, softplus, relu or square"},
      {"normalize", "string", default_text(d.normalize), "how the prediction is scaled onto the measurement: peak, peak_unmasked, sum or fit"},
      {"restarts", "int", default_text(d.restarts), "> 1: that many short trials from different seeds; the best at the held-out lags (else the lowest loss) continues"},
      {"restart_iterations", "int", default_text(d.restart_iterations), "length of each restart trial"},
      {"ensemble", "int", default_text(d.ensemble), "> 1: that many independent runs (seeds seed, seed + 1, ...), registered and averaged (a member whose held-out error is more than twice the lowest left out), stopping when the first stops itself (the others once a quarter of the patience without improving); side by side, one per thread, where there are threads"},
      {"init", "string", default_text(d.init), "random, or hio: first fit the output to an HIO reconstruction"},
      {"warm_iterations", "int", default_text(d.warm_iterations), "iterations of that fit (init: hio)"},
      {"threads", "int", default_text(d.threads), "LibTorch threads (0: as the process set them; `--threads`)"},
      {"patience", "int", default_text(d.patience), "stop when the watched error has not improved for this many iterations (0: never)"},
      {"tolerance", "number", default_text(d.tolerance), "relative improvement that counts for the stopping rule"},
      {"divergence_factor", "number", default_text(d.divergence_factor), "a loss this far above its best for 50 iterations: diverged, stop with the best"},
      {"checkpoint_every", "int", default_text(d.checkpoint_every), "> 0: write the best image so far every so many iterations"},
      {"support_rows", "int", default_text(d.support_rows), "> 0: zero the latent outside a centred box of this many rows (0: all N)"},
      {"support_cols", "int", default_text(d.support_cols), "the same for columns"},
      {"torus", "bool", default_text(d.torus), "read the network's output as a torus, shifted after each step to centre the image's mass, so an object as wide as the latent is not cut by its edge (a setting to try on short exposures; not with a support box)"},
      {"polish_iterations", "int", default_text(d.polish_iterations), "HIO iterations of each polish attempt (from the result, then each ensemble member; the last, HIO's own starts where none came near, runs the hio section's; 0: no polish)"},
      {"polish_tolerance", "number", default_text(d.polish_tolerance), "the polish is kept only below this relative Fourier error (skipped where the data's noise alone is above it)"},
      {"kernels", "string", default_text(d.kernels), "iic (oneDNN called directly) or torch (LibTorch's modules): the same network"},
      {"holdout", "number", default_text(d.holdout), "fraction of the measured lags held out of the loss to choose the result and stop (0: lowest loss)"},
      {"average", "number", default_text(d.average), "in (0, 1): the result is a moving average of the outputs with this factor (0: the output itself)"},
      {"tv", "number", default_text(d.tv), "weight of a total-variation prior, relative to the latent's mass, for data whose noise gives a Fourier error of 0.35 or more; below, it falls with that error squared, so exact data get none (0: none)"},
      {"spectrum_floor", "number", default_text(d.spectrum_floor), "the target's power spectrum less this many noise sigmas, clipped at 0 (0: off)"},
      {"band_limit", "number", default_text(d.band_limit), "the result keeps the frequencies whose measured power exceeds this many noise sigmas (0: those with positive power; negative: off)"},
      {"refine_iterations", "int", default_text(d.refine_iterations), "steps refining the network's result as free pixels on the same loss; the step that best predicts the held-out lags replaces the result where it predicts them at least a tenth better (needs held-out lags; stops after `patience` steps without a better one; 0: none)"},
  };
}

const std::vector<KeyDoc>& DipOptions::reference() {
  static const std::vector<KeyDoc> k = describe(DipOptions{});
  return k;
}

const std::vector<std::string>& DipOptions::keys() {
  static const std::vector<std::string> k = key_names(reference());
  return k;
}

DipOptions dip_options_from_config(const ConfigSection& s) {
  s.check_keys(DipOptions::keys());
  DipOptions o;
  o.size = s.get_int32("size", o.size);
  o.iterations = s.get_int32("iterations", o.iterations);
  o.lr = s.get_double("lr", o.lr);
  o.lr_final = s.get_double("lr_final", o.lr_final);
  o.loss = s.get_string("loss", o.loss);
  o.seed = uint64_t(s.get_int("seed", long(o.seed)));
  o.input_channels = s.get_int32("input_channels", o.input_channels);
  o.input_scale = s.get_double("input_scale", o.input_scale);
  o.input_noise = s.get_double("input_noise", o.input_noise);
  o.output = s.get_string("output", o.output);
  o.kernels = s.get_string("kernels", o.kernels);
  o.normalize = s.get_string("normalize", o.normalize);
  o.restarts = s.get_int32("restarts", o.restarts);
  o.restart_iterations = s.get_int32("restart_iterations", o.restart_iterations);
  o.ensemble = s.get_int32("ensemble", o.ensemble);
  o.init = s.get_string("init", o.init);
  o.warm_iterations = s.get_int32("warm_iterations", o.warm_iterations);
  o.threads = s.get_int32("threads", o.threads);
  o.support_rows = s.get_int32("support_rows", o.support_rows);
  o.support_cols = s.get_int32("support_cols", o.support_cols);
  o.torus = s.get_bool("torus", o.torus);
  o.holdout = s.get_double("holdout", o.holdout);
  o.average = s.get_double("average", o.average);
  o.tv = s.get_double("tv", o.tv);
  o.spectrum_floor = s.get_double("spectrum_floor", o.spectrum_floor);
  o.band_limit = s.get_double("band_limit", o.band_limit);
  o.refine_iterations = s.get_int32("refine_iterations", o.refine_iterations);
  o.patience = s.get_int32("patience", o.patience);
  o.tolerance = s.get_double("tolerance", o.tolerance);
  o.divergence_factor = s.get_double("divergence_factor", o.divergence_factor);
  o.checkpoint_every = s.get_int32("checkpoint_every", o.checkpoint_every);
  o.polish_iterations = s.get_int32("polish_iterations", o.polish_iterations);
  o.polish_tolerance = s.get_double("polish_tolerance", o.polish_tolerance);
  return o;
}

void DipOptions::validate(int M) const {
  auto bad = [](const std::string& k, const std::string& m) { throw InputError("dip." + k + ": " + m); };
  if (size < 0) bad("size", "must be >= 0 (0 = automatic)");
  const int N = size > 0 ? size : (M + 1) / 2;
  if (2 * N - 1 > M)
    bad("size", "latent " + std::to_string(N) + " needs a " + std::to_string(2 * N - 1) + " x " + std::to_string(2 * N - 1) +
                    " autocorrelation; this one is " + std::to_string(M) + " x " + std::to_string(M));
  if (support_rows < 0 || support_rows > N) bad("support_rows", "must be in [0, " + std::to_string(N) + "] (0 = N)");
  if (support_cols < 0 || support_cols > N) bad("support_cols", "must be in [0, " + std::to_string(N) + "] (0 = N)");
  const bool boxed = (support_rows > 0 && support_rows < N) || (support_cols > 0 && support_cols < N);
  if (torus && boxed) bad("torus", "a torus has no centred box: not with dip.support_rows or dip.support_cols below N");
  if (iterations < 0) bad("iterations", "must be >= 0");
  require_trace_fits(double(iterations) * std::max(ensemble, 1), "dip.iterations");
  if (!(lr > 0) || !std::isfinite(lr)) bad("lr", "must be > 0");
  if (lr_final < 0) bad("lr_final", "must be >= 0");
  find_loss(loss);
  if (input_channels < 1) bad("input_channels", "must be >= 1");
  if (!(input_scale > 0)) bad("input_scale", "must be > 0");
  if (input_noise < 0) bad("input_noise", "must be >= 0");
  if (normalize != "peak" && normalize != "peak_unmasked" && normalize != "sum" && normalize != "fit")
    bad("normalize", "expected fit, peak, peak_unmasked or sum, got '" + normalize + "'");
  if (restarts < 1) bad("restarts", "must be >= 1");
  if (restart_iterations < 1) bad("restart_iterations", "must be >= 1");
  if (ensemble < 1 || ensemble > 64) bad("ensemble", "must be in [1, 64] (1: a single run)");
  if (init != "random" && init != "hio") bad("init", "expected random or hio, got '" + init + "'");
  if (warm_iterations < 0) bad("warm_iterations", "must be >= 0");
  if (patience < 0) bad("patience", "must be >= 0");
  if (!(holdout >= 0 && holdout <= 0.5)) bad("holdout", "must be a fraction in [0, 0.5]");
  if (!(average >= 0 && average < 1)) bad("average", "must be a factor in [0, 1) (0: no averaging)");
  if (!(tv >= 0) || !std::isfinite(tv)) bad("tv", "must be a finite weight >= 0 (0: none)");
  if (!(spectrum_floor >= 0 && spectrum_floor <= 100)) bad("spectrum_floor", "noise sigmas in [0, 100] (0: off)");
  if (!(band_limit <= 100) || !std::isfinite(band_limit)) bad("band_limit", "noise sigmas <= 100 (negative: off)");
  if (refine_iterations < 0) bad("refine_iterations", "must be >= 0 (0: no pixel refinement)");
  if (!(divergence_factor > 1)) bad("divergence_factor", "must be > 1");
  if (threads < 0) bad("threads", "must be >= 0");
  if (polish_iterations < 0) bad("polish_iterations", "must be >= 0 (0: no polish)");
  if (!(polish_tolerance >= 0) || !std::isfinite(polish_tolerance)) bad("polish_tolerance", "must be a finite value >= 0");
  if (output != "sigmoid" && output != "softplus" && output != "relu" && output != "square")
    bad("output", "expected sigmoid, softplus, relu or square, got '" + output + "'");
  if (kernels != "iic" && kernels != "torch") bad("kernels", "expected iic or torch, got '" + kernels + "'");
}

double total_variation_weight(double tv, double noise_error) {
  return tv * std::min(1.0, std::pow(noise_error / kTvReferenceNoise, 2));
}

std::string DipSummary::brief_report() const {
  std::ostringstream s;
  s << "DIP: " << records.size() << " iterations";
  if (ensemble_members > 1) s << " (all " << ensemble_members << " members)";
  s << ", kept iterate" << (ensemble_members > 1 ? " of member " + std::to_string(figures_member) : "") << ": loss "
    << best_loss << " at its iteration " << best_iter << ", " << seconds << " s";
  if (holdout_lags > 0) s << " (chosen by " << holdout_lags << " held-out lags: error " << best_holdout_error << ")";
  if (warm_seconds > 0) s << " (" << warm_seconds << " s warm start)";
  if (ensemble_members > 1)
    s << " over an ensemble of " << ensemble_members << " runs" << (ensemble_side_by_side > 1 ? " side by side" : "")
      << " (spread " << ensemble_spread << ")";
  if (!ensemble_left_out.empty()) {
    s << "; left out of the average, for a held-out error more than " << kFailedMemberRatio << " x the lowest ("
      << *std::min_element(ensemble_holdout_errors.begin(), ensemble_holdout_errors.end()) << "): member";
    for (int m : ensemble_left_out) s << " " << m;
  }
  if (tv_weight > 0) s << "; total-variation weight " << tv_weight << " (for a noise Fourier error of " << noise_error << ")";
  if (refine_ran)
    s << "; pixel refinement: held-out error " << refine_holdout_before << " -> " << refine_holdout_after
      << " at its step " << refine_best_step << " of " << refine_steps
      << (refine_kept ? ", kept" : ", not kept (less than a tenth better)");
  if (band_limited) s << "; band limit removed " << 100 * band_removed_fraction << " % of its energy";
  if (!polish_ran && polish_noise_error > 0)
    s << "; no HIO polish (the data's noise alone gives a Fourier error of " << polish_noise_error << ")";
  if (polish_ran)
    s << "; HIO polish: Fourier error " << polish_fourier_before << " -> " << polish_fourier_after
      << (polished ? ", kept (from " + polish_start + ")" : ", not kept (data not consistent enough)") << " after "
      << polish_attempts << (polish_attempts == 1 ? " attempt" : " attempts");
  s << "; " << termination;
  return s.str();
}

namespace {

torch::Tensor to_tensor(const cv::Mat& m) {
  cv::Mat f;
  m.convertTo(f, CV_32F);
  return torch::from_blob(f.data, {1, 1, f.rows, f.cols}, torch::kFloat32).clone();
}

cv::Mat to_mat(const torch::Tensor& t) {
  auto c = t.detach().to(torch::kFloat64).contiguous().squeeze();
  cv::Mat m(int(c.size(0)), int(c.size(1)), CV_64F);
  std::memcpy(m.data, c.data_ptr<double>(), sizeof(double) * m.total());
  return m;
}

// Every value finite (a float32 tensor): one pass over the values, where
// torch::isfinite(t).all() took five (0.1 ms a step at 64 x 64).
bool all_finite(const torch::Tensor& t) {
  const torch::Tensor c = t.contiguous();
  const float* v = c.data_ptr<float>();
  bool finite = true;
  for (int64_t i = 0, n = c.numel(); i < n; ++i) finite &= std::isfinite(v[i]);
  return finite;
}

}  // namespace

// min_s ||s p - t|| / ||t|| over the lags where `where` is 1 (double precision).
double relative_error(const torch::Tensor& pred, const torch::Tensor& target64, const torch::Tensor& where) {
  const auto p = pred.to(torch::kFloat64), wp = where * p;
  const double pm = (wp * target64).sum().item<double>(), pp = (wp * p).sum().item<double>();
  const double mm = (where * target64 * target64).sum().item<double>();
  const double s = pp > 0 ? std::max(0.0, pm / pp) : 0.0;
  return mm > 0 ? std::sqrt(std::max(0.0, (s * s * pp - 2 * s * pm + mm) / mm)) : 0.0;
}

namespace {

struct Trial {
  UNet net;
  torch::Tensor z;
  std::unique_ptr<FusedAdam> adam;
  uint64_t seed = 0;  // of this trial: its network, z and input noise
  int64_t draws = 0;  // input-noise draws so far
  int64_t roll_r = 0, roll_c = 0;  // the latent's circular shift (recentre_on_torus)
};

// Under a lock: the network's initial weights and z come from LibTorch's
// global generator, which side-by-side ensemble members share.
Trial make_trial(const DipOptions& o, int N, uint64_t seed) {
  static std::mutex global_generator;
  std::lock_guard<std::mutex> lock(global_generator);
  torch::manual_seed(seed);
  UNetOptions uo;
  uo.in_channels(o.input_channels).output(o.output).kernels(o.kernels);
  Trial t{UNet(uo), torch::rand({1, o.input_channels, N, N}) * o.input_scale, nullptr};
  t.adam = std::make_unique<FusedAdam>(t.net->parameters(), o.lr);
  t.seed = seed;
  return t;
}

// One polish attempt: HIO then error reduction from `start` on `support`.
HioSummary polish_attempt(const cv::Mat& ac, const cv::Mat& w, const DipOptions& opt, int N, const cv::Mat& start,
                          const cv::Mat& support) {
  HioOptions ho = opt.hio;
  ho.size = N, ho.iterations = opt.polish_iterations, ho.starts = 1, ho.threads = 1, ho.seed = opt.seed;
  ho.support = "box", ho.support_rows = 0, ho.support_cols = 0, ho.shrinkwrap = false;
  // The keeping rule asks whether the result explains the measured
  // magnitudes themselves, so no noise floor (it is ~0 where it is kept).
  ho.noise_floor = 0;
  ho.trace_every = std::max(1, ho.iterations + ho.er_iterations);  // only the Fourier error is needed
  return solve_hio(ac, ho, w, cv::Mat(), start, support);
}

cv::Mat bright_support(const cv::Mat& start, const cv::Mat& box) {
  cv::Mat support = support_from_image(start);
  if (!box.empty()) support &= box;
  return support;
}

// `m` (rows x cols) centred in a zero (or `fill`) matrix of rows + 2 pad x cols + 2 pad.
cv::Mat pad_centred(const cv::Mat& m, int pad, double fill = 0) {
  cv::Mat out;
  cv::copyMakeBorder(m, out, pad, pad, pad, pad, cv::BORDER_CONSTANT, cv::Scalar(fill));
  return out;
}

// The N x N window of `image` that holds the most of its energy.
cv::Mat brightest_window(const cv::Mat& image, int N) {
  cv::Mat sq = image.mul(image), integral;
  cv::integral(sq, integral, CV_64F);
  double best = -1;
  cv::Point at;
  for (int r = 0; r + N <= image.rows; ++r)
    for (int c = 0; c + N <= image.cols; ++c) {
      const double e = integral.at<double>(r + N, c + N) - integral.at<double>(r, c + N) -
                       integral.at<double>(r + N, c) + integral.at<double>(r, c);
      if (e > best) best = e, at = {c, r};
    }
  return image(cv::Rect(at.x, at.y, N, N)).clone();
}

// The polish on the start's locator set, on a latent grown by N/4 each
// side: the lags beyond the measured ones are zero (the object fits in N),
// and the start sits in the middle, so a part it lacks can be found even
// where the start's own placement in the N x N grid leaves no room for it
// (a glint at the far corner of an off-centre letter). Then the brightest
// N x N window of the polished image is polished once more on the N x N
// grid, whose Fourier error decides: a solution wider than N does not pass.
HioSummary polish_on_locator_set(const cv::Mat& ac, const cv::Mat& w, const DipOptions& opt, int N, const cv::Mat& box,
                                 const cv::Mat& start) {
  const int pad = std::max(1, N / 4), Np = N + 2 * pad;
  const cv::Mat ac_p = pad_centred(ac, 2 * pad), w_p = w.empty() ? w : pad_centred(w, 2 * pad, 1.0);
  const cv::Mat start_p = pad_centred(start, pad);
  cv::Mat support = locator_support(ac_p, start_p);
  if (!box.empty()) support &= pad_centred(box, pad, 255);
  const HioSummary grown = polish_attempt(ac_p, w_p, opt, Np, start_p, support);
  double peak = 0;
  cv::minMaxLoc(grown.best, nullptr, &peak);
  if (grown.interrupted || !(peak > 0)) return grown;
  const cv::Mat window = brightest_window(grown.best, N);
  HioSummary hs = polish_attempt(ac, w, opt, N, window, bright_support(window, box));
  hs.records.insert(hs.records.begin(), grown.records.begin(), grown.records.end());  // the first record is the start's
  return hs;
}

// HIO's result (its rows x cols box at the grid's origin) centred in the
// N x N latent, where the DIP keeps its images.
cv::Mat centred_in_latent(const cv::Mat& hio_best, int rows, int cols) {
  const int N = hio_best.rows;
  cv::Mat centred = cv::Mat::zeros(N, N, CV_64F);
  hio_best(cv::Rect(0, 0, cols, rows)).copyTo(centred(cv::Rect((N - cols) / 2, (N - rows) / 2, cols, rows)));
  return centred;
}

// The polish's last attempt: HIO from its own random starts, as `--method
// hio` runs it (opt.hio: the pipeline gives it the conditioned support's
// box), within the DIP's rows x cols box, and with no noise floor, as
// every attempt. On data this exact the lower Fourier error is the better
// reconstruction, and where the network's result and its members all lie
// in a basin no polish from them leaves (a clean bar target whose members
// stopped at 0.14 and 0.17 of the truth), HIO's multi-start may still find
// the object.
HioOptions own_starts_options(const DipOptions& opt, int N, int rows, int cols) {
  HioOptions ho = opt.hio;
  ho.size = N, ho.seed = opt.seed, ho.noise_floor = 0;
  ho.support = "box";
  ho.support_rows = ho.support_rows > 0 ? std::min(ho.support_rows, rows) : rows;
  ho.support_cols = ho.support_cols > 0 ? std::min(ho.support_cols, cols) : cols;
  ho.trace_every = std::max(1, ho.iterations + ho.er_iterations);  // only the Fourier error is needed
  return ho;
}

// The polish (see DipOptions::polish_iterations); keeps sum.best's peak.
// From each of `starts` (the result, then an ensemble's members: an
// average of two basins can be in neither), first on the start's grown
// bright pixels, then on its locator set (where a part the start lacks can
// be), all within `box` (CV_8U, empty: the whole latent); last, where none
// came within 1 % of the tolerance, HIO's own starts (own_starts_options). Of the attempts
// within the tolerance the one with the lowest Fourier error is kept: a
// stagnated near-twin can come within 1 % where the solution reaches 1e-6,
// so the attempts end early only at 1 % of the tolerance. Data too noisy
// for any attempt to be kept do not come here (finish_result).
void polish(const cv::Mat& ac, const cv::Mat& w, const DipOptions& opt, int N, const cv::Mat& box,
            const std::vector<cv::Mat>& starts, DipSummary& sum) {
  double peak = 0;
  cv::minMaxLoc(sum.best, nullptr, &peak);
  if (!(peak > 0)) return;
  const auto t0 = std::chrono::steady_clock::now();
  sum.polish_fourier_after = 1e300;
  cv::Mat kept;
  const double exact = 0.01 * opt.polish_tolerance;
  // One attempt's outcome (`image`: its result as the DIP's, placed in the
  // latent), kept where its Fourier error is the lowest so far within the tolerance.
  auto consider = [&](const HioSummary& hs, const cv::Mat& image, const std::string& from) {
    if (!sum.polish_ran) sum.polish_fourier_before = hs.records.empty() ? 1.0 : hs.records.front().loss;
    sum.polish_ran = true, ++sum.polish_attempts;
    double hmax = 0;
    cv::minMaxLoc(hs.best, nullptr, &hmax);
    if (hs.interrupted || !(hmax > 0) || !(hs.fourier_error < sum.polish_fourier_after)) return;
    sum.polish_fourier_after = hs.fourier_error;
    if (hs.fourier_error < opt.polish_tolerance) kept = image * (peak / hmax), sum.polish_start = from;
  };
  // Attempt a: start a / 2, on its bright pixels (a even) or its locator set.
  for (size_t a = 0; a < 2 * starts.size() && sum.polish_fourier_after >= exact && !interrupted(); ++a) {
    const size_t k = a / 2;
    const bool locator = a % 2 == 1;
    double start_peak = 0;
    cv::minMaxLoc(starts[k], nullptr, &start_peak);
    if (!(start_peak > 0)) continue;
    const HioSummary hs = locator ? polish_on_locator_set(ac, w, opt, N, box, starts[k])
                                  : polish_attempt(ac, w, opt, N, starts[k], bright_support(starts[k], box));
    consider(hs, hs.best,
             (k == 0 ? std::string("the result") : "ensemble member " + std::to_string(k)) +
                 (locator ? ", on its locator set" : ", on its bright pixels"));
  }
  if (sum.polish_ran && sum.polish_fourier_after >= exact && !interrupted()) {
    const cv::Rect latent_box = box.empty() ? cv::Rect(0, 0, N, N) : cv::boundingRect(box);
    const HioOptions ho = own_starts_options(opt, N, latent_box.height, latent_box.width);
    const HioSummary hs = solve_hio(ac, ho, w);
    consider(hs, centred_in_latent(hs.best, ho.support_rows, ho.support_cols), "HIO's own starts");
  }
  if (!kept.empty()) sum.best = kept, sum.polished = true;
  if (!sum.polish_ran) sum.polish_fourier_after = 0;
  sum.polish_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

namespace {

// The measurement as the loss sees it, on the latent's 2N-1 grid.
struct DipProblem {
  int N = 0;
  cv::Mat ac, w;          // the autocorrelation fitted (floored with spectrum_floor) and mask (empty: all measured)
  cv::Mat ac_measured;    // the same before the floor: the band limit's reference
  // The support box, centred in the latent (the whole latent when not set).
  int box_r = 0, box_c = 0, box_r0 = 0, box_c0 = 0;
  cv::Mat box_mask;       // CV_8U, 255 inside (for the polish); empty: the whole latent
  torch::Tensor box;      // the same as a 0/1 tensor (undefined: the whole latent)
  torch::Tensor target;   // the measurement at unit peak (or sum), float32
  torch::Tensor weight;   // the lags the loss sees: measured less held out (undefined: all)
  torch::Tensor target64, weight64, held64;  // for the errors, in double precision
  // The default data term ("ssim" after the "fit" scale) as one node; null for any other.
  std::shared_ptr<const FittedSsimLoss> fitted_ssim;
  int n_held = 0;
  double noise_error = 0;  // noise_fourier_error of ac_measured
  double tv = 0;           // the total-variation weight for this data
};

// Normalise in double before going to float32, so any dynamic range
// survives. The target is at unit peak (or unit sum); with "fit" the
// prediction is scaled onto it by least squares over the unmasked lags, so
// a masked or biased zero lag does not set the scale.
torch::Tensor normalized_target(const cv::Mat& ac, const cv::Mat& w, double acmax, const DipOptions& opt) {
  double peak_measured = acmax;  // peak_unmasked: over the unmasked lags, as the prediction's
  if (opt.normalize == "peak_unmasked" && !w.empty()) cv::minMaxLoc(ac, nullptr, &peak_measured, nullptr, nullptr, w > 0);
  if (!(peak_measured > 0)) peak_measured = acmax;
  const cv::Mat ac_norm =
      opt.normalize == "sum" ? ac / std::abs(cv::sum(ac)[0] > 0 ? cv::sum(ac)[0] : acmax) : ac / peak_measured;
  return to_tensor(ac_norm);
}

DipProblem make_dip_problem(const cv::Mat& ac_in, const DipOptions& opt, const cv::Mat& mask) {
  DipProblem p;
  const int N = p.N = opt.size > 0 ? opt.size : (ac_in.rows + 1) / 2;
  p.ac = p.ac_measured = crop_center(ac_in, 2 * N - 1, 2 * N - 1);
  p.noise_error = noise_fourier_error(p.ac_measured);
  p.tv = total_variation_weight(opt.tv, p.noise_error);
  if (opt.spectrum_floor > 0) p.ac = floor_power_spectrum(p.ac, opt.spectrum_floor).autocorr;
  p.w = mask.empty() ? cv::Mat() : crop_center(mask, 2 * N - 1, 2 * N - 1);
  double acmax;
  cv::minMaxLoc(p.ac, nullptr, &acmax);
  if (!(acmax > 0)) throw InputError("dip: the autocorrelation has no positive value; nothing to retrieve");
  p.box_r = opt.support_rows > 0 ? opt.support_rows : N, p.box_c = opt.support_cols > 0 ? opt.support_cols : N;
  p.box_r0 = (N - p.box_r) / 2, p.box_c0 = (N - p.box_c) / 2;
  if (p.box_r < N || p.box_c < N) {
    p.box_mask = cv::Mat::zeros(N, N, CV_8U);
    p.box_mask(cv::Rect(p.box_c0, p.box_r0, p.box_c, p.box_r)).setTo(255);
    p.box = to_tensor(p.box_mask) / 255;
  }
  p.target = normalized_target(p.ac, p.w, acmax, opt);
  // The loss sees the measured lags less the held-out ones.
  const cv::Mat measured = p.w.empty() ? cv::Mat::ones(p.ac.size(), CV_64F) : p.w;
  const cv::Mat held = holdout_lags(measured, opt.holdout, opt.seed);
  p.n_held = cv::countNonZero(held);
  p.weight = p.n_held > 0 ? to_tensor(measured - held) : (p.w.empty() ? torch::Tensor() : to_tensor(p.w));
  if (p.n_held > 0) p.held64 = to_tensor(held).to(torch::kFloat64);
  p.target64 = p.target.to(torch::kFloat64);
  if (opt.loss == "ssim" && opt.normalize == "fit") p.fitted_ssim = std::make_shared<FittedSsimLoss>(p.target, p.weight);
  p.weight64 = to_tensor(measured).to(torch::kFloat64);
  return p;
}

// The latent's autocorrelation, scaled onto the target as the loss sees it.
torch::Tensor predicted_autocorr(const DipProblem& p, const DipOptions& opt, const torch::Tensor& l) {
  return opt.normalize == "fit" ? fit_scale(autocorr_torch(l), p.target, p.weight)
                                : normalize_autocorr(autocorr_torch(l), opt.normalize, p.weight);
}

// The loss's data term for the latent l and the prediction it compares
// (the fused kernel for the default loss, else the registry's loss).
std::pair<torch::Tensor, torch::Tensor> data_term(const DipProblem& p, const DipOptions& opt, const LossFn& loss_fn,
                                                  const torch::Tensor& l) {
  torch::Tensor a;
  {
    RECORD_FUNCTION("iic::autocorrelation forward", std::vector<c10::IValue>());
    a = p.fitted_ssim ? autocorr_torch(l) : predicted_autocorr(p, opt, l);
  }
  RECORD_FUNCTION("iic::loss forward", std::vector<c10::IValue>());
  if (!p.fitted_ssim) return {loss_fn(a, p.target, p.weight), a};
  FittedSsimValue v = (*p.fitted_ssim)(a);
  return {v.loss, v.scaled};
}

// Adam's step for the pixel refinement, as a fraction of the result's peak
// (Adam's steps are about this size whatever the gradient's scale): small
// against the peak, so the refinement moves the network's image rather than
// replacing it, and large enough that 1000 steps can raise a point the
// network smoothed to a tenth of its height to its full height (0.001,
// 0.003, 0.01 and 0.03 measured on the pick set, docs/quality.md).
constexpr double kRefineRate = 0.01;

// The refined image replaces the network's only where its held-out error is
// at most this fraction of the network's: an improvement of a tenth or
// more. Smaller ones were as often the estimate's noise fitted (its lags'
// noise is correlated with their fitted neighbours') as detail found; the
// network's failures (a blob for a point cloud) improve by 30-85 %
// (docs/quality.md, "The result refined pixel by pixel").
constexpr double kRefineKeepRatio = 0.9;

// The pixel refinement (DipOptions::refine_iterations): projected Adam on
// the latent's pixels (clamped at 0, zero outside the box), the same data
// term and prior; its iterate with the lowest held-out error replaces the
// result where that error is at most kRefineKeepRatio of the result's.
// Each step's error is that of the iterate its gradient was taken at: no
// extra forward.
void refine_pixels(const DipProblem& p, const DipOptions& opt, DipSummary& sum) {
  double peak = 0;
  if (!sum.best.empty()) cv::minMaxLoc(sum.best, nullptr, &peak);
  if (opt.refine_iterations <= 0 || p.n_held == 0 || !(peak > 0) || sum.interrupted || interrupted()) return;
  const auto t0 = std::chrono::steady_clock::now();
  const LossFn& loss_fn = find_loss(opt.loss).fn;
  torch::Tensor x = (to_tensor(sum.best) / float(peak)).requires_grad_(true);
  torch::optim::Adam adam({x}, torch::optim::AdamOptions(kRefineRate));
  double best = 1e300;
  cv::Mat best_image;
  int k = 0;
  for (; k < opt.refine_iterations && !interrupted(); ++k) {
    adam.zero_grad();
    auto [loss, pred] = data_term(p, opt, loss_fn, x);
    const double e = relative_error(pred.detach(), p.target64, p.held64);
    if (k == 0) sum.refine_holdout_before = e;
    if (e < best) {
      best = e, sum.refine_best_step = k;
      if (k > 0) best_image = to_mat(x) * peak;
    }
    if (opt.patience > 0 && k - sum.refine_best_step >= opt.patience) break;
    if (p.tv > 0) loss = loss + p.tv * relative_total_variation(x);
    if (!std::isfinite(loss.item<double>())) break;
    loss.backward();
    adam.step();
    torch::NoGradGuard ng;
    x.clamp_(0);
    if (p.box.defined()) x.mul_(p.box);
  }
  sum.refine_ran = true;
  sum.refine_steps = k;
  sum.refine_holdout_after = best;
  sum.refine_kept = !best_image.empty() && best <= kRefineKeepRatio * sum.refine_holdout_before;
  if (sum.refine_kept) sum.best = best_image;
  sum.refine_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// The band limit (DipOptions::band_limit), kept only if something of the
// result is left (a result entirely out of band stays as it is).
void restrict_to_measured_band(const DipProblem& p, const DipOptions& opt, DipSummary& sum) {
  const BandLimited b = band_limit_to_spectrum(sum.best, p.ac_measured, opt.band_limit);
  if (b.sigma == 0 || !(cv::norm(b.image, cv::NORM_INF) > 0)) return;
  sum.best = b.image;
  sum.band_limited = true;
  sum.band_removed_fraction = b.removed_fraction;
}

// After the iterations: the pixel refinement, the band limit, then the
// polish (neither after an interrupt) from the result and then from
// `members` (an ensemble's).
void finish_result(const DipProblem& p, const DipOptions& opt, DipSummary& sum,
                   const std::vector<cv::Mat>& members = {}) {
  refine_pixels(p, opt, sum);
  if (opt.band_limit >= 0) restrict_to_measured_band(p, opt, sum);
  if (opt.polish_iterations > 0 && !sum.interrupted && sum.best_iter >= 0 && !interrupted()) {
    // Data whose own noise is above the tolerance cannot keep a polish
    // without fitting that noise: skipped (its seconds are saved).
    // Tolerance 0 (keep nothing) still runs it, to report its errors.
    sum.polish_noise_error = p.noise_error;
    if (opt.polish_tolerance > 0 && sum.polish_noise_error >= opt.polish_tolerance) return;
    std::vector<cv::Mat> starts = {sum.best};
    starts.insert(starts.end(), members.begin(), members.end());
    polish(p.ac, p.w, opt, p.N, p.box_mask, starts, sum);
  }
}

// One run of the self-supervised reconstruction: the restarts, the warm
// start, the iterations with their result and stopping rules, the polish.
class DipRun {
 public:
  // `show_progress` false: no progress line (a member beside others).
  // `together`: the ensemble's shared stop, this run its member `member`.
  DipRun(const DipProblem& p, const DipOptions& opt, const cv::Mat& truth, bool show_progress = true,
         EnsembleStop* together = nullptr, int member = 0)
      : p_(p), opt_(opt), truth_(truth), loss_fn_(find_loss(opt.loss).fn), t0_(std::chrono::steady_clock::now()),
        show_progress_(show_progress), together_(together), member_(member) {
    sum_.termination = "completed all iterations";
    sum_.holdout_lags = p.n_held;
    sum_.noise_error = p.noise_error;
    sum_.tv_weight = p.tv;
  }

  // `finish`: the band limit and the polish (an ensemble finishes its average instead).
  DipSummary solve(bool finish = true) {
    begin();
    for (long it = 0; advance(it); ++it) {
    }
    return end(finish);
  }

  // solve() in steps, for members that take turns on one thread: the
  // restarts and the warm start; then iterations 0, 1, ... while advance()
  // says the run goes on; then its result.
  void begin() {
    choose_trial();
    if (opt_.init == "hio") warm_start_from_hio();
    progress_ = std::make_unique<Progress>("dip", opt_.iterations, "it", show_progress_);
  }
  bool advance(long it) {
    if (it >= opt_.iterations) return false;
    if (together_ && it > 0 && ended_with_the_ensemble(it - 1)) return false;  // not one step too many
    return iteration(it, *progress_);
  }
  DipSummary end(bool finish) {
    if (together_) together_->finished(member_);
    progress_->finish();
    if (sum_.best.empty()) untrained_result();
    if (finish) finish_result(p_, opt_, sum_);
    if (!std::isfinite(best_loss_)) best_loss_ = 1.0;
    sum_.best_loss = best_loss_;
    sum_.seconds = elapsed();
    return sum_;
  }

 private:
  double elapsed() const { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0_).count(); }
  bool validating() const { return p_.n_held > 0; }

  torch::Tensor latent(Trial& t, const torch::Tensor& zin) {
    torch::Tensor l = t.net->forward(zin);
    if (p_.box.defined()) return l * p_.box;  // a box: no shift (the box stays centred)
    return (t.roll_r || t.roll_c) ? torch::roll(l, {t.roll_r, t.roll_c}, {-2, -1}) : l;
  }

  torch::Tensor predicted(const torch::Tensor& l) const { return predicted_autocorr(p_, opt_, l); }
  std::pair<torch::Tensor, torch::Tensor> data_term(const torch::Tensor& l) const {
    return iic::data_term(p_, opt_, loss_fn_, l);
  }

  // One Adam step at rate lr: the loss and the prediction (and the latent).
  std::pair<double, torch::Tensor> step(Trial& t, double lr, torch::Tensor* latent_out) {
    t.adam->set_lr(lr);
    t.adam->zero_grad();
    torch::Tensor zin = t.z;
    // Named scopes for the profiler (iic_bench dip --profile; no cost when off).
    if (opt_.input_noise > 0) {
      RECORD_FUNCTION("iic::input noise", std::vector<c10::IValue>());
      zin = noisy_input(t.z, opt_.input_noise, t.seed, t.draws++);
    }
    torch::Tensor l;
    {
      RECORD_FUNCTION("iic::U-Net forward", std::vector<c10::IValue>());
      l = latent(t, zin);
    }
    auto [loss, pred] = data_term(l);
    {
      RECORD_FUNCTION("iic::loss forward", std::vector<c10::IValue>());
      if (p_.tv > 0) loss = loss + p_.tv * relative_total_variation(l);
    }
    const double v = loss.item<double>();
    if (std::isfinite(v)) {
      {
        RECORD_FUNCTION("iic::backward", std::vector<c10::IValue>());
        loss.backward();
      }
      t.adam->step();
    }
    if (opt_.torus) recentre_on_torus(t, l.detach());  // validate() refuses a box with it
    if (latent_out) *latent_out = l.detach();
    return std::make_pair(v, pred.detach());
  }

  // The latent read as a torus (recon/torus.h): after each step its shift
  // follows the image's circular centre of mass.
  void recentre_on_torus(Trial& t, const torch::Tensor& l) const {
    const int N = p_.N;
    const torch::Tensor img = l.reshape({N, N}).to(torch::kFloat64).contiguous();
    const auto [dr, dc] = recentring_shifts(img.data_ptr<double>(), N);
    t.roll_r = (t.roll_r + dr + N) % N;
    t.roll_c = (t.roll_c + dc + N) % N;
  }

  // Restarts: short trials from different seeds; the one that best
  // predicts the held-out lags (no trial was fitted to them) continues,
  // else the one with the lowest loss.
  void choose_trial() {
    if (opt_.restarts > 1) {
      double best = 1e300;
      for (int r = 0; r < opt_.restarts && !interrupted(); ++r) {
        auto t = std::make_unique<Trial>(make_trial(opt_, p_.N, opt_.seed + 1000003ULL * r));
        double score = 1e300;
        for (int k = 0; k < opt_.restart_iterations && !interrupted(); ++k) {
          auto [v, pred] = step(*t, opt_.lr, nullptr);
          if (k + 1 == opt_.restart_iterations)
            score = validating() ? relative_error(pred, p_.target64, p_.held64) : v;
        }
        if (std::isfinite(score) && score < best) best = score, trial_ = std::move(t);
      }
    }
    if (!trial_) trial_ = std::make_unique<Trial>(make_trial(opt_, p_.N, opt_.seed));
  }

  // Warm start: fit the network's output to an HIO reconstruction (in the
  // sigmoid's linear range), then refine with the autocorrelation loss.
  void warm_start_from_hio() {
    HioOptions ho = opt_.hio;
    ho.size = p_.N;
    ho.seed = opt_.seed;
    ho.support_rows = p_.box_r, ho.support_cols = p_.box_c;
    const HioSummary hs = solve_hio(p_.ac, ho, p_.w);
    double hmax;
    cv::minMaxLoc(hs.best, nullptr, &hmax);
    // HIO's box sits at the origin, the latent's in the centre: move it there.
    const cv::Mat hio_img = centred_in_latent(hs.best, p_.box_r, p_.box_c);
    const torch::Tensor goal = to_tensor(hmax > 0 ? hio_img * (0.8 / hmax) : hio_img);
    for (int k = 0; k < opt_.warm_iterations && !interrupted(); ++k) {
      trial_->adam->zero_grad();
      auto l = latent(*trial_, trial_->z);
      auto loss = (l - goal).square().mean();
      loss.backward();
      trial_->adam->step();
    }
    sum_.warm_seconds = elapsed();
  }

  // The rate at iteration it: cosine decay from lr to lr_final.
  double rate(long it) const {
    if (opt_.lr_final > 0 && opt_.iterations > 1)
      return opt_.lr_final +
             0.5 * (opt_.lr - opt_.lr_final) * (1 + std::cos(M_PI * double(it) / (opt_.iterations - 1)));
    return opt_.lr;
  }

  // One iteration: step, score its candidate, keep it if best, and decide
  // whether to go on (false: interrupted, diverged or converged).
  bool iteration(long it, Progress& progress) {
    if (interrupted()) {
      sum_.interrupted = true;
      sum_.termination = "interrupted (SIGINT) at iteration " + std::to_string(it) + "; best so far kept";
      return false;
    }
    torch::Tensor latent;
    auto [v, pred] = step(*trial_, rate(it), &latent);
    if (!(std::isfinite(v) && all_finite(latent))) {
      sum_.diverged = true;
      sum_.termination = "diverged at iteration " + std::to_string(it) + " (non-finite loss); best iterate kept";
      return false;
    }
    if (it == 0) first_loss_ = v;
    IterationRecord rec;
    rec.iter = it;
    rec.loss = v;
    const double score = score_candidate(latent, pred, v, it, rec);
    rec.seconds = elapsed();
    sum_.records.push_back(rec);
    progress.update(it + 1, v);
    if (opt_.checkpoint_every > 0 && opt_.checkpoint && (it + 1) % opt_.checkpoint_every == 0)
      opt_.checkpoint(sum_.best, it);
    if (diverging(v, it)) return false;
    const bool own_stop = converged(score, it);
    if (!together_) return !own_stop;
    if (own_stop) {
      together_->stopped_itself(member_, it);
      return false;
    }
    together_->reached(member_, it);
    return !ended_with_the_ensemble(it);
  }

  // Past its end under the ensemble's stop, `now` the last iteration run
  // (it may have run ahead before the stop was known: its result is then
  // its best up to the end, MemberRun::stop).
  bool ended_with_the_ensemble(long now) {
    const long end = improvements_.end(*together_, now);
    if (end > now) return false;
    sum_.termination = "ended at iteration " + std::to_string(end) + " with the ensemble (stopped at iteration " +
                       std::to_string(together_->limit()) + "), " + std::to_string(together_->stall()) +
                       " iterations without improving";
    return true;
  }

 public:
  // As a member of an ensemble: the improvements its stop may fall back on.
  KeptIterates take_kept() { return std::move(kept_); }
  Improvements take_improvements() { return std::move(improvements_); }

 private:

  // What this iteration offers as the result (the latent, or with
  // dip.average the moving average of the latents), its data and held-out
  // errors, kept when its score is the best so far. Returns the score: the
  // held-out error when lags are held out, else the candidate's loss.
  double score_candidate(const torch::Tensor& latent, torch::Tensor pred, double v, long it, IterationRecord& rec) {
    double held_error = -1, candidate_loss = v;
    torch::Tensor candidate = latent;
    {
      torch::NoGradGuard ng;
      if (opt_.average > 0) {
        averaged_ = averaged_.defined() ? averaged_ * opt_.average + latent * (1 - opt_.average) : latent.clone();
        candidate = averaged_;
        pred = predicted(candidate);
        candidate_loss = loss_fn_(pred, p_.target, p_.weight).item<double>();
      }
      // data error: min_s ||s p - m|| / ||m|| on the normalised arrays, every measured lag.
      const torch::Tensor pred64 = pred.to(torch::kFloat64);  // once for both errors
      rec.data_error = relative_error(pred64, p_.target64, p_.weight64);
      if (validating()) rec.holdout_error = held_error = relative_error(pred64, p_.target64, p_.held64);
    }
    const double score = validating() ? held_error : candidate_loss;
    min_loss_ = std::min(min_loss_, v);
    if (score < best_score_) {
      best_score_ = score, best_loss_ = candidate_loss;
      sum_.best = to_mat(candidate);
      sum_.best_iter = it;
      sum_.best_holdout_error = held_error;
      if (together_) keep_for_the_ensemble(it, candidate_loss, held_error);
    }
    if (!truth_.empty()) rec.image_error = registrar_(to_mat(candidate)).error;
    return score;
  }

  // An improvement the ensemble's stop may fall back on (the best itself is
  // float32 from the network, so kept as float32 without rounding).
  void keep_for_the_ensemble(long it, double loss, double held_error) {
    KeptIterate k;
    k.iter = it, k.loss = loss, k.holdout_error = held_error;
    sum_.best.convertTo(k.image, CV_32F);
    kept_.add(std::move(k), together_->settled());
  }

  // Divergence: far above both the start and the best for 50 iterations in a row.
  bool diverging(double v, long it) {
    above_ = (v > std::max(1.5 * first_loss_, opt_.divergence_factor * min_loss_)) ? above_ + 1 : 0;
    if (above_ < 50) return false;
    sum_.diverged = true;
    sum_.termination =
        "diverged at iteration " + std::to_string(it) + " (loss far above its best for 50 iterations); best iterate kept";
    return true;
  }

  // The stopping rule: no relative improvement of the score by `tolerance` in `patience` iterations.
  bool converged(double score, long it) {
    if (opt_.patience <= 0) return false;
    if (score < last_improve_ * (1 - opt_.tolerance)) {
      last_improve_ = score;
      improvements_.add(it);
      return false;
    }
    if (it - improvements_.last() < opt_.patience) return false;
    sum_.termination = std::string("converged: no relative improvement of the ") +
                       (validating() ? "held-out error" : "loss") + " by " + std::to_string(opt_.tolerance) + " in " +
                       std::to_string(opt_.patience) + " iterations";
    return true;
  }

  // No iteration ran (0 iterations or an immediate stop): the network's
  // initial output, so the caller still has an image.
  void untrained_result() {
    torch::NoGradGuard ng;
    sum_.best = to_mat(latent(*trial_, trial_->z));
    sum_.best_iter = -1;
    if (opt_.iterations == 0) sum_.termination = "zero iterations requested: the untrained network's output";
    best_loss_ = loss_fn_(predicted(to_tensor(sum_.best)), p_.target, p_.weight).item<double>();
  }

  const DipProblem& p_;
  const DipOptions& opt_;
  const cv::Mat& truth_;
  const LossFn& loss_fn_;
  const std::chrono::steady_clock::time_point t0_;
  const bool show_progress_;
  EnsembleStop* const together_;
  const int member_;
  std::unique_ptr<Progress> progress_;
  KeptIterates kept_;  // with `together_`: the improvements it may fall back on
  Improvements improvements_;  // the stopping rule's (and the ensemble's stop's)
  DipSummary sum_;
  std::unique_ptr<Trial> trial_;
  torch::Tensor averaged_;  // dip.average's moving average of the outputs
  TruthRegistrar registrar_{truth_};  // the trace's image errors
  double best_loss_ = 1e300, min_loss_ = 1e300, first_loss_ = 0, last_improve_ = 1e300, best_score_ = 1e300;
  int above_ = 0;
};

// How many ensemble members run side by side: one per thread, at most all
// of them. A member's steps are small (64 x 64) and parallelise poorly, so
// two one-thread members side by side take about the wall time of one
// two-thread run (docs/reconstruction.md). With one thread: they take turns on it.
int members_side_by_side(const DipOptions& opt) { return std::max(1, std::min(opt.ensemble, torch_threads())); }

// From the ensemble's stop, a member ends once it has gone patience /
// kStallDivisor iterations without improving (a quarter: chosen by replaying rules on
// the pick set's traces, docs/quality.md "The ensemble stops with its first
// member"; the whole patience would be each member to its own stop).
constexpr int kStallDivisor = 4;

// At most this many members take turns on one thread (each holds its
// network, Adam's moments and activations in memory at once).
constexpr int kMembersTakingTurns = 4;

// An ensemble member's run and the improvements it may fall back on.
struct MemberRun {
  DipSummary summary;
  KeptIterates kept;
  Improvements improvements;
  double started = 0;  // its start in the ensemble's time (its records' seconds are since then)

  // Its end under the ensemble's stop (its last iteration where it ran out
  // of iterations, or was interrupted or diverged, first); its result
  // becomes its best iterate up to there.
  long stop(const EnsembleStop& together) {
    const long last = long(summary.records.size()) - 1;
    const long end = std::min(improvements.end(together, last), last);
    const KeptIterate* k = kept.at(end);
    if (k && k->iter != summary.best_iter) {
      k->image.convertTo(summary.best, CV_64F);
      summary.best_iter = k->iter, summary.best_loss = k->loss, summary.best_holdout_error = k->holdout_error;
    }
    return end;
  }
};

// Members [first, first + count) on `lanes` threads of `threads` intra-op
// threads each, stopping together (`together`). Where a lane has several
// members they take turns, an iteration each, so that the ensemble's stop
// ends them all at about the same time (one after the other, a member
// would run to its own stop before the next began). Only the first shows
// progress and checkpoints. Results in member order; a member's exception
// is rethrown.
std::vector<MemberRun> run_members(const DipProblem& p, const DipOptions& opt, const cv::Mat& truth, int first,
                                   int count, int lanes, int threads, EnsembleStop& together) {
  std::vector<DipOptions> options(static_cast<size_t>(count), opt);
  for (int i = 0; i < count; ++i) {
    options[size_t(i)].seed = opt.seed + uint64_t(first + i);  // the held-out lags stay those of opt.seed (in p)
    if (i > 0) options[size_t(i)].checkpoint = nullptr;
  }
  std::vector<MemberRun> out(static_cast<size_t>(count));
  std::vector<std::exception_ptr> failed(static_cast<size_t>(lanes));
  auto lane = [&](int l) {
    try {
      if (lanes > 1) {
        at::internal::lazy_init_num_threads();  // then this thread's own count
        at::set_num_threads(threads);
      }
      std::vector<std::unique_ptr<DipRun>> runs;
      for (int i = l; i < count; i += lanes)
        runs.push_back(std::make_unique<DipRun>(p, options[size_t(i)], truth, i == 0, &together, first + i));
      for (auto& r : runs) r->begin();
      std::vector<bool> going(runs.size(), true);
      for (long it = 0; std::find(going.begin(), going.end(), true) != going.end(); ++it)
        for (size_t k = 0; k < runs.size(); ++k)
          if (going[k]) going[k] = runs[k]->advance(it);
      for (size_t k = 0; k < runs.size(); ++k) {
        MemberRun& m = out[size_t(l) + k * size_t(lanes)];
        m.summary = runs[k]->end(false);
        m.kept = runs[k]->take_kept();
        m.improvements = runs[k]->take_improvements();
      }
    } catch (...) {
      failed[size_t(l)] = std::current_exception();
    }
  };
  if (lanes == 1) {
    lane(0);
  } else {
    std::vector<std::thread> workers;
    for (int l = 0; l < lanes; ++l) workers.emplace_back(lane, l);
    for (auto& w : workers) w.join();
  }
  for (const auto& e : failed)
    if (e) std::rethrow_exception(e);
  return out;
}

// DipOptions::ensemble: the members (side by side where there are threads
// for it; an interrupt keeps the members so far), their registered
// average, then the finishing steps on it. Records are the members' in
// order (`start` = member), their seconds the wall time since the ensemble
// began, so members that ran side by side overlap in time.
DipSummary solve_ensemble(const DipProblem& p, const DipOptions& opt, const cv::Mat& truth) {
  const auto t0 = std::chrono::steady_clock::now();
  auto since_start = [&] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(); };
  const int threads = torch_threads(), side = members_side_by_side(opt);
  DipSummary sum;
  sum.ensemble_side_by_side = side;
  EnsembleStop together(opt.ensemble, opt.patience > 0 ? opt.patience : LONG_MAX,
                        opt.patience / kStallDivisor);
  std::vector<MemberRun> runs;
  const int batch_size = side * kMembersTakingTurns;
  for (int first = 0; first < opt.ensemble; first += batch_size) {
    const double offset = since_start();
    const int count = std::min(batch_size, opt.ensemble - first);
    std::vector<MemberRun> batch =
        run_members(p, opt, truth, first, count, std::min(side, count), std::max(1, threads / side), together);
    bool interrupted = false;
    for (auto& r : batch) {
      interrupted = interrupted || r.summary.interrupted;
      r.started = offset;
      runs.push_back(std::move(r));
    }
    if (interrupted) break;
  }
  if (side > 1) at::set_num_threads(threads);  // the members set it for their own threads
  const long limit = together.limit();
  std::vector<cv::Mat> members;
  std::vector<size_t> member_run;  // each member's run
  long iter_offset = 0;
  for (size_t k = 0; k < runs.size(); ++k) {
    sum.ensemble_member_ends.push_back(runs[k].stop(together));
    const DipSummary& s = runs[k].summary;
    for (auto r : s.records) {
      r.iter += iter_offset, r.seconds += runs[k].started, r.start = int(k);
      sum.records.push_back(r);
    }
    iter_offset += long(s.records.size());
    if (k == 0) {  // the first member's image stands for the result until the members are averaged
      sum.best = s.best, sum.holdout_lags = s.holdout_lags;
      sum.noise_error = s.noise_error, sum.tv_weight = s.tv_weight;
    }
    sum.termination = s.termination, sum.interrupted = sum.interrupted || s.interrupted;
    sum.diverged = sum.diverged || s.diverged;
    double peak = 0;
    cv::minMaxLoc(s.best, nullptr, &peak);
    if (peak > 0) {
      members.push_back(s.best), member_run.push_back(k);
      sum.ensemble_holdout_errors.push_back(s.best_holdout_error);
    }
  }
  if (limit != LONG_MAX) {
    sum.ensemble_stop_iteration = limit, sum.ensemble_stop_member = together.limiting_member() + 1;
    sum.termination = runs[size_t(together.limiting_member())].summary.termination + " (member " +
                      std::to_string(sum.ensemble_stop_member) + ", at its iteration " + std::to_string(limit) +
                      "; the others ended once " + std::to_string(together.stall()) +
                      " iterations without improving from there)";
  }
  std::vector<cv::Mat> averaged;
  size_t quoted = 0;  // the run whose kept iterate the loss and the held-out error quote: the first averaged
  if (members.size() > 1) {
    const EnsembleAverage a = average_members(members, sum.ensemble_holdout_errors);
    sum.best = a.mean, sum.ensemble_spread = a.spread;
    for (size_t k : a.averaged) averaged.push_back(members[k]);
    for (size_t k : a.left_out) sum.ensemble_left_out.push_back(int(member_run[k]) + 1);
    quoted = member_run[a.averaged.front()];
  }
  if (!runs.empty()) {
    const DipSummary& s = runs[quoted].summary;
    sum.best_iter = s.best_iter, sum.best_loss = s.best_loss, sum.best_holdout_error = s.best_holdout_error;
    sum.figures_member = int(quoted) + 1;
  }
  sum.ensemble_members = int(members.size());
  finish_result(p, opt, sum, averaged.size() > 1 ? averaged : std::vector<cv::Mat>{});
  sum.seconds = since_start();
  return sum;
}

}  // namespace

DipSummary solve_dip(const cv::Mat& ac_in, const DipOptions& opt, const cv::Mat& mask, const cv::Mat& truth) {
  if (ac_in.empty() || ac_in.type() != CV_64FC1 || ac_in.rows != ac_in.cols || ac_in.rows % 2 == 0)
    throw InputError("dip: expected a square, odd-sized, centred autocorrelation");
  opt.validate(ac_in.rows);
  set_torch_threads(opt.threads);
  keep_freed_memory_for_reuse();
  const DipProblem problem = make_dip_problem(ac_in, opt, mask);
  if (opt.ensemble <= 1) return DipRun(problem, opt, truth).solve();
  return solve_ensemble(problem, opt, truth);
}

}  // namespace iic
