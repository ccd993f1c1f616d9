#include "recon/dip.h"

#include <ATen/Parallel.h>

#include <chrono>
#include <cmath>
#include <sstream>

#include "io/config.h"
#include "io/error.h"
#include "io/heap_reuse.h"
#include "io/interrupt.h"
#include "io/progress.h"
#include "losses/losses.h"
#include "net/unet.h"
#include "physics/autocorr.h"
#include "recon/dip_model.h"
#include "recon/fused_adam.h"
#include "recon/metrics.h"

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

namespace {

uint64_t splitmix64(uint64_t x) {
  x += 0x9E3779B97F4A7C15ULL;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ULL;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBULL;
  return x ^ (x >> 31);
}

}  // namespace

torch::Tensor noisy_input(const torch::Tensor& z, double sigma, uint64_t seed, int64_t draw) {
  // A fixed number of chunks, whatever the thread count, so the values do
  // not depend on it; each drawn by LibTorch's own Gaussian sampler.
  constexpr int64_t kChunks = 8;
  const torch::Tensor zc = z.contiguous().view(-1);
  torch::Tensor out = torch::empty_like(zc);
  const int64_t n = zc.numel(), per = (n + kChunks - 1) / kChunks;
  at::parallel_for(0, kChunks, 1, [&](int64_t b, int64_t e) {
    for (int64_t c = b; c < e; ++c) {
      const int64_t lo = c * per, len = std::min(per, n - lo);
      if (len <= 0) continue;
      auto gen = at::make_generator<at::CPUGeneratorImpl>(splitmix64(splitmix64(seed ^ splitmix64(uint64_t(draw))) + uint64_t(c)));
      torch::Tensor part = out.narrow(0, lo, len);
      part.normal_(0.0, sigma, gen);
      part.add_(zc.narrow(0, lo, len));
    }
  });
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
      {"restarts", "int", default_text(d.restarts), "> 1: that many short trials from different seeds; the lowest loss continues"},
      {"restart_iterations", "int", default_text(d.restart_iterations), "length of each restart trial"},
      {"init", "string", default_text(d.init), "random, or hio: first fit the output to an HIO reconstruction"},
      {"warm_iterations", "int", default_text(d.warm_iterations), "iterations of that fit (init: hio)"},
      {"threads", "int", default_text(d.threads), "LibTorch threads (0: as the process set them; `--threads`)"},
      {"patience", "int", default_text(d.patience), "stop when the watched error has not improved for this many iterations (0: never)"},
      {"tolerance", "number", default_text(d.tolerance), "relative improvement that counts for the stopping rule"},
      {"divergence_factor", "number", default_text(d.divergence_factor), "a loss this far above its best for 50 iterations: diverged, stop with the best"},
      {"checkpoint_every", "int", default_text(d.checkpoint_every), "> 0: write the best image so far every so many iterations"},
      {"support_rows", "int", default_text(d.support_rows), "> 0: zero the latent outside a centred box of this many rows (0: all N)"},
      {"support_cols", "int", default_text(d.support_cols), "the same for columns"},
      {"polish_iterations", "int", default_text(d.polish_iterations), "HIO iterations of the polish from the result (0: no polish)"},
      {"polish_tolerance", "number", default_text(d.polish_tolerance), "the polish is kept only below this relative Fourier error"},
      {"kernels", "string", default_text(d.kernels), "iic (oneDNN called directly) or torch (LibTorch's modules): the same network"},
      {"holdout", "number", default_text(d.holdout), "fraction of the measured lags held out of the loss to choose the result and stop (0: lowest loss)"},
      {"average", "number", default_text(d.average), "in (0, 1): the result is a moving average of the outputs with this factor (0: the output itself)"},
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
  o.size = int(s.get_int("size", o.size));
  o.iterations = int(s.get_int("iterations", o.iterations));
  o.lr = s.get_double("lr", o.lr);
  o.lr_final = s.get_double("lr_final", o.lr_final);
  o.loss = s.get_string("loss", o.loss);
  o.seed = uint64_t(s.get_int("seed", long(o.seed)));
  o.input_channels = int(s.get_int("input_channels", o.input_channels));
  o.input_scale = s.get_double("input_scale", o.input_scale);
  o.input_noise = s.get_double("input_noise", o.input_noise);
  o.output = s.get_string("output", o.output);
  o.kernels = s.get_string("kernels", o.kernels);
  o.normalize = s.get_string("normalize", o.normalize);
  o.restarts = int(s.get_int("restarts", o.restarts));
  o.restart_iterations = int(s.get_int("restart_iterations", o.restart_iterations));
  o.init = s.get_string("init", o.init);
  o.warm_iterations = int(s.get_int("warm_iterations", o.warm_iterations));
  o.threads = int(s.get_int("threads", o.threads));
  o.support_rows = int(s.get_int("support_rows", o.support_rows));
  o.support_cols = int(s.get_int("support_cols", o.support_cols));
  o.holdout = s.get_double("holdout", o.holdout);
  o.average = s.get_double("average", o.average);
  o.patience = int(s.get_int("patience", o.patience));
  o.tolerance = s.get_double("tolerance", o.tolerance);
  o.divergence_factor = s.get_double("divergence_factor", o.divergence_factor);
  o.checkpoint_every = int(s.get_int("checkpoint_every", o.checkpoint_every));
  o.polish_iterations = int(s.get_int("polish_iterations", o.polish_iterations));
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
  if (iterations < 0) bad("iterations", "must be >= 0");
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
  if (init != "random" && init != "hio") bad("init", "expected random or hio, got '" + init + "'");
  if (warm_iterations < 0) bad("warm_iterations", "must be >= 0");
  if (patience < 0) bad("patience", "must be >= 0");
  if (!(holdout >= 0 && holdout <= 0.5)) bad("holdout", "must be a fraction in [0, 0.5]");
  if (!(average >= 0 && average < 1)) bad("average", "must be a factor in [0, 1) (0: no averaging)");
  if (!(divergence_factor > 1)) bad("divergence_factor", "must be > 1");
  if (threads < 0) bad("threads", "must be >= 0");
  if (polish_iterations < 0) bad("polish_iterations", "must be >= 0 (0: no polish)");
  if (!(polish_tolerance >= 0) || !std::isfinite(polish_tolerance)) bad("polish_tolerance", "must be a finite value >= 0");
  if (output != "sigmoid" && output != "softplus" && output != "relu" && output != "square")
    bad("output", "expected sigmoid, softplus, relu or square, got '" + output + "'");
  if (kernels != "iic" && kernels != "torch") bad("kernels", "expected iic or torch, got '" + kernels + "'");
}

