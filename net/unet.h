#pragma once
// The U-Net of the paper's self-supervised reconstruction (Sec. 4): five
// levels, channels doubling 16 -> 256, 3x3 zero-padded convolutions, each
// followed by instance normalisation and LeakyReLU; max-pooling down,
// transposed convolution up, skip connections; one non-negative output channel.
// Written the PyTorch C++ frontend way (Options + Impl + TORCH_MODULE).
#include <string>

#include <torch/torch.h>

namespace iic {

struct UNetOptions {
  TORCH_ARG(int64_t, in_channels) = 32;
  TORCH_ARG(int64_t, base_channels) = 16;  // level 1; doubled at each level
  TORCH_ARG(int64_t, levels) = 5;          // 16, 32, 64, 128, 256
  TORCH_ARG(double, leaky_slope) = 0.2;
  // Output non-linearity, which makes l >= 0: "sigmoid", "softplus", "relu", "square".
  TORCH_ARG(std::string, output) = "sigmoid";
  // Whose kernels run the network: "iic" (the 3x3 and transposed
  // convolutions by oneDNN directly, net/onednn_conv.h; instance norm +
  // LeakyReLU fused, net/instance_norm_act.h; net/max_pool2.h; the 1x1 output
  // convolution as a matrix product; the activations kept in oneDNN's
  // channel-blocked layout throughout; about 1.4x faster steps here) or
  // "torch" (LibTorch's modules). The same network either way, to float rounding.
  TORCH_ARG(std::string, kernels) = "iic";
};

class UNetImpl : public torch::nn::Module {
 public:
  explicit UNetImpl(const UNetOptions& options = {});
  // x: [B, in_channels, H, W], any H, W >= 1, each level on its own grid
  // (ceil-mode pooling, up-sampling cropped to the skip). Returns
  // [B, 1, H, W], non-negative.
  torch::Tensor forward(torch::Tensor x);
  // One line per layer and the parameter count, for `iic net`.
  std::string describe(int64_t size);
  int64_t parameter_count() const;
  const UNetOptions& options() const { return options_; }

 private:
  torch::nn::Sequential block(int64_t cin, int64_t cout);
  torch::Tensor pool(torch::Tensor x) const;
  UNetOptions options_;
  bool own_kernels_ = true;  // options_.kernels() == "iic", decided once
  // > 0: the activations stay channel-blocked between the input and the
  // output convolution (own kernels, every channel count a multiple of it).
  int64_t block_ = 0;
  torch::nn::ModuleList down_{nullptr}, up_{nullptr}, dec_{nullptr};
  torch::nn::Conv2d out_{nullptr};
};
TORCH_MODULE(UNet);

}  // namespace iic
