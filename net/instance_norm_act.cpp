#include "net/instance_norm_act.h"

#include <ATen/record_function.h>
#include <ATen/Parallel.h>

#include <cmath>

#include "io/error.h"
#include "net/plane_grain.h"

namespace iic {

namespace {

using torch::autograd::AutogradContext;
using torch::autograd::tensor_list;

template <class T>
void forward_planes(const T* x, T* y, T* invstd, int64_t planes, int64_t hw, T slope, double eps) {
  at::parallel_for(0, planes, plane_grain(hw), [&](int64_t b, int64_t e) {
    for (int64_t c = b; c < e; ++c) {
      const T* xc = x + c * hw;
      T* yc = y + c * hw;
      // Two passes (mean, then squared deviations): no cancellation for
      // planes with a large mean. Vectorised sums in T (16 partial sums for
      // float), as LibTorch's own kernels accumulate.
      T sum = 0;
#pragma omp simd reduction(+ : sum)
      for (int64_t i = 0; i < hw; ++i) sum += xc[i];
      const T m = sum / T(hw);
      T ss = 0;
#pragma omp simd reduction(+ : ss)
      for (int64_t i = 0; i < hw; ++i) {
        const T d = xc[i] - m;
        ss += d * d;
      }
      const T is = T(1.0 / std::sqrt(double(ss) / double(hw) + eps));
      invstd[c] = is;
#pragma omp simd
      for (int64_t i = 0; i < hw; ++i) {
        const T v = (xc[i] - m) * is;
        yc[i] = v >= 0 ? v : slope * v;
      }
    }
  });
}

// With xh the normalised input and g the gradient through the LeakyReLU:
// dx = invstd (g - mean(g) - xh mean(g xh)).
template <class T>
void backward_planes(const T* y, const T* dy, const T* invstd, T* dx, int64_t planes, int64_t hw, T slope) {
  const T inv_slope = T(1) / slope;
  at::parallel_for(0, planes, plane_grain(hw), [&](int64_t b, int64_t e) {
    for (int64_t c = b; c < e; ++c) {
      const T* yc = y + c * hw;
      const T* gc = dy + c * hw;
      T* dc = dx + c * hw;
      T sg = 0, sgx = 0;
#pragma omp simd reduction(+ : sg, sgx)
      for (int64_t i = 0; i < hw; ++i) {
        const bool pos = yc[i] >= 0;
        const T xh = pos ? yc[i] : yc[i] * inv_slope, g = pos ? gc[i] : gc[i] * slope;
        sg += g;
        sgx += g * xh;
      }
      const T mg = sg / T(hw), mgx = sgx / T(hw), is = invstd[c];
#pragma omp simd
      for (int64_t i = 0; i < hw; ++i) {
        const bool pos = yc[i] >= 0;
        const T xh = pos ? yc[i] : yc[i] * inv_slope, g = pos ? gc[i] : gc[i] * slope;
        dc[i] = is * (g - mg - xh * mgx);
      }
    }
  });
}

struct InstanceNormLeakyReluFunction : public torch::autograd::Function<InstanceNormLeakyReluFunction> {
  static torch::Tensor forward(AutogradContext* ctx, const torch::Tensor& x_in, double slope, double eps) {
    RECORD_FUNCTION("iic::instance norm + LeakyReLU forward", std::vector<c10::IValue>());
    const torch::Tensor x = x_in.contiguous();
    const int64_t planes = x.size(0) * x.size(1), hw = x.size(2) * x.size(3);
    torch::Tensor y = torch::empty_like(x), invstd = torch::empty({planes}, x.options());
    AT_DISPATCH_FLOATING_TYPES(x.scalar_type(), "instance_norm_leaky_relu", [&] {
      forward_planes<scalar_t>(x.data_ptr<scalar_t>(), y.data_ptr<scalar_t>(), invstd.data_ptr<scalar_t>(), planes, hw,
                               scalar_t(slope), eps);
    });
    ctx->save_for_backward({y, invstd});
    ctx->saved_data["slope"] = slope;
    return y;
  }

  static tensor_list backward(AutogradContext* ctx, tensor_list grads) {
    RECORD_FUNCTION("iic::instance norm + LeakyReLU backward", std::vector<c10::IValue>());
    const auto saved = ctx->get_saved_variables();
    const torch::Tensor &y = saved[0], &invstd = saved[1];
    const torch::Tensor dy = grads[0].contiguous();
    const double slope = ctx->saved_data["slope"].toDouble();
    torch::Tensor dx = torch::empty_like(y);
    const int64_t planes = invstd.numel(), hw = y.numel() / std::max<int64_t>(1, planes);
    AT_DISPATCH_FLOATING_TYPES(y.scalar_type(), "instance_norm_leaky_relu_backward", [&] {
      backward_planes<scalar_t>(y.data_ptr<scalar_t>(), dy.data_ptr<scalar_t>(), invstd.data_ptr<scalar_t>(),
                                dx.data_ptr<scalar_t>(), planes, hw, scalar_t(slope));
    });
    return {dx, torch::Tensor(), torch::Tensor()};
  }
};

}  // namespace

torch::Tensor instance_norm_leaky_relu(const torch::Tensor& x, double slope, double eps) {
  if (x.dim() != 4) throw InputError("instance_norm_leaky_relu: expected x [B, C, H, W]");
  if (!(slope > 0)) throw InputError("instance_norm_leaky_relu: the slope must be > 0");
  if (x.scalar_type() != torch::kFloat32 && x.scalar_type() != torch::kFloat64)
    throw InputError("instance_norm_leaky_relu: float32 or float64 only");
  return InstanceNormLeakyReluFunction::apply(x, slope, eps);
}

}  // namespace iic
