#pragma once
// Fienup's hybrid input-output (HIO) phase retrieval with FFTW: the baseline
// the self-supervised reconstruction is compared against. Options / Summary /
// Solve after Ceres.
#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "io/config_reference.h"
#include "recon/trace.h"

namespace iic {

class ConfigSection;

struct HioOptions {
  int size = 0;              // latent N; 0: (M+1)/2 for an M x M autocorrelation
  int iterations = 400;      // HIO iterations per start
  int er_iterations = 100;   // error-reduction iterations that finish each start
  double beta = 0.9;         // HIO feedback
  // The Fourier magnitudes HIO enforces are sqrt(max(0, S - noise_floor *
  // sigma)), S the measured power spectrum and sigma its noise level (from
  // its negative bins; 0 for exact data): noise-only bins go to zero
  // instead of imposing noise magnitudes (README, Real data).
  double noise_floor = 2.0;
  int starts = 4;            // random starts; the lowest final Fourier error wins
  uint64_t seed = 0;
  std::string support = "box";    // "box": N x N; "autocorr": half of the thresholded autocorrelation
  // support = box: rows x cols of the N x N latent (0: all N). The
  // pipeline sets them from the conditioned support's extent, so an elongated
  // object gets an elongated box.
  int support_rows = 0, support_cols = 0;
  double support_threshold = 0.01;  // of the peak, for support = autocorr (plus a 2-pixel margin)
  bool shrinkwrap = false;   // refine the support from the blurred estimate
  int shrinkwrap_every = 20;
  double shrinkwrap_sigma = 1.0, shrinkwrap_threshold = 0.1;
  // Data error (and, with a truth, image error) every so many iterations;
  // the Fourier error is recorded every iteration.
  int trace_every = 10;
  int threads = 0;           // starts run in parallel on this many threads; 0: all cores
  std::string fft_plan = "measure";  // "measure" (wisdom-cached, faster) or "estimate"

  void validate(int autocorr_size) const;  // throws InputError
  static const std::vector<std::string>& keys();  // the `hio:` keys, from reference()
  static const std::vector<KeyDoc>& reference();   // docs/config.md's `hio:` table
  static std::vector<KeyDoc> describe(const HioOptions& values);  // the same table, `values` as the defaults
};

HioOptions hio_options_from_config(const ConfigSection& s);

struct HioSummary {
  cv::Mat best;                  // N x N, non-negative
  // All starts, one after another (start 0's iterations first, whatever
  // the threads); `seconds` is wall time since the solve began, so starts
  // that ran side by side overlap in time.
  std::vector<IterationRecord> records;
  int best_start = -1;
  double fourier_error = 1;      // of the best start's final iterate, against the floored magnitudes
  double spectrum_sigma = 0;     // the measured power spectrum's noise level (see noise_floor)
  double floor = 0;              // noise_floor * spectrum_sigma: subtracted from the power spectrum
  double seconds = 0;
  long iterations = 0;           // total over starts
  int threads = 1;               // threads the starts ran on
  bool interrupted = false;
  std::string termination;
  std::string brief_report() const;
};

// `autocorr`: centred, odd-sized M x M (as conditioning outputs). `mask`
// (optional, 1 = measured, 0 = not): masked lags do not constrain the
// solution; they start from their unmasked neighbours and are re-estimated
// from the current iterate every 50 iterations after the first 100. `truth` (optional) gives image_error in the trace.
// `start` (optional, N x N): one start from this image instead of random
// ones, on `start_support` (N x N, CV_8U, nonzero = support; empty:
// support_from_image(start)), within the box: the refinement of another
// method's result.
HioSummary solve_hio(const cv::Mat& autocorr, const HioOptions& opt, const cv::Mat& mask = cv::Mat(),
                     const cv::Mat& truth = cv::Mat(), const cv::Mat& start = cv::Mat(),
                     const cv::Mat& start_support = cv::Mat());

// The support an image suggests: its pixels above `fraction` of its peak,
// grown by `grow` pixels (strokes have soft edges). CV_8U, 255 = support.
cv::Mat support_from_image(const cv::Mat& image, double fraction = 0.05, int grow = 2);

// The locator set (Fienup and Crimmins): every point x of an object that
// contains the points y has x - y among its autocorrelation's lags, so the
// object lies within the intersection over y of the autocorrelation's
// support shifted by y. `autocorr`: centred (2N-1) x (2N-1), its support
// the lags above `ac_fraction` of its peak, grown by one lag (soft edges);
// the y: `image`'s (N x N) pixels above `core_fraction` of its peak. Where
// an estimate lacks part of the object (a glint far from a letter), this is
// where the missing part can be. CV_8U, 255 = support.
cv::Mat locator_support(const cv::Mat& autocorr, const cv::Mat& image, double ac_fraction = 0.002,
                        double core_fraction = 0.5);

}  // namespace iic
