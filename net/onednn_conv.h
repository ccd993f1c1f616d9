#pragma once
// The U-Net's convolutions computed by oneDNN (the library LibTorch itself
// calls for convolutions) directly: the 3x3, stride-1, zero-padded
// (padding 1) ones and the 2x2 stride-2 transposed ones.
//
// Why not torch::conv2d: at batch 1 LibTorch 1.13 sends small inputs to
// im2col + GEMM, and where it does use oneDNN it re-creates the primitive
// descriptors and re-orders the weights on every call (forward, backward
// data and backward weights separately). With the primitives made once per
// shape and the weights re-ordered once per forward pass, the U-Net's 18
// convolutions measured about twice as fast (README, Benchmarks).
#include <torch/torch.h>

namespace iic {

// x: [B, Cin, H, W]; weight: [Cout, Cin, 3, 3], or onednn_weights() of it;
// bias: [Cout]; all float32 on the CPU. Returns [B, Cout, H, W], the same as
// torch::conv2d(x, weight, bias, 1, 1) up to float rounding. Differentiable
// in all three (only the gradients autograd asks for are computed; the
// weight's gradient comes in the weight's own layout).
// x may also be channel-blocked (to_blocked, with Cin and Cout multiples of
// the block): the result is then blocked too.
torch::Tensor onednn_conv3x3(const torch::Tensor& x, const torch::Tensor& weight, const torch::Tensor& bias);

// The U-Net's up-sampling: a 2 x 2 transposed convolution with stride 2.
// x: [B, Cin, H, W]; weight: [Cin, Cout, 2, 2] (LibTorch's layout); bias:
// [Cout]. Returns [B, Cout, 2H, 2W], the same as
// torch::conv_transpose2d(x, weight, bias, 2) up to float rounding
// (LibTorch's own kernel measured 2x slower here). Differentiable in all
// three. Blocked x (to_blocked): a blocked result, as onednn_conv3x3.
torch::Tensor onednn_up2x2(const torch::Tensor& x, const torch::Tensor& weight, const torch::Tensor& bias);

// Channel-blocked activations: [B, C, H, W] stored as [B, C/b, H, W, b]
// (oneDNN's nChw16c or nChw8c), the layout oneDNN's convolutions compute
// in. A U-Net that keeps its activations in it (the norms and the pooling
// take it too) skips the two reorders around every convolution pass.
// activation_block(): the block oneDNN picks on this CPU (16 with AVX-512,
// 8 with AVX2; 0: neither, stay plain), found once at run time.
int activation_block();
torch::Tensor to_blocked(const torch::Tensor& x, int64_t block);  // x [B, C, H, W], C % block == 0
torch::Tensor to_plain(const torch::Tensor& x);                   // back to [B, C, H, W]

// The weights in the blocked layout oneDNN's forward convolution picks for
// these channel counts, as a flat tensor of the same number of values (or
// the plain tensor itself where that layout would be padded). Keeping the
// parameter in this layout saves re-ordering it forward and its gradient
// backward on every step; Adam, being elementwise, does not care.
torch::Tensor onednn_weights(const torch::Tensor& oihw);
// Back to plain [Cout, Cin, 3, 3] (a 4-D input is returned as it is).
torch::Tensor plain_weights(const torch::Tensor& w, int64_t cout, int64_t cin);

}  // namespace iic
