#include "net/max_pool2.h"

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
void pool_planes(const T* x, T* y, uint8_t* arg, int64_t planes, int64_t H, int64_t W) {
  const int64_t h = H / 2, w = W / 2;
  at::parallel_for(0, planes, plane_grain(H * W), [&](int64_t b, int64_t e) {
    for (int64_t p = b; p < e; ++p) {
      const T* xp = x + p * H * W;
      T* yp = y + p * h * w;
      uint8_t* ap = arg + p * h * w;
      for (int64_t i = 0; i < h; ++i) {
        const T* r0 = xp + 2 * i * W;
        const T* r1 = r0 + W;
        for (int64_t j = 0; j < w; ++j) {
          // Row-major order, strict > : the first maximum wins, as in LibTorch.
          // A NaN is kept (it compares false), so it propagates as LibTorch's does.
          T m = r0[2 * j];
          uint8_t a = 0;
          if (r0[2 * j + 1] > m || std::isnan(r0[2 * j + 1])) m = r0[2 * j + 1], a = 1;
          if (r1[2 * j] > m || std::isnan(r1[2 * j])) m = r1[2 * j], a = 2;
          if (r1[2 * j + 1] > m || std::isnan(r1[2 * j + 1])) m = r1[2 * j + 1], a = 3;
          yp[i * w + j] = m;
          ap[i * w + j] = a;
        }
      }
    }
  });
}

template <class T>
void unpool_planes(const T* dy, const uint8_t* arg, T* dx, int64_t planes, int64_t H, int64_t W) {
  const int64_t h = H / 2, w = W / 2;
  at::parallel_for(0, planes, plane_grain(H * W), [&](int64_t b, int64_t e) {
    for (int64_t p = b; p < e; ++p) {
      const T* dp = dy + p * h * w;
      const uint8_t* ap = arg + p * h * w;
      T* xp = dx + p * H * W;
      for (int64_t i = 0; i < h; ++i) {
        T* r0 = xp + 2 * i * W;
        T* r1 = r0 + W;
        for (int64_t j = 0; j < w; ++j) {
          const T g = dp[i * w + j];
          const uint8_t a = ap[i * w + j];
          r0[2 * j] = a == 0 ? g : T(0);
          r0[2 * j + 1] = a == 1 ? g : T(0);
          r1[2 * j] = a == 2 ? g : T(0);
          r1[2 * j + 1] = a == 3 ? g : T(0);
        }
      }
    }
  });
}

struct MaxPool2Function : public torch::autograd::Function<MaxPool2Function> {
  static torch::Tensor forward(AutogradContext* ctx, const torch::Tensor& x_in) {
    RECORD_FUNCTION("iic::max-pool forward", std::vector<c10::IValue>());
    const torch::Tensor x = x_in.contiguous();
    const int64_t B = x.size(0), C = x.size(1), H = x.size(2), W = x.size(3);
    torch::Tensor y = torch::empty({B, C, H / 2, W / 2}, x.options());
    torch::Tensor arg = torch::empty({B, C, H / 2, W / 2}, x.options().dtype(torch::kUInt8));
    AT_DISPATCH_FLOATING_TYPES(x.scalar_type(), "max_pool2", [&] {
      pool_planes<scalar_t>(x.data_ptr<scalar_t>(), y.data_ptr<scalar_t>(), arg.data_ptr<uint8_t>(), B * C, H, W);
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
    torch::Tensor dx = torch::empty({dy.size(0), dy.size(1), H, W}, dy.options());
    AT_DISPATCH_FLOATING_TYPES(dy.scalar_type(), "max_pool2_backward", [&] {
      unpool_planes<scalar_t>(dy.data_ptr<scalar_t>(), arg.data_ptr<uint8_t>(), dx.data_ptr<scalar_t>(),
                              dy.size(0) * dy.size(1), H, W);
    });
    return {dx};
  }
};

}  // namespace

torch::Tensor max_pool2(const torch::Tensor& x) {
  if (x.dim() != 4 || x.size(2) % 2 || x.size(3) % 2) throw InputError("max_pool2: expected x [B, C, H, W] with H, W even");
  if (x.scalar_type() != torch::kFloat32 && x.scalar_type() != torch::kFloat64)
    throw InputError("max_pool2: float32 or float64 only");
  return MaxPool2Function::apply(x);
}

}  // namespace iic
