#pragma once
// The self-supervised reconstruction (paper Sec. 4, a deep image prior): a
// U-Net maps a fixed random tensor z to a latent image l >= 0; the physical
// model computes l's autocorrelation; a loss compares it with the measured
// one; Adam updates the weights. Options / Summary / Solve after Ceres. No
// LibTorch in this header: the CLI includes it.
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "recon/hio.h"
#include "io/config_reference.h"
#include "recon/trace.h"

namespace iic {

class ConfigSection;

struct DipOptions {
  int size = 0;                 // latent N; 0: (M+1)/2 for an M x M autocorrelation
  // > 0: the latent is zero outside a centred support_rows x support_cols
  // box (0: all N). Off by default: measured worse on noisy simulated
  // glyphs (README), where the object's freedom to move seems to help.
  int support_rows = 0, support_cols = 0;
  // The network's output read as a torus (recon/torus.h): the latent is its
  // circular shift that centres the image's mass, followed after each step,
  // so an object the network draws across the edge is whole. On the real
  // short-exposure series, whose bar fills 54 of the latent's 64 columns,
  // DIP is then level with HIO or ahead of it at 125 and 62.5 ms and agrees
  // with itself across the exposures about as HIO does; on objects drawn by seed that fill the
  // estimate it loses up to 0.07 a level (docs/real-data.md), so it is a
  // setting to try on short exposures, not the default. Not with a support
  // box (refused: the box is centred in the network's own output).
  bool torus = false;
  int iterations = 1500;
  // Measured defaults (README, "What made the self-supervised reconstruction
  // work"): the paper's lr 1e-3 without noise stalls in a filled blob.
  double lr = 1e-2;             // Adam learning rate at the start
  double lr_final = 1e-4;       // > 0: cosine decay of the rate to this value by the last iteration
  // A name from the loss registry: "ssim" (the paper's) with the target's
  // noise floor below. sqrt_ssim, which weighs the faint long lags as much
  // as the bright centre, won on noisy simulations without the floor but
  // fits the noise of those lags in real measurements (docs/quality.md).
  std::string loss = "ssim";
  uint64_t seed = 0;
  int input_channels = 32;      // channels of z
  double input_scale = 0.1;     // z ~ U(0, input_scale)
  double input_noise = 0.03;    // sigma of fresh Gaussian noise added to z each iteration (DIP regularisation)
  // U-Net output non-linearity: sigmoid, softplus, relu, square. softplus:
  // the sigmoid saturates into binary images on real data (docs/quality.md).
  std::string output = "softplus";
  // Whose kernels run the U-Net (net/unet.h): "iic" (oneDNN convolutions
  // called directly, fused instance norm + LeakyReLU; faster, README) or
  // "torch" (LibTorch's modules). The same network; results differ at float
  // rounding level.
  std::string kernels = "iic";
  // How the predicted autocorrelation is scaled onto the measured one (at
  // unit peak): "fit" (least squares over the unmasked lags), "peak",
  // "peak_unmasked" (both peaks over the unmasked lags only) or "sum".
  // "fit": a zero lag that conditioning filled (with its largest
  // neighbour, a lower bound of the true one) is masked and sets nothing,
  // where "peak" scales the whole target by it; measured more
  // self-consistent on the real estimates and no worse on the simulations
  // (docs/quality.md).
  std::string normalize = "fit";
  int restarts = 1;             // > 1: that many short trials with different seeds; the best at the held-out lags continues
  // Ensemble: > 1 runs that many independent reconstructions (network and
  // input seeds seed, seed + 1, ...; the held-out lags of `seed` for all, so
  // none is trained on them), registers each to the first (shift and the
  // 180-degree twin) and averages them: what one seed's network invents
  // averages out, what the data fix does not. Costs that many runs; the
  // members' disagreement is reported (ensemble_spread). With threads to
  // spare the members run side by side, one per thread (each then on
  // threads / members threads: the same result as a run with that many). 2 measured
  // (docs/quality.md): the real estimates' reconstructions as
  // self-consistent as HIO's (with the band limit), the simulations as
  // accurate as one run. 1: a single run, half the time. The members stop
  // together: when the first stops by its own rule (`patience`), each other
  // ends once it has gone a quarter of the patience without improving, each
  // with its best iterate up to its end (recon/ensemble_stop.h): the same
  // result whatever the threads' timing.
  int ensemble = 2;
  int restart_iterations = 200; // length of each trial
  std::string init = "random";  // "random", or "hio": first fit the net's output to an HIO reconstruction
  int warm_iterations = 300;    // iterations of that fit
  int threads = 0;              // LibTorch intra-op threads; 0: leave as set by the process
  // Held-out lags: this fraction of the measured lags (in centrosymmetric
  // pairs, the zero lag never) is left out of the loss and scores each
  // iterate instead: their relative error (after the best scale) rises once
  // the network starts fitting the noise of the lags it is trained on. With
  // holdout > 0 the result is the iterate with the lowest held-out error,
  // and the stopping rule watches that error; 0: the lowest loss, all lags.
  // 0.1 and patience 200 measured on bench/quality.sh (docs/quality.md):
  // on noisy data the held-out error bottoms out long before the loss does.
  double holdout = 0.1;
  // Averaged iterate: with a factor a in (0, 1) the candidate result is the
  // exponential moving average of the network's outputs (avg <- a avg +
  // (1 - a) latent), scored and kept in place of the latest output. The
  // outputs' noise-fitting wander averages out; the object does not move.
  // 0: the latest output itself.
  double average = 0;
  // Total-variation prior: the loss gains w * sum |grad latent| / sum
  // latent (anisotropic, relative to the latent's mass, so that scaling the
  // latent, which the normalised autocorrelation cannot see, does not lower
  // it). It suppresses the speckle the network otherwise fits into binary
  // objects from noisy lags. Its weight follows the data's own noise:
  // w = tv * min(1, (e / kTvReferenceNoise)^2), e the Fourier error the
  // noise alone gives (noise_fourier_error). tv = 0.025 was measured on data
  // of e about 0.35 (32 realizations, the real two-frame estimates;
  // docs/quality.md); on cleaner data a prior's weight falls with the noise
  // variance (exact data: none, nothing to suppress and nothing to bias),
  // and a fixed 0.025 measured too strong there (256 realizations). It is
  // not raised above tv on noisier data: a stronger weight made the real
  // exposure series less self-consistent (docs/real-data.md). 0: none.
  double tv = 0.025;
  // The target's noise floor: the DIP fits the measured autocorrelation with
  // its power spectrum less this many noise sigmas, clipped at 0
  // (floor_power_spectrum, what HIO's noise floor does to its magnitudes),
  // so the noise-only frequencies ask for nothing. 0: the measurement as it
  // is. 2 measured with ssim and softplus (docs/quality.md): on real data the
  // reconstructions become as self-consistent as HIO's, and no worse on the
  // simulations.
  double spectrum_floor = 2;
  // The result restricted to the measured band (band_limit_to_spectrum):
  // its Fourier components scaled by sqrt(max(0, S - k sigma) / S), S the
  // measured power spectrum, so what the data cannot see (where the network's
  // prior alone decides, and decides differently from one estimate to the
  // next) is removed. Exact data: nothing changes. 0, the default, removes
  // only the frequencies whose measured power is negative (noise alone):
  // measured no worse on the simulations and more self-consistent on the
  // real estimates; 1-2 help the real estimates more but blur the simulated
  // binary objects (docs/quality.md). Negative: off.
  double band_limit = 0;
  // Pixel refinement: after the network, its result refined as free pixels
  // (projected Adam, nonnegative, inside the box) on the same loss and
  // prior for up to this many steps; the iterate that best predicts the
  // held-out lags replaces the result where it predicts them at least a
  // tenth better (docs/quality.md "The result refined pixel by pixel"). The
  // network's prior finds the basin; pixels fit what it smooths away (the
  // points of a sparse cloud, the fine bars). Needs held-out lags; stops
  // after `patience` steps without a better held-out error. 0: none.
  int refine_iterations = 1000;
  // Stopping rule: stop when the watched value (the held-out error, else
  // the loss) has not improved by `tolerance` (relative) in `patience`
  // iterations (0: never stop early); an ensemble stops with its first
  // member to stop.
  int patience = 200;
  double tolerance = 1e-4;
  double divergence_factor = 50;  // loss > factor * best loss (or non-finite): diverged, stop with the best
  int checkpoint_every = 0;     // > 0: call `checkpoint` with the best so far every so many iterations
  std::function<void(const cv::Mat& best, long iter)> checkpoint;
  // Polish: HIO then error reduction from the best latent (then from each
  // ensemble member), on the support of its bright pixels and then on its
  // locator set, and last, where none came within 1 % of the tolerance,
  // HIO from its own random starts (`hio`'s options and box); the
  // polished image replaces it only if it explains
  // the measured Fourier magnitudes to `polish_tolerance` (relative error),
  // which only nearly noise-free data allow (it is skipped where the data's
  // noise alone is above the tolerance): there DIP finds the basin and
  // HIO the exact solution (clean glyphs 0.06-0.25 -> < 0.001), while on
  // noisy data any magnitude projection fits the noise (0.20-0.27 -> 0.64-0.73,
  // README), and the polish is not kept. 0 iterations: no polish.
  int polish_iterations = 2000;
  double polish_tolerance = 0.01;
  HioOptions hio;               // for init = "hio" and the polish (its er_iterations, beta; its starts and box for the last attempt)

