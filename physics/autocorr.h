#pragma once
// Linear (zero-padded, never circular) auto- and cross-correlation of
// CV_64FC1 images, with zero lag in the middle of the output.
#include <memory>
#include <vector>

#include <opencv2/core.hpp>

#include "physics/fftw_plan.h"

namespace iic {

// A (2R-1) x (2C-1) for an R x C image `a`: A(d) = sum_x a(x + d) a(x),
// zero lag at (R-1, C-1). Computed through FFTW on a padded grid >= 2R-1.
cv::Mat autocorrelation(const cv::Mat& a);

// The same by direct summation, O(R^2 C^2): the independent reference.
cv::Mat autocorrelation_direct(const cv::Mat& a);

// C(d) = sum_x a(x + d) b(x) for d from -(Rb-1) to Ra-1 (rows; columns
// alike): a (Ra+Rb-1) x (Ca+Cb-1) array whose zero lag is at (Rb-1, Cb-1).
cv::Mat cross_correlation(const cv::Mat& a, const cv::Mat& b);

// cross_correlation(a, b) for one fixed `a` and many b of one shape
// (rows x cols), a's transform and the FFT plans made once: the same
// values to the bit, without redoing a's half of the work for every b (a
// trace that scores every iterate against one truth).
class CrossCorrelator {
 public:
  CrossCorrelator(const cv::Mat& a, int rows, int cols);
  ~CrossCorrelator();
  CrossCorrelator(const CrossCorrelator&) = delete;
  CrossCorrelator& operator=(const CrossCorrelator&) = delete;
  cv::Mat correlate(const cv::Mat& b) const;  // b: rows x cols, CV_64FC1

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// The noise level of a measured power spectrum `S` (n values) from its
// negative values: a true power spectrum is >= 0, so a bin below zero is
// noise, and for noise symmetric about zero the mean square of the negative
// bins is its variance (a bin that signal lifts is negative less often, so
// signal is not counted as noise). 0 for an exact autocorrelation:
// rounding-level negatives (below 1e-9 of the largest |S|) are not noise.
double power_spectrum_noise_sigma(const double* S, size_t n);

// The power spectrum S of a centred, odd-sized M x M autocorrelation on the
// P x P grid of `fwd` (an r2c plan, P >= M, so nothing wraps): zero lag moved
// to [0, 0], transformed through the work buffers `buf` (P x P) and `spec`
// (P x (P/2+1)); the transform of a centrosymmetric array is real, so S is
// its real part, P x (P/2+1) values.
void autocorr_power_spectrum(const cv::Mat& ac, const FftPlan2D& fwd, RealBuffer& buf, ComplexBuffer& spec,
                             std::vector<double>& S);

// Whether a centred, odd-sized autocorrelation is exact: noise-free, whole
// and without offset, as the autocorrelation of a known object is. Its power
// spectrum (on a grid >= 2M) is >= 0 to within `tolerance` of its largest
// value (float32 storage rounds at ~1e-7; an estimate from noisy frames,
// an 8-bit quantised one or one cropped inside its support has negative
// bins orders of magnitude larger), and some lag of its outer ring is 0 to
// within `tolerance` of the peak (an offset lifts them all; the spectrum
// cannot show it, as an offset only adds to its zero frequency).
// `pedestal` (optional, from the same spectrum): the largest constant the
// power spectrum holds at every frequency (its minimum, >= 0), what a spike
// on the zero lag adds. An object's own zero lag carries none (its spectrum
// |L(k)|^2 comes close to 0 somewhere); a few points of unequal brightness
// carry one inherently. Left as is when the outer ring already rules
// exactness out.
bool is_exact_autocorrelation(const cv::Mat& autocorr, double tolerance = 1e-6, double* pedestal = nullptr);

// A centred, odd-sized autocorrelation with its power spectrum floored:
// F^-1 max(0, F A - k sigma) on a zero-padded grid (>= 2M, so no wrap),
// cropped back to M x M. Noise-only bins go to zero instead of carrying
// noise into the reconstruction; sigma as power_spectrum_noise_sigma.
struct FlooredSpectrum {
  cv::Mat autocorr;
  double sigma = 0;            // the power spectrum's noise level
  double floor = 0;            // k * sigma, subtracted from every bin
  double zeroed_fraction = 0;  // of the bins, clipped to 0
};
FlooredSpectrum floor_power_spectrum(const cv::Mat& autocorr, double k);

// An image restricted to the band its measured autocorrelation carries:
// each Fourier component of `image` (R x C, on the same P x P grid as
// floor_power_spectrum) scaled by sqrt(max(0, S - k sigma) / S), the ratio of
// the floored to the measured Fourier magnitude (0 where S <= 0), then
// clipped at 0. What the data cannot see (frequencies at or below the noise
// floor) is removed; what they see clearly passes nearly unchanged. The
// filter is real and even: nothing moves. k = 0 removes only the bins of
// negative measured power (noise alone). For an exact autocorrelation
// (sigma 0) the image is returned as it is.
struct BandLimited {
  cv::Mat image;
  double sigma = 0;            // the power spectrum's noise level
  double removed_fraction = 0; // of the image's energy (sum of squares)
};
BandLimited band_limit_to_spectrum(const cv::Mat& image, const cv::Mat& autocorr, double k);

// Rotation by 180 degrees (the autocorrelation's "twin").
// The relative Fourier-magnitude error that the measurement's noise alone
// gives the true object: sqrt(sum_k e_k / sum_k max(0, S_k)) over the bins
// of positive measured power S_k, e_k = min(S_k, sigma^2 / (4 S_k)): a
// magnitude's error from power noise sigma where the bin holds signal, the
// magnitude itself where it holds noise (sigma as power_spectrum_noise_sigma).
// 0 for exact data. On the low side (0.6-0.7 times the truth's own error
// in the test), so that below it no image explains the magnitudes without
// fitting their noise.
double noise_fourier_error(const cv::Mat& autocorr);

cv::Mat rotate180(const cv::Mat& a);

// Odd, square and centred on (rows/2, cols/2), every lag of the longer
// axis kept (an even axis drops its first row or column, which has no
// twin) and the shorter axis padded with zeros: what an autocorrelation of
// any size becomes before use. The exact autocorrelation of an elongated
// object (iic simulate's autocorr_true.tiff) is as long as the object along
// each axis and zero beyond: padding keeps it exact, a crop would cut it.
cv::Mat centered_odd_square(const cv::Mat& a);

// Central crop of `size` x `size` around the centre pixel (rows/2, cols/2).
cv::Mat crop_center(const cv::Mat& a, int size_rows, int size_cols);

}  // namespace iic
