#pragma once
// Instance normalisation (no affine parameters, biased variance, as
// torch::nn::InstanceNorm2d's defaults) followed by LeakyReLU, as one
// LibTorch op with a hand-written backward.
//
// Why fused: at the U-Net's sizes LibTorch runs instance norm as a batch
// norm over a reshaped tensor plus a separate LeakyReLU, six passes and
// their dispatch per block forward and backward; one pass each way measured
// about twice as fast over the 18 blocks (README, Benchmarks).
#include <torch/torch.h>

namespace iic {

// x: [B, C, H, W] float32 or float64; slope > 0 (the backward recovers the
// normalised input from the output, which needs an invertible LeakyReLU).
// Equal to leaky_relu(instance_norm(x, eps), slope) up to rounding. x may
// also be channel-blocked, [B, C/b, H, W, b] (net/onednn_conv.h's
// to_blocked): the same values to the bit, in that layout.
torch::Tensor instance_norm_leaky_relu(const torch::Tensor& x, double slope, double eps = 1e-5);

}  // namespace iic
