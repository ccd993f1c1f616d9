#include "recon/fused_adam.h"

#include <ATen/record_function.h>
#include <cmath>

#include "io/error.h"
#include "net/vector_clones.h"

namespace iic {

namespace {

// One Adam update of n values. On plain x86-64 (4-wide SSE) the square
// root and the division bound this loop, so it is cloned for wider vectors
// (net/vector_clones.h; no fused multiply-adds, recon/CMakeLists.txt: every
// clone gives the same bits).
IIC_VECTOR_CLONES void adam_update(float* p, const float* g, float* mom, float* var, int64_t n, float b1, float b2, float a1,
                                   float a2, float inv_sqrt_bc2, float eps, float step_size) {
#pragma omp simd
  for (int64_t i = 0; i < n; ++i) {
    const float gi = g[i];
    const float m = b1 * mom[i] + a1 * gi;
    const float v = b2 * var[i] + a2 * gi * gi;
    mom[i] = m;
    var[i] = v;
    p[i] -= step_size * m / (std::sqrt(v) * inv_sqrt_bc2 + eps);
  }
}

}  // namespace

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
  for (size_t k = 0; k < params_.size(); ++k) {
    torch::Tensor& p = params_[k];
    const torch::Tensor& grad = p.grad();
    if (!grad.defined()) continue;
    const torch::Tensor g = grad.contiguous();
    float* pp = p.data_ptr<float>();
    const float* gp = g.data_ptr<float>();
    float* mp = m_[k].data_ptr<float>();
    float* vp = v_[k].data_ptr<float>();
    // Parameters of a few thousand elements run on the calling thread;
    // the big ones are split over the intra-op threads.
    at::parallel_for(0, p.numel(), 32768, [&](int64_t begin, int64_t end) {
      adam_update(pp + begin, gp + begin, mp + begin, vp + begin, end - begin, b1, b2, a1, a2, inv_sqrt_bc2, eps, step_size);
    });
  }
}

}  // namespace iic
