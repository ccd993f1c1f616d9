#include "losses/gaussian_blur.h"

#include <ATen/record_function.h>
#include <ATen/Parallel.h>

#include "io/error.h"
#include "net/vector_clones.h"

namespace iic {

namespace {

using torch::autograd::AutogradContext;
using torch::autograd::tensor_list;

// One H x W plane -> Ho x Wo: rows first (tmp is Ho x W), then columns.
// The inner loops run along contiguous rows, so they vectorise, and are
// compiled for AVX2 and AVX-512 as well (net/vector_clones.h; without fused
// multiply-adds, losses/CMakeLists.txt: every clone gives the same bits).
template <class T>
IIC_VECTOR_CLONES void blur_plane(const T* x, T* tmp, T* out, int64_t H, int64_t W, const std::vector<T>& g) {
  const int64_t k = int64_t(g.size()), Ho = H - k + 1, Wo = W - k + 1;
  for (int64_t i = 0; i < Ho; ++i) {
    T* r = tmp + i * W;
    const T* x0 = x + i * W;
    for (int64_t j = 0; j < W; ++j) r[j] = g[0] * x0[j];
    for (int64_t t = 1; t < k; ++t) {
      const T* xt = x + (i + t) * W;
      const T gt = g[t];
#pragma omp simd
      for (int64_t j = 0; j < W; ++j) r[j] += gt * xt[j];
    }
  }
  for (int64_t i = 0; i < Ho; ++i) {
    const T* r = tmp + i * W;
    T* o = out + i * Wo;
    for (int64_t j = 0; j < Wo; ++j) o[j] = g[0] * r[j];
    for (int64_t t = 1; t < k; ++t) {
      const T gt = g[t];
#pragma omp simd
      for (int64_t j = 0; j < Wo; ++j) o[j] += gt * r[j + t];
    }
  }
}

// The adjoint: dout (Ho x Wo) -> dx (H x W), scattering both passes back.
template <class T>
IIC_VECTOR_CLONES void blur_plane_adjoint(const T* dout, T* dtmp, T* dx, int64_t H, int64_t W, const std::vector<T>& g) {
  const int64_t k = int64_t(g.size()), Ho = H - k + 1, Wo = W - k + 1;
  std::fill(dtmp, dtmp + Ho * W, T(0));
  for (int64_t i = 0; i < Ho; ++i) {
    const T* d = dout + i * Wo;
    T* r = dtmp + i * W;
    for (int64_t t = 0; t < k; ++t) {
      const T gt = g[t];
#pragma omp simd
      for (int64_t j = 0; j < Wo; ++j) r[j + t] += gt * d[j];
    }
  }
  std::fill(dx, dx + H * W, T(0));
  for (int64_t i = 0; i < Ho; ++i) {
    const T* r = dtmp + i * W;
    for (int64_t t = 0; t < k; ++t) {
      T* xr = dx + (i + t) * W;
      const T gt = g[t];
#pragma omp simd
      for (int64_t j = 0; j < W; ++j) xr[j] += gt * r[j];
    }
  }
}

// Applies `plane` to every plane of `in` (planes of in_h x in_w) into `out`
// (planes of out_h x out_w), the planes split over the intra-op threads.
template <class T, class Fn>
void for_each_plane(const torch::Tensor& in, torch::Tensor& out, int64_t H, int64_t W, int64_t tmp_size, Fn plane) {
  const int64_t planes = in.size(0) * in.size(1);
  const int64_t in_n = in.size(2) * in.size(3), out_n = out.size(2) * out.size(3);
  const T* ip = in.data_ptr<T>();
  T* op = out.data_ptr<T>();
  at::parallel_for(0, planes, 1, [&](int64_t b, int64_t e) {
    std::vector<T> tmp(static_cast<size_t>(tmp_size));
    for (int64_t p = b; p < e; ++p) plane(ip + p * in_n, tmp.data(), op + p * out_n, H, W);
  });
}

template <class T>
std::vector<T> taps(const std::vector<double>& g) {
  return std::vector<T>(g.begin(), g.end());
}

struct SeparableBlurFunction : public torch::autograd::Function<SeparableBlurFunction> {
  static torch::Tensor forward(AutogradContext* ctx, const torch::Tensor& x_in, const std::vector<double>& g) {
    RECORD_FUNCTION("iic::SSIM blur forward", std::vector<c10::IValue>());
    const torch::Tensor x = x_in.contiguous();
    const int64_t k = int64_t(g.size()), H = x.size(2), W = x.size(3);
    torch::Tensor out = torch::empty({x.size(0), x.size(1), H - k + 1, W - k + 1}, x.options());
    AT_DISPATCH_FLOATING_TYPES(x.scalar_type(), "separable_blur", [&] {
      const auto gt = taps<scalar_t>(g);
      for_each_plane<scalar_t>(x, out, H, W, (H - k + 1) * W, [&](const scalar_t* a, scalar_t* t, scalar_t* o, int64_t h, int64_t w) {
        blur_plane(a, t, o, h, w, gt);
      });
    });
    ctx->saved_data["g"] = g;
    ctx->saved_data["H"] = H;
    ctx->saved_data["W"] = W;
    return out;
  }

  static tensor_list backward(AutogradContext* ctx, tensor_list grads) {
    RECORD_FUNCTION("iic::SSIM blur backward", std::vector<c10::IValue>());
    const auto g = ctx->saved_data["g"].toDoubleVector();
    const int64_t H = ctx->saved_data["H"].toInt(), W = ctx->saved_data["W"].toInt(), k = int64_t(g.size());
    const torch::Tensor dout = grads[0].contiguous();
    torch::Tensor dx = torch::empty({dout.size(0), dout.size(1), H, W}, dout.options());
    AT_DISPATCH_FLOATING_TYPES(dout.scalar_type(), "separable_blur_backward", [&] {
      const auto gt = taps<scalar_t>(g);
      for_each_plane<scalar_t>(dout, dx, H, W, (H - k + 1) * W, [&](const scalar_t* d, scalar_t* t, scalar_t* o, int64_t h, int64_t w) {
        blur_plane_adjoint(d, t, o, h, w, gt);
      });
    });
    return {dx, torch::Tensor()};
  }
};

}  // namespace

void blur_plane(const float* x, float* tmp, float* out, int64_t H, int64_t W, const std::vector<float>& g) {
  blur_plane<float>(x, tmp, out, H, W, g);
}

void blur_plane_adjoint(const float* dout, float* tmp, float* dx, int64_t H, int64_t W, const std::vector<float>& g) {
  blur_plane_adjoint<float>(dout, tmp, dx, H, W, g);
}

torch::Tensor separable_blur(const torch::Tensor& x, const std::vector<double>& g) {
  if (x.dim() != 4 || g.empty() || x.size(2) < int64_t(g.size()) || x.size(3) < int64_t(g.size()))
    throw InputError("separable_blur: expected x [B, C, H, W] with H, W >= the window (" + std::to_string(g.size()) + ")");
  if (x.scalar_type() != torch::kFloat32 && x.scalar_type() != torch::kFloat64)
    throw InputError("separable_blur: float32 or float64 only");
  return SeparableBlurFunction::apply(x, g);
}

}  // namespace iic
