#pragma once
// Error metrics of a reconstruction (physics-notes.md, "What the
// reconstruction recovers"): the autocorrelation fixes an image only up to a
// translation, the 180-degree "twin" and (for HIO) a scale, so every error
// against a true image minimises over those.
#include <cstdint>
#include <memory>

#include <opencv2/core.hpp>

namespace iic {

class CrossCorrelator;  // physics/autocorr.h

struct Registration {
  cv::Mat aligned;   // s * shift(twin?(recon)), on the truth's grid
  double error = 1;  // ||s shift(r) - t|| / ||t||, in [0, 1]
  bool twin = false; // the 180-degree rotation fitted better
  int shift_rows = 0, shift_cols = 0;
  double scale = 0;  // s >= 0
};

// min over {identity, rotation by 180} x integer shifts x s >= 0 of
// ||s shift(r) - t||_2 / ||t||_2; the best shift from an FFT
// cross-correlation (zero-padded: shifts are not circular), the best scale in
// closed form. r and t may differ in size. Throws InputError if t is all zero.
Registration register_to_truth(const cv::Mat& recon, const cv::Mat& truth);

// register_to_truth against one truth for many reconstructions (a
// solver's trace): the truth's transform is made once per reconstruction
// shape, not once per call; the same registration to the bit.
class TruthRegistrar {
 public:
  explicit TruthRegistrar(const cv::Mat& truth);  // keeps a reference to truth's data
  ~TruthRegistrar();
  Registration operator()(const cv::Mat& recon);

 private:
  cv::Mat truth_;
  int rows_ = 0, cols_ = 0;  // the shape correlator_ was made for
  std::unique_ptr<CrossCorrelator> correlator_;
};

// SSIM (data range = truth's max - min) between the registered reconstruction and the truth.
double registered_ssim(const Registration& reg, const cv::Mat& truth);

// The reconstruction's autocorrelation against the measured one:
// min_s ||s A(r) - m||_w / ||m||_w over the pixels of weight w (all if
// `mask` is empty). A(r) and m are centre-cropped to the smaller of the two.
double data_error(const cv::Mat& recon, const cv::Mat& measured, const cv::Mat& mask = cv::Mat());
// The same for an autocorrelation already computed.
double autocorr_distance(const cv::Mat& predicted_ac, const cv::Mat& measured, const cv::Mat& mask = cv::Mat());

// The held-out lags of DipOptions::holdout and of `--method auto` (CV_64F,
// 1 = held out): about `fraction` of the lags where `weight` (M x M,
// centred) is non-zero, drawn in centrosymmetric pairs (the measured
// autocorrelation is symmetric, so a lag's twin would give it away), never
// the zero lag; fixed by the seed.
cv::Mat holdout_lags(const cv::Mat& weight, double fraction, uint64_t seed);

}  // namespace iic
