#include "recon/metrics.h"

#include <cmath>

#include "io/error.h"
#include "losses/ssim_options.h"
#include "physics/autocorr.h"

namespace iic {

Registration register_to_truth(const cv::Mat& recon, const cv::Mat& truth) {
  CV_Assert(recon.type() == CV_64FC1 && truth.type() == CV_64FC1);
  return TruthRegistrar(truth)(recon);
}

TruthRegistrar::TruthRegistrar(const cv::Mat& truth) : truth_(truth) {
  CV_Assert(truth.empty() || truth.type() == CV_64FC1);  // empty: a solver run without a truth never calls it
}

TruthRegistrar::~TruthRegistrar() = default;

Registration TruthRegistrar::operator()(const cv::Mat& recon) {
  CV_Assert(recon.type() == CV_64FC1);
  const cv::Mat& truth = truth_;
  const double tt = truth.dot(truth), rr = recon.dot(recon);
  if (!(tt > 0)) throw InputError("registered error: the true image is all zero");
  Registration best;
  best.aligned = cv::Mat::zeros(truth.size(), CV_64F);
  if (!(rr > 0) || !std::isfinite(rr)) return best;  // error 1: nothing explains the truth
  if (!correlator_ || rows_ != recon.rows || cols_ != recon.cols) {
    correlator_ = std::make_unique<CrossCorrelator>(truth, recon.rows, recon.cols);
    rows_ = recon.rows, cols_ = recon.cols;
  }
  double best_c = 0;
  for (int twin = 0; twin < 2; ++twin) {
    const cv::Mat r = twin ? rotate180(recon) : recon;
    // C(d) = sum_x t(x + d) r(x): r shifted by d against t.
    const cv::Mat C = correlator_->correlate(r);
    double cmax;
    cv::Point at;
    cv::minMaxLoc(C, nullptr, &cmax, nullptr, &at);
    if (cmax > best_c) {
      best_c = cmax;
      best.twin = twin == 1;
      best.shift_rows = at.y - (r.rows - 1);
      best.shift_cols = at.x - (r.cols - 1);
    }
  }
  if (best_c <= 0) return best;
  best.scale = best_c / rr;
  best.error = std::sqrt(std::max(0.0, 1.0 - best_c * best_c / (rr * tt)));
  const cv::Mat r = best.twin ? rotate180(recon) : recon;
  for (int y = 0; y < truth.rows; ++y)
    for (int x = 0; x < truth.cols; ++x) {
      const int sy = y - best.shift_rows, sx = x - best.shift_cols;
      if (sy >= 0 && sy < r.rows && sx >= 0 && sx < r.cols) best.aligned.at<double>(y, x) = best.scale * r.at<double>(sy, sx);
    }
  return best;
}

double registered_ssim(const Registration& reg, const cv::Mat& truth) {
  double lo, hi;
  cv::minMaxLoc(truth, &lo, &hi);
  SsimOptions o;
  o.data_range = hi > lo ? hi - lo : 1.0;
  return ssim_value(reg.aligned, truth, o);
}

double autocorr_distance(const cv::Mat& pred, const cv::Mat& measured, const cv::Mat& mask) {
  const int rows = std::min(pred.rows, measured.rows), cols = std::min(pred.cols, measured.cols);
  const cv::Mat p = crop_center(pred, rows, cols), m = crop_center(measured, rows, cols);
  cv::Mat w = mask.empty() ? cv::Mat::ones(rows, cols, CV_64F) : crop_center(mask, rows, cols);
  const double pm = p.dot(w.mul(m)), pp = p.dot(w.mul(p)), mm = m.dot(w.mul(m));
  if (!(mm > 0)) return 0.0;
  const double s = pp > 0 ? std::max(0.0, pm / pp) : 0.0;
  const cv::Mat d = s * p - m;
  return std::sqrt(d.dot(w.mul(d)) / mm);
}

double data_error(const cv::Mat& recon, const cv::Mat& measured, const cv::Mat& mask) {
  return autocorr_distance(autocorrelation(recon), measured, mask);
}

cv::Mat holdout_lags(const cv::Mat& weight, double fraction, uint64_t seed) {
  const int M = weight.rows, c = M / 2;
  cv::Mat held = cv::Mat::zeros(M, M, CV_64F);
  if (fraction <= 0) return held;
  cv::RNG rng(seed ^ 0x486f6c644f7574ULL);
  for (int r = 0; r < M; ++r)
    for (int q = 0; q < M; ++q) {
      const int r2 = 2 * c - r, q2 = 2 * c - q;
      if (r * M + q >= r2 * M + q2) continue;  // each pair once, from its first member; the centre never
      if (weight.at<double>(r, q) == 0 || weight.at<double>(r2, q2) == 0) continue;
      if (rng.uniform(0.0, 1.0) < fraction) held.at<double>(r, q) = held.at<double>(r2, q2) = 1;
    }
  return held;
}

}  // namespace iic
