#pragma once
// 2 x 2 max-pooling with stride 2 (the U-Net's down-sampling), as one
// LibTorch op with its own backward.
//
// Why not torch::max_pool2d: at batch 1 its kernel with indices measured
// several times slower than this plain loop over the U-Net's maps (README,
// Benchmarks), and its backward zero-fills and scatters through int64 indices.
#include <torch/torch.h>

namespace iic {

// x: [B, C, H, W] float32 or float64, H and W even. Returns [B, C, H/2, W/2],
// each value the maximum of its 2 x 2 block (ties: the first in row-major
// order, as torch::max_pool2d). The gradient goes to that element only.
// Blocked x [B, C/b, H, W, b] (net/onednn_conv.h's to_blocked): the same,
// in that layout.
torch::Tensor max_pool2(const torch::Tensor& x);

}  // namespace iic
