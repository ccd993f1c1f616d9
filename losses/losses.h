#pragma once
// Differentiable losses between a predicted and a measured autocorrelation
// (LibTorch). Include only from translation units that already use LibTorch.
#include <functional>
#include <string>
#include <vector>

#include <torch/torch.h>

#include "losses/ssim_options.h"

namespace iic {

// SSIM map over the valid region. x, y: [1, 1, H, W] tensors of one dtype.
// `weight` (same shape, 1 = use, 0 = masked; may be undefined): masked
// pixels enter neither the local moments (normalised convolution) nor the
// average, so they have no influence on the value or its gradient.
// All five (six with a weight) moment maps go through one separable Gaussian
// blur (losses/gaussian_blur.h).
torch::Tensor ssim_map(const torch::Tensor& x, const torch::Tensor& y, const SsimOptions& opt,
                       const torch::Tensor& weight = {});
// Mean SSIM (weighted by the weight's valid-region centre values when given).
torch::Tensor ssim(const torch::Tensor& x, const torch::Tensor& y, const SsimOptions& opt,
                   const torch::Tensor& weight = {});

// The 1-D Gaussian whose outer product is the SSIM window used for an
// h x w image (the window shrunk, sigma with it, where the image is smaller).
std::vector<double> ssim_window_taps(const SsimOptions& opt, int64_t h, int64_t w);

// A loss: (prediction, target, weight-or-undefined) -> scalar to minimise.
using LossFn = std::function<torch::Tensor(const torch::Tensor&, const torch::Tensor&, const torch::Tensor&)>;

struct LossEntry {
  std::string name;
  std::string description;  // one line: when to use it
  LossFn fn;
};

// The registry `--loss NAME` selects from.
const std::vector<LossEntry>& loss_registry();
// Throws InputError naming the unknown loss and listing the valid ones.
const LossEntry& find_loss(const std::string& name);

}  // namespace iic
