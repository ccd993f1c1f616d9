#pragma once
// The U-Net's own kernels run on plain [B, C, H, W] planes (one channel's
// values contiguous) or on channel-blocked [B, C/b, H, W, b] activations
// (net/onednn_conv.h); with_lanes hands a kernel the block as a
// compile-time constant, so its inner loop over a position's channels
// vectorises (1: plain).
#include <cstdint>
#include <type_traits>

#include <ATen/core/Tensor.h>

namespace iic {

// x's channel block: 1 for plain [B, C, H, W], b for blocked
// [B, C/b, H, W, b] with b 8 or 16, 0 for any other shape.
inline int64_t lanes_of(const at::Tensor& x) {
  if (x.dim() == 4) return 1;
  if (x.dim() == 5 && (x.size(4) == 8 || x.size(4) == 16)) return x.size(4);
  return 0;
}

template <class F>
void with_lanes(int64_t lanes, F f) {
  if (lanes == 16) f(std::integral_constant<int, 16>{});
  else if (lanes == 8) f(std::integral_constant<int, 8>{});
  else f(std::integral_constant<int, 1>{});
}

}  // namespace iic
