#pragma once
// The DIP's default data term as one autograd node: 1 - SSIM(s a, t) over
// the lags a weight keeps, with s the least-squares scale of a onto t over
// those lags (recon/dip_model.h fit_scale, then the "ssim" loss). Composed
// from LibTorch operators the same loss records about a hundred operators a
// step and twice as many backward nodes, each costing more in dispatch than
// in arithmetic at 127 x 127; here the forward and the hand-derived backward
// each run as a few passes over the lags. The target's and the weight's
// local moments are the same every step, so they are computed once.
// Include only from translation units that already use LibTorch.
#include <memory>
#include <vector>

#include <torch/torch.h>

#include "losses/ssim_options.h"

namespace iic {

struct FittedSsimValue {
  torch::Tensor loss;    // scalar, differentiable in a
  torch::Tensor scaled;  // s a, detached: the prediction as the loss saw it
};

class FittedSsimLoss {
 public:
  // target, weight: [1, 1, H, W] float32 (weight 0/1: the lags that count).
  FittedSsimLoss(const torch::Tensor& target, const torch::Tensor& weight, const SsimOptions& opt = {});
  // a: [1, 1, H, W] float32. Thread-safe: the object is read only.
  FittedSsimValue operator()(const torch::Tensor& a) const;

  struct Constants;  // the target's and the weight's maps (losses/fitted_ssim.cpp)

 private:
  std::shared_ptr<const Constants> c_;
};

}  // namespace iic
