#pragma once
// Adam (Kingma & Ba; the update of torch::optim::Adam without weight decay
// or AMSGrad) in one pass over each parameter. LibTorch 1.13's Adam makes
// eight tensor passes per parameter per step (mul_, add_, mul_, addcmul_,
// sqrt, div, add_, addcdiv_): 2.0 ms a step on the U-Net's 1.9 M weights,
// a tenth of a DIP iteration at N = 64. One fused pass reads p, g, m, v once.
#include <torch/torch.h>

#include <vector>

namespace iic {

class FusedAdam {
 public:
  FusedAdam(std::vector<torch::Tensor> params, double lr, double beta1 = 0.9, double beta2 = 0.999, double eps = 1e-8);
  void set_lr(double lr) { lr_ = lr; }
  double lr() const { return lr_; }
  // Drops the gradients (autograd then writes fresh ones rather than adding
  // into zeros: the same values, one pass less).
  void zero_grad();
  // One update of every parameter that has a gradient.
  void step();
  long steps() const { return t_; }

 private:
  std::vector<torch::Tensor> params_, m_, v_;
  double lr_, beta1_, beta2_, eps_;
  long t_ = 0;
};

}  // namespace iic
