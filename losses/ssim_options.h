#pragma once
// SSIM parameters (Wang et al. 2004) shared by the torch loss and the
// plain-array entry points. No LibTorch here.
#include <opencv2/core.hpp>

namespace iic {

struct SsimOptions {
  int window = 11;           // Gaussian window side (odd)
  double sigma = 1.5;        // Gaussian standard deviation (pixels)
  double k1 = 0.01, k2 = 0.03;
  double data_range = 1.0;   // L in C_i = (K_i L)^2
  void validate() const;     // throws InputError
};

// Mean SSIM over the valid region (no padding) of two same-size images, in
// double precision. Where an image is smaller than the window, the window is
// shrunk to the largest odd size that fits (and sigma scaled with it).
double ssim_value(const cv::Mat& a, const cv::Mat& b, const SsimOptions& opt = {});

}  // namespace iic
