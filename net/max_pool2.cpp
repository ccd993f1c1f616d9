#include "net/max_pool2.h"

#include <ATen/record_function.h>
#include <ATen/Parallel.h>

#include <cmath>
#include <vector>

#include "io/error.h"
#include "net/channel_lanes.h"
#include "net/plane_grain.h"

namespace iic {

namespace {

using torch::autograd::AutogradContext;
using torch::autograd::tensor_list;

// 2 x 2 pooling over `groups` groups of L channels, each channel's H x W
// values at x[g * H * W * L + (r * W + c) * L + l] (L = 1: plain planes;
// L = the block: blocked [B, C/L, H, W, L]); arg: which of the four won.
template <class T, int L>
void pool_groups(const T* x, T* y, uint8_t* arg, int64_t groups, int64_t H, int64_t W) {
  const int64_t h = H / 2, w = W / 2;
  at::parallel_for(0, groups, plane_grain(H * W * L), [&](int64_t b, int64_t e) {
    for (int64_t p = b; p < e; ++p) {
      const T* xp = x + p * H * W * L;
      T* yp = y + p * h * w * L;
      uint8_t* ap = arg + p * h * w * L;
      for (int64_t i = 0; i < h; ++i)
        for (int64_t j = 0; j < w; ++j) {
          const T* q[4] = {xp + ((2 * i) * W + 2 * j) * L, xp + ((2 * i) * W + 2 * j + 1) * L,
                           xp + ((2 * i + 1) * W + 2 * j) * L, xp + ((2 * i + 1) * W + 2 * j + 1) * L};
          for (int l = 0; l < L; ++l) {
            // Row-major order, strict > : the first maximum wins, as in LibTorch.
            // A NaN is kept (it compares false), so it propagates as LibTorch's does.
            T m = q[0][l];
            uint8_t a = 0;
            for (uint8_t k = 1; k < 4; ++k)
              if (q[k][l] > m || std::isnan(q[k][l])) m = q[k][l], a = k;
            yp[(i * w + j) * L + l] = m;
            ap[(i * w + j) * L + l] = a;
          }
        }
    }
  });
}

template <class T, int L>
void unpool_groups(const T* dy, const uint8_t* arg, T* dx, int64_t groups, int64_t H, int64_t W) {
  const int64_t h = H / 2, w = W / 2;
  at::parallel_for(0, groups, plane_grain(H * W * L), [&](int64_t b, int64_t e) {
    for (int64_t p = b; p < e; ++p) {
      const T* dp = dy + p * h * w * L;
      const uint8_t* ap = arg + p * h * w * L;
      T* xp = dx + p * H * W * L;
      for (int64_t i = 0; i < h; ++i)
        for (int64_t j = 0; j < w; ++j) {
          T* q[4] = {xp + ((2 * i) * W + 2 * j) * L, xp + ((2 * i) * W + 2 * j + 1) * L, xp + ((2 * i + 1) * W + 2 * j) * L,
                     xp + ((2 * i + 1) * W + 2 * j + 1) * L};
          for (int l = 0; l < L; ++l) {
            const T g = dp[(i * w + j) * L + l];
            const uint8_t a = ap[(i * w + j) * L + l];
            for (uint8_t k = 0; k < 4; ++k) q[k][l] = a == k ? g : T(0);
          }
        }
    }
  });
}

struct MaxPool2Function : public torch::autograd::Function<MaxPool2Function> {
  static torch::Tensor forward(AutogradContext* ctx, const torch::Tensor& x_in) {
    RECORD_FUNCTION("iic::max-pool forward", std::vector<c10::IValue>());
    const torch::Tensor x = x_in.contiguous();
    const int64_t H = x.size(2), W = x.size(3), lanes = lanes_of(x);
    std::vector<int64_t> sizes = x.sizes().vec();
    sizes[2] = H / 2, sizes[3] = W / 2;
    torch::Tensor y = torch::empty(sizes, x.options());
    torch::Tensor arg = torch::empty(sizes, x.options().dtype(torch::kUInt8));
    AT_DISPATCH_FLOATING_TYPES(x.scalar_type(), "max_pool2", [&] {
      with_lanes(lanes, [&](auto L) {
        pool_groups<scalar_t, decltype(L)::value>(x.data_ptr<scalar_t>(), y.data_ptr<scalar_t>(), arg.data_ptr<uint8_t>(),
                                                  x.size(0) * x.size(1), H, W);
      });
    });
    ctx->save_for_backward({arg});
    ctx->saved_data["H"] = H;
    ctx->saved_data["W"] = W;
    return y;
  }

  static tensor_list backward(AutogradContext* ctx, tensor_list grads) {
    RECORD_FUNCTION("iic::max-pool backward", std::vector<c10::IValue>());
    const torch::Tensor arg = ctx->get_saved_variables()[0];
    const int64_t H = ctx->saved_data["H"].toInt(), W = ctx->saved_data["W"].toInt();
    const torch::Tensor dy = grads[0].contiguous();
    std::vector<int64_t> sizes = dy.sizes().vec();
    sizes[2] = H, sizes[3] = W;
    const int64_t lanes = lanes_of(dy);
    torch::Tensor dx = torch::empty(sizes, dy.options());
    AT_DISPATCH_FLOATING_TYPES(dy.scalar_type(), "max_pool2_backward", [&] {
      with_lanes(lanes, [&](auto L) {
        unpool_groups<scalar_t, decltype(L)::value>(dy.data_ptr<scalar_t>(), arg.data_ptr<uint8_t>(), dx.data_ptr<scalar_t>(),
                                                    dy.size(0) * dy.size(1), H, W);
      });
    });
    return {dx};
  }
};

}  // namespace

torch::Tensor max_pool2(const torch::Tensor& x) {
  if (!lanes_of(x) || x.size(2) % 2 || x.size(3) % 2)
    throw InputError("max_pool2: expected x [B, C, H, W] (or blocked [B, C/b, H, W, b], b 8 or 16) with H, W even");
  if (x.scalar_type() != torch::kFloat32 && x.scalar_type() != torch::kFloat64)
    throw InputError("max_pool2: float32 or float64 only");
  return MaxPool2Function::apply(x);
}

}  // namespace iic
