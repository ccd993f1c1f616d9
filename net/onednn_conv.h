#pragma once
// A 3x3, stride-1, zero-padded (padding 1) convolution computed by oneDNN
// (the library LibTorch itself calls for convolutions) directly.
//
// Why not torch::conv2d: at batch 1 LibTorch 1.13 sends small inputs to
// im2col + GEMM, and where it does use oneDNN it re-creates the primitive
// descriptors and re-orders the weights on every call (forward, backward
// data and backward weights separately). With the primitives made once per
// shape and the weights re-ordered once per forward pass, the U-Net's 18
// convolutions measured about twice as fast (README, Benchmarks).
#include <torch/torch.h>

namespace iic {

// x: [B, Cin, H, W], weight: [Cout, Cin, 3, 3], bias: [Cout] (may be
// undefined); all float32 on the CPU. Returns [B, Cout, H, W], the same as
// torch::conv2d(x, weight, bias, 1, 1) up to float rounding. Differentiable
// in all three (only the gradients autograd asks for are computed).
torch::Tensor onednn_conv3x3(const torch::Tensor& x, const torch::Tensor& weight, const torch::Tensor& bias);

}  // namespace iic