  void validate(int autocorr_size) const;  // throws InputError naming the field
  static const std::vector<std::string>& keys();       // the `dip:` keys, from reference()
  static const std::vector<KeyDoc>& reference();        // docs/config.md's `dip:` table
  static std::vector<KeyDoc> describe(const DipOptions& values);  // the same table, `values` as the defaults
};

DipOptions dip_options_from_config(const ConfigSection& s);

struct DipSummary {
  cv::Mat best;                  // N x N latent image with the lowest loss
  long best_iter = -1;
  double best_loss = 0;
  double best_holdout_error = -1;  // held-out error of `best` (-1: no lags held out)
  int holdout_lags = 0;            // how many lags were held out
  std::vector<IterationRecord> records;
  double seconds = 0;
  double warm_seconds = 0;       // HIO + fit, included in `seconds`
  // The polish: whether it ran and was kept, the Fourier errors of the
  // latent before and after it, its time (included in `seconds`).
  // Attempts: from which start and on which support (polish_start names
  // the kept one); fourier_after is the kept attempt's, else the lowest.
  // polish_noise_error: the Fourier error the data's noise alone gives
  // (noise_fourier_error); at or above the tolerance the polish is skipped.
  bool polish_ran = false, polished = false;
  int polish_attempts = 0;
  double polish_noise_error = 0;
  double noise_error = 0;        // the data's own Fourier noise error (noise_fourier_error)
  double tv_weight = 0;          // the total-variation weight used (total_variation_weight)
  std::string polish_start;
  double polish_fourier_before = 0, polish_fourier_after = 0, polish_seconds = 0;
  // The band limit: whether it changed the result, and the fraction of the
  // result's energy it removed.
  bool band_limited = false;
  double band_removed_fraction = 0;
  // The pixel refinement (DipOptions::refine_iterations): whether it ran and
  // was kept, the steps taken, its best step (0: the network's result), the
  // held-out error before and at that step, its time (included in `seconds`).
  bool refine_ran = false, refine_kept = false;
  int refine_steps = 0, refine_best_step = 0;
  double refine_holdout_before = 0, refine_holdout_after = 0, refine_seconds = 0;
  // The ensemble (DipOptions::ensemble): members run, and the median
  // registered error of each member against the average (0: they agree).
  // A member that fitted the held-out lags far worse than the best one is
  // left out of the average (recon/ensemble_members.h): the members
  // (1-based) left out, and each member's held-out error at its kept iterate.
  int ensemble_members = 1;
  double ensemble_spread = 0;
  std::vector<int> ensemble_left_out;
  std::vector<double> ensemble_holdout_errors;
  int figures_member = 1;  // the member whose kept iterate best_iter, best_loss and best_holdout_error are
  int ensemble_side_by_side = 1;  // members run at once (one per thread)
  // Where the members stopped together: the iteration and the member (1-based)
  // whose own rule stopped there (-1, 0: no member stopped itself).
  long ensemble_stop_iteration = -1;
  int ensemble_stop_member = 0;
  std::vector<long> ensemble_member_ends;  // each member's last iteration counted (its best up to there kept)
  bool interrupted = false, diverged = false;
  std::string termination;
  std::string brief_report() const;
};

// `autocorr`: centred, odd-sized M x M; `mask` (optional, 1 = use);
// `truth` (optional) adds the registered image error to every record.
DipSummary solve_dip(const cv::Mat& autocorr, const DipOptions& opt, const cv::Mat& mask = cv::Mat(),
                     const cv::Mat& truth = cv::Mat());

// The Fourier noise error at which the total-variation prior has the weight
// DipOptions::tv: the noise of the data that weight was measured on.
constexpr double kTvReferenceNoise = 0.35;
// The prior's weight for data whose noise alone gives the Fourier error
// `noise_error`: tv * min(1, (noise_error / kTvReferenceNoise)^2).
double total_variation_weight(double tv, double noise_error);

// LibTorch's intra-op thread count and version, for --version and summaries.
void set_torch_threads(int n);
int torch_threads();
std::string torch_version();

}  // namespace iic
