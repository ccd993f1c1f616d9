#pragma once
// The SSIM's local means: each channel correlated with a separable window
// (g outer g) over the valid region, as a LibTorch op with its own backward.
//
// Why not a depthwise torch::conv2d with the 11 x 11 window: that costs
// 121 multiply-adds per pixel and runs on oneDNN's depthwise kernel; the
// two 11-tap passes cost 22 and, for the DIP's 127 x 127 maps, measured
// several times faster forward and backward (README, Benchmarks).
#include <vector>

#include <torch/torch.h>

namespace iic {

// x: [B, C, H, W], float32 or float64, H and W >= g.size(). Returns
// [B, C, H - k + 1, W - k + 1] with out[i][j] = sum_{s,t} g[s] g[t] x[i+s][j+t]
// (k = g.size()): the same as F::conv2d(x, outer(g, g) per channel, groups C)
// up to rounding. Differentiable in x.
torch::Tensor separable_blur(const torch::Tensor& x, const std::vector<double>& g);

// The same on one float32 H x W plane, for kernels that fuse it with their
// own arithmetic: out is (H - k + 1) x (W - k + 1), tmp (H - k + 1) x W.
void blur_plane(const float* x, float* tmp, float* out, int64_t H, int64_t W, const std::vector<float>& g);
// Its adjoint: dout (H - k + 1) x (W - k + 1) -> dx (H x W), overwritten.
void blur_plane_adjoint(const float* dout, float* tmp, float* dx, int64_t H, int64_t W, const std::vector<float>& g);

}  // namespace iic
