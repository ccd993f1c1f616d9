#include "recon/fused_adam.h"

#include <ATen/record_function.h>
#include <algorithm>
#include <cmath>
#include <vector>

#include "io/error.h"

namespace iic {

FusedAdam::FusedAdam(std::vector<torch::Tensor> params, double lr, double beta1, double beta2, double eps)
    : params_(std::move(params)), lr_(lr), beta1_(beta1), beta2_(beta2), eps_(eps) {
  for (const auto& p : params_) {
    if (p.scalar_type() != torch::kFloat32 || !p.is_contiguous())
      throw InputError("FusedAdam: parameters must be contiguous float32 tensors");
    m_.push_back(torch::zeros_like(p));
    v_.push_back(torch::zeros_like(p));
  }
}

void FusedAdam::zero_grad() {
  for (auto& p : params_) p.mutable_grad() = torch::Tensor();
}

void FusedAdam::step() {
  RECORD_FUNCTION("iic::Adam step", std::vector<c10::IValue>());
  ++t_;
  const double bc1 = 1 - std::pow(beta1_, double(t_)), bc2 = 1 - std::pow(beta2_, double(t_));
  const float b1 = float(beta1_), b2 = float(beta2_), a1 = float(1 - beta1_), a2 = float(1 - beta2_);
  const float inv_sqrt_bc2 = float(1 / std::sqrt(bc2)), eps = float(eps_), step_size = float(lr_ / bc1);
  // Every parameter's elements as one index range, split once over the
  // intra-op threads: one fork and join a step, not one per parameter
  // tensor (about 50, most of them small: at two threads the per-tensor
  // splits cost more than the update itself). Elementwise, so the result is
  // the same bit for bit however it is split.
  struct Span {
    float *p, *m, *v;
    const float* g;
    int64_t begin;  // the first element's index in the joined range
  };
  std::vector<Span> spans;
  std::vector<torch::Tensor> grads;  // kept alive: contiguous() may copy
  int64_t total = 0;
  for (size_t k = 0; k < params_.size(); ++k) {
    torch::Tensor& p = params_[k];
    if (!p.grad().defined()) continue;
    grads.push_back(p.grad().contiguous());
    spans.push_back({p.data_ptr<float>(), m_[k].data_ptr<float>(), v_[k].data_ptr<float>(),
                     grads.back().data_ptr<float>(), total});
    total += p.numel();
  }
  if (spans.empty()) return;
  at::parallel_for(0, total, 32768, [&](int64_t begin, int64_t end) {
    // The first span holding `begin`, then on through the spans it covers.
    size_t k = size_t(std::upper_bound(spans.begin(), spans.end(), begin,
                                       [](int64_t i, const Span& sp) { return i < sp.begin; }) -
                      spans.begin()) - 1;
    for (; k < spans.size() && spans[k].begin < end; ++k) {
      const Span& sp = spans[k];
      const int64_t stop = k + 1 < spans.size() ? spans[k + 1].begin : total;
      const int64_t lo = std::max(begin, sp.begin) - sp.begin, hi = std::min(end, stop) - sp.begin;
      float *pp = sp.p, *mp = sp.m, *vp = sp.v;
      const float* gp = sp.g;
#pragma omp simd
      for (int64_t i = lo; i < hi; ++i) {
        const float gi = gp[i];
        const float m = b1 * mp[i] + a1 * gi;
        const float v = b2 * vp[i] + a2 * gi * gi;
        mp[i] = m;
        vp[i] = v;
        pp[i] -= step_size * m / (std::sqrt(v) * inv_sqrt_bc2 + eps);
      }
    }
  });
}

}  // namespace iic
