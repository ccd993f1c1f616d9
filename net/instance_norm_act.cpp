#include "net/instance_norm_act.h"

#include <ATen/record_function.h>
#include <ATen/Parallel.h>

#include <cmath>

#include "io/error.h"
#include "net/channel_lanes.h"
#include "net/plane_grain.h"
#include "net/vector_clones.h"

namespace iic {

namespace {

using torch::autograd::AutogradContext;
using torch::autograd::tensor_list;

// The per-channel sums, in an order written out: for each of L channels
// (lanes), four partial sums interleaved over the positions (position i
// into sum i % 4, a tail of fewer than four into the first), then the four
// added in turn. The plain kernel (L = 1, a channel's positions contiguous)
// and the blocked one (L = the block, a position's channels contiguous) so
// add the same numbers in the same order and agree to the bit, whatever the
// compiler vectorises. `term(i, l, v)` writes position i's S terms of lane l.
template <class T, int L, int S, class Term>
__attribute__((always_inline)) inline void lane_sums(int64_t n, Term term, T (&out)[S][L]) {
  T acc[S][4][L] = {};
  T v[S];
  int64_t i = 0;
  for (; i + 4 <= n; i += 4)
    for (int k = 0; k < 4; ++k)
      for (int l = 0; l < L; ++l) {
        term(i + k, l, v);
        for (int q = 0; q < S; ++q) acc[q][k][l] += v[q];
      }
  for (; i < n; ++i)
    for (int l = 0; l < L; ++l) {
      term(i, l, v);
      for (int q = 0; q < S; ++q) acc[q][0][l] += v[q];
    }
  for (int q = 0; q < S; ++q)
    for (int l = 0; l < L; ++l) {
      T r = 0;
      for (int k = 0; k < 4; ++k) r += acc[q][k][l];
      out[q][l] = r;
    }
}

// One group of L channels of instance norm + LeakyReLU: each channel's hw
// values at xg[i * L + l] (L = 1: a plain plane; L = the block: one block
// of blocked [B, C/L, H, W, L]). Cloned for wider vectors (a block's 16
// channels are one AVX-512 vector; net/vector_clones.h), without fused
// multiply-adds (net/CMakeLists.txt), so every clone gives the same bits.
template <class T, int L>
IIC_VECTOR_CLONES void forward_group(const T* xg, T* yg, T* invstd, int64_t hw, T slope, double eps) {
  // Two passes (mean, then squared deviations): no cancellation for
  // channels with a large mean.
  T sum[1][L], ss[1][L], m[L], is[L];
  lane_sums<T, L, 1>(hw, [&](int64_t i, int l, T* v) { v[0] = xg[i * L + l]; }, sum);
  for (int l = 0; l < L; ++l) m[l] = sum[0][l] / T(hw);
  lane_sums<T, L, 1>(hw, [&](int64_t i, int l, T* v) {
    const T d = xg[i * L + l] - m[l];
    v[0] = d * d;
  }, ss);
  for (int l = 0; l < L; ++l) {
    is[l] = T(1.0 / std::sqrt(double(ss[0][l]) / double(hw) + eps));
    invstd[l] = is[l];
  }
  for (int64_t i = 0; i < hw; ++i)
#pragma omp simd
    for (int l = 0; l < L; ++l) {
      const T v = (xg[i * L + l] - m[l]) * is[l];
      yg[i * L + l] = v >= 0 ? v : slope * v;
    }
}

// With xh the normalised input and g the gradient through the LeakyReLU:
// dx = invstd (g - mean(g) - xh mean(g xh)). One group, as forward_group.
template <class T, int L>
IIC_VECTOR_CLONES void backward_group(const T* yg, const T* gg, const T* invstd, T* dg, int64_t hw, T slope) {
  const T inv_slope = T(1) / slope;
  T sums[2][L], mg[L], mgx[L];
  lane_sums<T, L, 2>(hw, [&](int64_t i, int l, T* v) {
    const T yv = yg[i * L + l], gv = gg[i * L + l];
    const bool pos = yv >= 0;
    const T xh = pos ? yv : yv * inv_slope, gr = pos ? gv : gv * slope;
    v[0] = gr;
    v[1] = gr * xh;
  }, sums);
  for (int l = 0; l < L; ++l) mg[l] = sums[0][l] / T(hw), mgx[l] = sums[1][l] / T(hw);
  for (int64_t i = 0; i < hw; ++i)
#pragma omp simd
    for (int l = 0; l < L; ++l) {
      const T yv = yg[i * L + l], gv = gg[i * L + l];
      const bool pos = yv >= 0;
      const T xh = pos ? yv : yv * inv_slope, gr = pos ? gv : gv * slope;
      dg[i * L + l] = invstd[l] * (gr - mg[l] - xh * mgx[l]);
    }
}

// Over `groups` groups of L channels (the layout of forward_group, group g
// at g * hw * L; invstd[g * L + l]).
template <class T, int L>
void forward_groups(const T* x, T* y, T* invstd, int64_t groups, int64_t hw, T slope, double eps) {
  at::parallel_for(0, groups, plane_grain(hw * L), [&](int64_t b, int64_t e) {
    for (int64_t g = b; g < e; ++g) forward_group<T, L>(x + g * hw * L, y + g * hw * L, invstd + g * L, hw, slope, eps);
  });
}

template <class T, int L>
void backward_groups(const T* y, const T* dy, const T* invstd, T* dx, int64_t groups, int64_t hw, T slope) {
  at::parallel_for(0, groups, plane_grain(hw * L), [&](int64_t b, int64_t e) {
    for (int64_t g = b; g < e; ++g)
      backward_group<T, L>(y + g * hw * L, dy + g * hw * L, invstd + g * L, dx + g * hw * L, hw, slope);
  });
}

// x's layout as forward_groups sees it: groups of `lanes` channels of hw values.
struct Groups {
  int64_t groups, hw, lanes;
};
Groups groups_of(const torch::Tensor& x) { return {x.size(0) * x.size(1), x.size(2) * x.size(3), lanes_of(x)}; }

struct InstanceNormLeakyReluFunction : public torch::autograd::Function<InstanceNormLeakyReluFunction> {
  static torch::Tensor forward(AutogradContext* ctx, const torch::Tensor& x_in, double slope, double eps) {
    RECORD_FUNCTION("iic::instance norm + LeakyReLU forward", std::vector<c10::IValue>());
    const torch::Tensor x = x_in.contiguous();
    const Groups n = groups_of(x);
    torch::Tensor y = torch::empty_like(x), invstd = torch::empty({n.groups * n.lanes}, x.options());
    AT_DISPATCH_FLOATING_TYPES(x.scalar_type(), "instance_norm_leaky_relu", [&] {
      with_lanes(n.lanes, [&](auto lanes) {
        forward_groups<scalar_t, decltype(lanes)::value>(x.data_ptr<scalar_t>(), y.data_ptr<scalar_t>(),
                                                         invstd.data_ptr<scalar_t>(), n.groups, n.hw, scalar_t(slope), eps);
      });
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
    const Groups n = groups_of(y);
    AT_DISPATCH_FLOATING_TYPES(y.scalar_type(), "instance_norm_leaky_relu_backward", [&] {
      with_lanes(n.lanes, [&](auto lanes) {
        backward_groups<scalar_t, decltype(lanes)::value>(y.data_ptr<scalar_t>(), dy.data_ptr<scalar_t>(),
                                                          invstd.data_ptr<scalar_t>(), dx.data_ptr<scalar_t>(), n.groups,
                                                          n.hw, scalar_t(slope));
      });
    });
    return {dx, torch::Tensor(), torch::Tensor()};
  }
};

}  // namespace

torch::Tensor instance_norm_leaky_relu(const torch::Tensor& x, double slope, double eps) {
  if (!lanes_of(x))
    throw InputError("instance_norm_leaky_relu: expected x [B, C, H, W] or blocked [B, C/b, H, W, b] with b 8 or 16");
  if (!(slope > 0)) throw InputError("instance_norm_leaky_relu: the slope must be > 0");
  if (x.scalar_type() != torch::kFloat32 && x.scalar_type() != torch::kFloat64)
    throw InputError("instance_norm_leaky_relu: float32 or float64 only");
  return InstanceNormLeakyReluFunction::apply(x, slope, eps);
}

}  // namespace iic
