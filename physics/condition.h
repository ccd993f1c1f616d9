#pragma once
// Conditioning a measured autocorrelation before phase retrieval: what labs
// get is not the clean a * a of the textbook (offset, zero-lag spike or hole,
// fixed-pattern lines through the centre, noise at long lags). Every step is
// optional and reported; masks travel with the data so that losses and HIO can
// ignore what was masked.
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "io/config_reference.h"

namespace iic {

class ConfigSection;

struct ConditionOptions {
  // Each step below runs only where the data show its defect, and the
  // report says what it found either way.
  // Refuse (the CLI: an error naming the file) an input that cannot be an
  // autocorrelation: a speckle frame, an object image, a Metzler PNG read
  // without its ROI (not_an_autocorrelation).
  bool check_input = true;
  bool symmetrize = true;        // A(x) = A(-x) for a real object: average the two halves (when they differ)
  bool background = true;        // subtract the offset estimated outside the support (when significant)
  double background_radius = 0.92;  // pixels beyond this fraction of the half-size (corners) are background
  // Detect a spike or zeroed centre, fill and mask it; a spike is kept when
  // the off-centre peaks are as sharp (a sparse object's own zero lag).
  bool zero_lag = true;
  double spike_factor = 1.5;     // centre > factor * max(neighbours): spike; < neighbours' min / factor, or < the largest lag / factor: hole
  bool lines = true;             // detect a bright centre row/column and mask it
  double line_sigma = 5.0;       // robust z-score above which a centre line is an artifact
  // Lags masked on each side of a detected centre line, besides the line
  // itself: a camera's row noise blurred by its pixel crosstalk raises the
  // neighbouring rows too. The band is filled from the rows beyond it.
  int line_halfwidth = 0;
  bool support = true;           // estimate the support and crop to 2N-1
  double support_sigma = 3.0;    // threshold over the noise level
  // A region above the threshold apart from the centre's counts when its
  // peak exceeds this many noise sigmas (a point cloud's isolated peaks).
  double support_peak_sigma = 6.0;
  int support_margin = 2;        // pixels added to the support half-extent
  // Latent N = slack x the estimated object extent: measured, a latent just
  // as large as the object hurts the self-supervised reconstruction (README).
  double support_slack = 1.25;
  int min_latent = 8;            // never crop below a (2*min_latent-1) autocorrelation
  // Last: the power spectrum less this many of its noise sigmas, clipped at
  // 0 (floor_power_spectrum): noise-only frequencies go to zero. 0: off, the
  // default: each solver floors its own input (hio.noise_floor on its
  // magnitudes, dip.spectrum_floor on its target; docs/conditioning.md).
  double spectrum_floor = 0.0;

  static const std::vector<std::string>& keys();  // the `condition:` keys, from reference()
  static const std::vector<KeyDoc>& reference();   // docs/config.md's `condition:` table
  static std::vector<KeyDoc> describe(const ConditionOptions& values);  // the same table, `values` as the defaults
};

ConditionOptions condition_options_from_config(const ConfigSection& s);

// Below this SNR (the conditioned zero lag over the noise sigma) the
// report says that nothing in the estimate stands out of its noise (a
// three-sigma detection of the brightest lag).
constexpr double kLowSnr = 3.0;

struct ConditionReport {
  std::vector<std::string> steps;  // what was done, in order, in words
  // An exact autocorrelation (is_exact_autocorrelation: noise-free, whole,
  // no offset) has no defect to remove: it is kept as it is, cropped only
  // outside its own nonzero lags.
  bool exact = false;
  double asymmetry = 0;            // ||A - A(-x)|| / ||A|| of the input
  bool symmetrized = false;
  double background = 0;           // subtracted offset
  double noise_sigma = 0;          // robust (MAD) noise level in the background region
  double peak = 0;                 // centre value after conditioning
  double snr = 0;                  // peak / noise_sigma (inf-free: 0 when sigma is 0); below kLowSnr a step says so
  std::string zero_lag = "none";   // "none", "spike", "zeroed", "sparse" (a spike kept: the object's own)
  double peak_sharpness = 0;       // median peak / largest neighbour of the off-centre peaks (spikes only)
  double zero_lag_original = 0, zero_lag_filled = 0;
  bool row_masked = false, col_masked = false;
  double row_z = 0, col_z = 0;
  int support_half_rows = 0, support_half_cols = 0;  // autocorrelation support half-extent (lags)
  int object_extent_rows = 0, object_extent_cols = 0; // = half-extent + 1
  int latent_size = 0;             // N: the output is (2N-1) x (2N-1)
  // The support threshold over the smoothed zero lag; the region around the
  // zero lag was widened by 1 / (1 - ratio) (condition.cpp,
  // widened_half_extent). 0: no such region (nothing there above the
  // threshold, or an exact input).
  double support_threshold_ratio = 0;
  double spectrum_sigma = 0;       // the power spectrum's noise level (before the floor)
  double spectrum_floor = 0;       // subtracted from it (spectrum_floor x sigma)
  double spectrum_zeroed = 0;      // fraction of its bins clipped to 0
  int input_rows = 0, input_cols = 0;
};

struct Conditioned {
  cv::Mat autocorr;  // CV_64FC1, odd square, zero lag at the centre
  cv::Mat mask;      // CV_64FC1, 1 = use, 0 = masked out
  ConditionReport report;
};

// Why `a` cannot be an autocorrelation, or "" when it can: it is far from
// square (one side 1.5x the other: two panels side by side) and not
// centrosymmetric to round-off (an elongated object's computed
// autocorrelation is, and is padded to a square), or, after the
// corners' median is removed, its antisymmetric part is more than half its
// symmetric part (an estimate's antisymmetric part is noise), or its
// smoothed brightest lag x lacks the twin at -x that every autocorrelation
// peak has (by more than 5 noise sigmas and a tenth of the peak). Every
// estimate in ../shared/data/metzler passes; frames, off-centre objects and
// those PNGs read without their ROI do not (tests/test_condition.cpp). A
// centred, nearly centrosymmetric object image can pass.
std::string not_an_autocorrelation(const cv::Mat& a, const ConditionOptions& opt = {});

// With opt.check_input: InputError "WHAT: not an autocorrelation: <why>"
// (with a hint for two panels side by side, the Metzler PNGs read without
// their ROI) and `go_on`, how the caller's user takes it anyway.
void require_autocorrelation(const cv::Mat& a, const std::string& what, const ConditionOptions& opt,
                             const std::string& go_on);

// `a`: a centred autocorrelation (zero lag at (rows/2, cols/2)), any size >= 3.
Conditioned condition_autocorr(const cv::Mat& a, const ConditionOptions& opt = {});

}  // namespace iic