std::string DipSummary::brief_report() const {
  std::ostringstream s;
  s << "DIP: " << records.size() << " iterations, best loss " << best_loss << " at iteration " << best_iter << ", "
    << seconds << " s";
  if (holdout_lags > 0) s << " (chosen by " << holdout_lags << " held-out lags: error " << best_holdout_error << ")";
  if (warm_seconds > 0) s << " (" << warm_seconds << " s warm start)";
  if (polish_ran)
    s << "; HIO polish: Fourier error " << polish_fourier_before << " -> " << polish_fourier_after
      << (polished ? ", kept" : ", not kept (data not consistent enough)");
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
};

Trial make_trial(const DipOptions& o, int N, uint64_t seed) {
  torch::manual_seed(seed);
  UNetOptions uo;
  uo.in_channels(o.input_channels).output(o.output).kernels(o.kernels);
  Trial t{UNet(uo), torch::rand({1, o.input_channels, N, N}) * o.input_scale, nullptr};
  t.adam = std::make_unique<FusedAdam>(t.net->parameters(), o.lr);
  t.seed = seed;
  return t;
}

// The polish (see DipOptions::polish_iterations); keeps sum.best's peak.
// `box`: the latent's support box (CV_8U, empty: all of it); the polish's
// support is the latent's grown bright pixels within it.
void polish(const cv::Mat& ac, const cv::Mat& w, const DipOptions& opt, int N, const cv::Mat& box, DipSummary& sum) {
  double peak = 0;
  cv::minMaxLoc(sum.best, nullptr, &peak);
  if (!(peak > 0)) return;
  const auto t0 = std::chrono::steady_clock::now();
  HioOptions ho = opt.hio;
  ho.size = N, ho.iterations = opt.polish_iterations, ho.starts = 1, ho.threads = 1, ho.seed = opt.seed;
  ho.support = "box", ho.support_rows = 0, ho.support_cols = 0, ho.shrinkwrap = false;
  // The keeping rule asks whether the result explains the measured
  // magnitudes themselves, so no noise floor (it is ~0 where it is kept).
  ho.noise_floor = 0;
  ho.trace_every = std::max(1, ho.iterations + ho.er_iterations);  // only the Fourier error is needed
  cv::Mat support = support_from_image(sum.best);
  if (!box.empty()) support &= box;
  const HioSummary hs = solve_hio(ac, ho, w, cv::Mat(), sum.best, support);
  sum.polish_ran = true;
  sum.polish_fourier_before = hs.records.empty() ? 1.0 : hs.records.front().loss;
  sum.polish_fourier_after = hs.fourier_error;
  double hmax = 0;
  cv::minMaxLoc(hs.best, nullptr, &hmax);
  if (!hs.interrupted && hmax > 0 && hs.fourier_error < opt.polish_tolerance) {
    sum.best = hs.best * (peak / hmax);
    sum.polished = true;
  }
  sum.polish_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

DipSummary solve_dip(const cv::Mat& ac_in, const DipOptions& opt, const cv::Mat& mask, const cv::Mat& truth) {
  if (ac_in.empty() || ac_in.type() != CV_64FC1 || ac_in.rows != ac_in.cols || ac_in.rows % 2 == 0)
    throw InputError("dip: expected a square, odd-sized, centred autocorrelation");
  opt.validate(ac_in.rows);
  set_torch_threads(opt.threads);
  keep_freed_memory_for_reuse();
  const int N = opt.size > 0 ? opt.size : (ac_in.rows + 1) / 2;
  const cv::Mat ac = crop_center(ac_in, 2 * N - 1, 2 * N - 1);
  const cv::Mat w = mask.empty() ? cv::Mat() : crop_center(mask, 2 * N - 1, 2 * N - 1);
  double acmax;
  cv::minMaxLoc(ac, nullptr, &acmax);
  if (!(acmax > 0)) throw InputError("dip: the autocorrelation has no positive value; nothing to retrieve");
  // The support box, centred in the latent (undefined: the whole latent).
  const int box_r = opt.support_rows > 0 ? opt.support_rows : N, box_c = opt.support_cols > 0 ? opt.support_cols : N;
  const int box_r0 = (N - box_r) / 2, box_c0 = (N - box_c) / 2;
  cv::Mat box_mask;  // CV_8U, 255 inside (for the polish); empty: the whole latent
  torch::Tensor box;
  if (box_r < N || box_c < N) {
    box_mask = cv::Mat::zeros(N, N, CV_8U);
    box_mask(cv::Rect(box_c0, box_r0, box_c, box_r)).setTo(255);
    box = to_tensor(box_mask) / 255;
  }
  auto latent = [&](Trial& t, const torch::Tensor& zin) {
    torch::Tensor l = t.net->forward(zin);
    return box.defined() ? l * box : l;
  };
  // Normalise in double before going to float32, so any dynamic range survives.
  // The target is at unit peak (or unit sum); with "fit" the prediction is
  // scaled onto it by least squares over the unmasked lags, so a masked or
  // biased zero lag does not set the scale.
  double peak_measured = acmax;  // peak_unmasked: over the unmasked lags, as the prediction's
  if (opt.normalize == "peak_unmasked" && !w.empty()) cv::minMaxLoc(ac, nullptr, &peak_measured, nullptr, nullptr, w > 0);
  if (!(peak_measured > 0)) peak_measured = acmax;
  const cv::Mat ac_norm =
      opt.normalize == "sum" ? ac / std::abs(cv::sum(ac)[0] > 0 ? cv::sum(ac)[0] : acmax) : ac / peak_measured;
  const torch::Tensor target = to_tensor(ac_norm);
  // The loss sees the measured lags less the held-out ones.
  const cv::Mat measured = w.empty() ? cv::Mat::ones(ac.size(), CV_64F) : w;
  const cv::Mat held = holdout_lags(measured, opt.holdout, opt.seed);
  const int n_held = cv::countNonZero(held);
  const bool validate = n_held > 0;
  const torch::Tensor weight = validate ? to_tensor(measured - held) : (w.empty() ? torch::Tensor() : to_tensor(w));
  const torch::Tensor held64 = validate ? to_tensor(held).to(torch::kFloat64) : torch::Tensor();
  const LossFn& loss_fn = find_loss(opt.loss).fn;
  // For the per-iteration data error (double precision), computed once.
  const torch::Tensor target64 = target.to(torch::kFloat64);
  const torch::Tensor weight64 = to_tensor(measured).to(torch::kFloat64);

  DipSummary sum;
  sum.termination = "completed all iterations";
  sum.holdout_lags = n_held;
  const auto t0 = std::chrono::steady_clock::now();
  auto elapsed = [&] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(); };

  // The latent's autocorrelation, scaled onto the target as the loss sees it.
  auto predicted = [&](const torch::Tensor& l) {
    return opt.normalize == "fit" ? fit_scale(autocorr_torch(l), target, weight)
                                  : normalize_autocorr(autocorr_torch(l), opt.normalize, weight);
  };
  auto step = [&](Trial& t, double lr, torch::Tensor* latent_out) {
    t.adam->set_lr(lr);
    t.adam->zero_grad();
    torch::Tensor zin = t.z;
    if (opt.input_noise > 0) zin = noisy_input(t.z, opt.input_noise, t.seed, t.draws++);
    const torch::Tensor l = latent(t, zin);
    const torch::Tensor pred = predicted(l);
    torch::Tensor loss = loss_fn(pred, target, weight);
    const double v = loss.item<double>();
    if (std::isfinite(v)) {
      loss.backward();
      t.adam->step();
    }
    if (latent_out) *latent_out = l.detach();
    return std::make_pair(v, pred.detach());
  };

  // Restarts: short trials from different seeds; the one with the lowest loss continues.
  std::unique_ptr<Trial> trial;
  if (opt.restarts > 1) {
    double best = 1e300;
    for (int r = 0; r < opt.restarts && !interrupted(); ++r) {
      auto t = std::make_unique<Trial>(make_trial(opt, N, opt.seed + 1000003ULL * r));
      double last = 1e300;
      for (int k = 0; k < opt.restart_iterations && !interrupted(); ++k) last = step(*t, opt.lr, nullptr).first;
      if (std::isfinite(last) && last < best) best = last, trial = std::move(t);
    }
  }
  if (!trial) trial = std::make_unique<Trial>(make_trial(opt, N, opt.seed));

  if (opt.init == "hio") {
    // Warm start: fit the network's output to an HIO reconstruction (in
    // the sigmoid's linear range), then refine with the autocorrelation loss.
    HioOptions ho = opt.hio;
    ho.size = N;
    ho.seed = opt.seed;
    ho.support_rows = box_r, ho.support_cols = box_c;
    const HioSummary hs = solve_hio(ac, ho, w);
    double hmax;
    cv::minMaxLoc(hs.best, nullptr, &hmax);
    // HIO's box sits at the origin, the latent's in the centre: move it there.
    cv::Mat hio_img = cv::Mat::zeros(N, N, CV_64F);
    hs.best(cv::Rect(0, 0, box_c, box_r)).copyTo(hio_img(cv::Rect(box_c0, box_r0, box_c, box_r)));
    const torch::Tensor goal = to_tensor(hmax > 0 ? hio_img * (0.8 / hmax) : hio_img);
    for (int k = 0; k < opt.warm_iterations && !interrupted(); ++k) {
      trial->adam->zero_grad();
      auto l = latent(*trial, trial->z);
      auto loss = (l - goal).square().mean();
      loss.backward();
      trial->adam->step();
    }
    sum.warm_seconds = elapsed();
  }

  const bool with_truth = !truth.empty();
  Progress progress("dip", opt.iterations);
  double best_loss = 1e300, min_loss = 1e300, first_loss = 0, last_improve = 1e300, best_score = 1e300;
  long last_improve_it = 0;
  int above = 0;
  torch::Tensor averaged;  // dip.average's moving average of the outputs
  for (long it = 0; it < opt.iterations; ++it) {
    if (interrupted()) {
      sum.interrupted = true;
      sum.termination = "interrupted (SIGINT) at iteration " + std::to_string(it) + "; best so far kept";
      break;
    }
    double lr = opt.lr;
    if (opt.lr_final > 0 && opt.iterations > 1)
      lr = opt.lr_final + 0.5 * (opt.lr - opt.lr_final) * (1 + std::cos(M_PI * double(it) / (opt.iterations - 1)));
    torch::Tensor latent;
    auto [v, pred] = step(*trial, lr, &latent);
    const bool finite = std::isfinite(v) && torch::isfinite(latent).all().item<bool>();
    if (!finite) {
      sum.diverged = true;
      sum.termination = "diverged at iteration " + std::to_string(it) + " (non-finite loss); best iterate kept";
      break;
    }
    if (it == 0) first_loss = v;
    IterationRecord rec;
    rec.iter = it;
    rec.loss = v;
    double held_error = -1, candidate_loss = v;
    torch::Tensor candidate = latent;  // what this iteration offers as the result
    {
      torch::NoGradGuard ng;
      if (opt.average > 0) {
        averaged = averaged.defined() ? averaged * opt.average + latent * (1 - opt.average) : latent.clone();
        candidate = averaged;
        pred = predicted(candidate);
        candidate_loss = loss_fn(pred, target, weight).item<double>();
      }
      // data error: min_s ||s p - m|| / ||m|| on the normalised arrays, every measured lag.
      rec.data_error = relative_error(pred, target64, weight64);
      if (validate) rec.holdout_error = held_error = relative_error(pred, target64, held64);
    }
    // The result: the lowest held-out error when lags are held out, else the lowest loss.
    const double score = validate ? held_error : candidate_loss;
    min_loss = std::min(min_loss, v);
    if (score < best_score) {
      best_score = score, best_loss = candidate_loss;
      sum.best = to_mat(candidate);
      sum.best_iter = it;
      sum.best_holdout_error = held_error;
    }
    if (with_truth) rec.image_error = register_to_truth(to_mat(candidate), truth).error;
    rec.seconds = elapsed();
    sum.records.push_back(rec);
    progress.update(it + 1, v);
    if (opt.checkpoint_every > 0 && opt.checkpoint && (it + 1) % opt.checkpoint_every == 0) opt.checkpoint(sum.best, it);
    // Divergence: far above both the start and the best for 50 iterations in a row.
    above = (v > std::max(1.5 * first_loss, opt.divergence_factor * min_loss)) ? above + 1 : 0;
    if (above >= 50) {
      sum.diverged = true;
      sum.termination = "diverged at iteration " + std::to_string(it) + " (loss far above its best for 50 iterations); best iterate kept";
      break;
    }
    if (opt.patience > 0) {
      if (score < last_improve * (1 - opt.tolerance)) last_improve = score, last_improve_it = it;
      else if (it - last_improve_it >= opt.patience) {
        sum.termination = std::string("converged: no relative improvement of the ") +
                          (validate ? "held-out error" : "loss") + " by " + std::to_string(opt.tolerance) + " in " +
                          std::to_string(opt.patience) + " iterations";
        break;
      }
    }
  }
  progress.finish();
  if (sum.best.empty()) {
    // No iteration ran (0 iterations or an immediate stop): report the
    // network's initial output so the caller still has an image.
    torch::NoGradGuard ng;
    sum.best = to_mat(latent(*trial, trial->z));
    sum.best_iter = -1;
    if (opt.iterations == 0) sum.termination = "zero iterations requested: the untrained network's output";
    best_loss = loss_fn(predicted(to_tensor(sum.best)), target, weight).item<double>();
  }
  if (opt.polish_iterations > 0 && !sum.interrupted && sum.best_iter >= 0 && !interrupted())
    polish(ac, w, opt, N, box_mask, sum);
  if (!std::isfinite(best_loss)) best_loss = 1.0;
  sum.best_loss = best_loss;
  sum.seconds = elapsed();
  return sum;
}

}  // namespace iic
