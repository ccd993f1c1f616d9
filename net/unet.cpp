#include "net/unet.h"

#include <algorithm>
#include <limits>
#include <sstream>

#include "io/error.h"
#include "net/instance_norm_act.h"
#include "net/max_pool2.h"
#include "net/onednn_conv.h"

namespace iic {

namespace nn = torch::nn;
namespace F = torch::nn::functional;

namespace {

// A 3x3 convolution with zero padding 1, by oneDNN directly (kernels "iic";
// see net/onednn_conv.h) or by torch::conv2d ("torch"). For the latter:
// LibTorch 1.13 sends a batch-1 float32 convolution to oneDNN only when its
// input has more than 20480 elements, and smaller ones to im2col + GEMM,
// which measured 2.2x slower here for 64 -> 64 channels at 16 x 16, so
// where padding the input explicitly crosses that threshold it is done
// (the same convolution).
class Conv3x3Impl : public nn::Module {
 public:
  Conv3x3Impl(int64_t cin, int64_t cout, bool onednn) : onednn_(onednn) {
    // LibTorch's initialisation either way (the same random draws, so both
    // kernel sets start from the same network).
    nn::Conv2d conv(nn::Conv2dOptions(cin, cout, 3).padding(1));
    if (!onednn_) {
      conv_ = register_module("conv", conv);
      return;
    }
    // The weights live in oneDNN's layout (net/onednn_conv.h).
    weight_ = register_parameter("weight", onednn_weights(conv->weight.detach()));
    bias_ = register_parameter("bias", conv->bias.detach().clone());
  }
  torch::Tensor forward(const torch::Tensor& x) {
    if (onednn_) return onednn_conv3x3(x, weight_, bias_);
    constexpr int64_t kOneDnnMinInput = 20480;
    const int64_t padded = x.size(0) * x.size(1) * (x.size(2) + 2) * (x.size(3) + 2);
    if (x.numel() <= kOneDnnMinInput && padded > kOneDnnMinInput)
      return F::conv2d(F::pad(x, F::PadFuncOptions({1, 1, 1, 1})), conv_->weight, F::Conv2dFuncOptions().bias(conv_->bias));
    return conv_->forward(x);
  }

 private:
  bool onednn_;
  nn::Conv2d conv_{nullptr};
  torch::Tensor weight_, bias_;
};
TORCH_MODULE(Conv3x3);

// Instance norm then LeakyReLU in one op (net/instance_norm_act.h).
class InstanceNormLeakyReluImpl : public nn::Module {
 public:
  explicit InstanceNormLeakyReluImpl(double slope) : slope_(slope) {}
  torch::Tensor forward(const torch::Tensor& x) { return instance_norm_leaky_relu(x, slope_); }

 private:
  double slope_;
};
TORCH_MODULE(InstanceNormLeakyRelu);

// A 1 x 1 convolution as one matrix product: LibTorch's convolution path
// measured 6x slower for the output's 16 -> 1 channel case.
torch::Tensor conv1x1(const torch::Tensor& x, const torch::Tensor& weight, const torch::Tensor& bias) {
  const int64_t B = x.size(0), C = x.size(1), H = x.size(2), W = x.size(3), O = weight.size(0);
  const torch::Tensor w = weight.view({O, C});
  return (B == 1 ? torch::addmm(bias.view({O, 1}), w, x.view({C, H * W}))
                 : torch::matmul(w, x.view({B, C, H * W})) + bias.view({1, O, 1}))
      .view({B, O, H, W});
}

}  // namespace

nn::Sequential UNetImpl::block(int64_t cin, int64_t cout) {
  const double s = options_.leaky_slope();
  if (own_kernels_)
    return nn::Sequential(Conv3x3(cin, cout, true), InstanceNormLeakyRelu(s), Conv3x3(cout, cout, true),
                          InstanceNormLeakyRelu(s));
  return nn::Sequential(Conv3x3(cin, cout, false), nn::InstanceNorm2d(cout),
                        nn::LeakyReLU(nn::LeakyReLUOptions().negative_slope(s)), Conv3x3(cout, cout, false),
                        nn::InstanceNorm2d(cout), nn::LeakyReLU(nn::LeakyReLUOptions().negative_slope(s)));
}

UNetImpl::UNetImpl(const UNetOptions& options) : options_(options) {
  if (options_.levels() < 1 || options_.levels() > 8) throw InputError("net.levels: must be in 1..8");
  if (options_.in_channels() < 1 || options_.base_channels() < 1) throw InputError("net channels: must be >= 1");
  const std::string o = options_.output();
  if (o != "sigmoid" && o != "softplus" && o != "relu" && o != "square")
    throw InputError("net.output '" + o + "': expected sigmoid, softplus, relu or square");
  if (options_.kernels() != "iic" && options_.kernels() != "torch")
    throw InputError("kernels '" + options_.kernels() + "': expected iic or torch");
  if (!(options_.leaky_slope() > 0)) throw InputError("net.leaky_slope: must be > 0");
  own_kernels_ = options_.kernels() == "iic";
  block_ = own_kernels_ ? activation_block() : 0;
  for (int64_t l = 0; l < options_.levels(); ++l)
    if ((options_.base_channels() << l) % std::max<int64_t>(block_, 1)) block_ = 0;
  if (options_.in_channels() % std::max<int64_t>(block_, 1)) block_ = 0;
  down_ = register_module("down", nn::ModuleList());
  up_ = register_module("up", nn::ModuleList());
  dec_ = register_module("dec", nn::ModuleList());
  int64_t c = options_.in_channels();
  for (int64_t l = 0; l < options_.levels(); ++l) {
    const int64_t k = options_.base_channels() << l;
    down_->push_back(block(c, k));
    c = k;
  }
  for (int64_t l = options_.levels() - 2; l >= 0; --l) {
    const int64_t k = options_.base_channels() << l;
    up_->push_back(nn::ConvTranspose2d(nn::ConvTranspose2dOptions(c, k, 2).stride(2)));
    dec_->push_back(block(2 * k, k));
    c = k;
  }
  out_ = register_module("out", nn::Conv2d(nn::Conv2dOptions(c, 1, 1)));
}

// 2 x 2 max-pooling in ceil mode: an odd side's last row (column) is
// pooled alone (padded with -inf, which no maximum takes).
torch::Tensor UNetImpl::pool(torch::Tensor x) const {
  const int64_t ph = x.size(2) % 2, pw = x.size(3) % 2;
  if (ph || pw) {
    const double lowest = -std::numeric_limits<double>::infinity();
    std::vector<int64_t> pad = {0, pw, 0, ph};  // the last dimension first: W, then H
    if (x.dim() == 5) pad.insert(pad.begin(), {0, 0});  // blocked: the block's lanes are last
    x = F::pad(x, F::PadFuncOptions(pad).value(lowest));
  }
  return own_kernels_ ? max_pool2(x) : F::max_pool2d(x, F::MaxPool2dFuncOptions(2));
}

torch::Tensor UNetImpl::forward(torch::Tensor x) {
  // Every level on the grid it has (no padding to a multiple of 16: a
  // latent of 33 would cost what 48 does): the pooling in ceil mode, each
  // up-sampling cropped to its skip.
  // In the convolutions' own layout from the input to the last block.
  if (block_) x = to_blocked(x, block_);
  std::vector<torch::Tensor> skips;
  const size_t L = down_->size();
  for (size_t i = 0; i < L; ++i) {
    x = down_[i]->as<nn::Sequential>()->forward(x);
    if (i + 1 < L) {
      skips.push_back(x);
      x = pool(x);
    }
  }
  for (size_t i = 0; i < up_->size(); ++i) {
    auto& up = *up_[i]->as<nn::ConvTranspose2d>();
    const torch::Tensor& skip = skips[skips.size() - 1 - i];
    x = own_kernels_ ? onednn_up2x2(x, up.weight, up.bias) : up.forward(x);
    if (x.size(2) != skip.size(2) || x.size(3) != skip.size(3))
      x = x.narrow(2, 0, skip.size(2)).narrow(3, 0, skip.size(3));
    x = dec_[i]->as<nn::Sequential>()->forward(torch::cat({x, skip}, 1));
  }
  if (block_) x = to_plain(x);
  x = own_kernels_ ? conv1x1(x, out_->weight, out_->bias) : out_->forward(x);
  const std::string& o = options_.output();
  if (o == "sigmoid") x = torch::sigmoid(x);
  else if (o == "softplus") x = F::softplus(x);
  else if (o == "relu") x = torch::relu(x);
  else x = x * x;
  return x;
}

int64_t UNetImpl::parameter_count() const {
  int64_t n = 0;
  for (const auto& p : parameters()) n += p.numel();
  return n;
}

std::string UNetImpl::describe(int64_t size) {
  std::ostringstream s;
  s << "U-Net: " << options_.levels() << " levels, input " << options_.in_channels() << " x " << size << " x " << size;
  s << ", output 1 x " << size << " x " << size << " (" << options_.output() << ")\n";
  s << "layer                         shape (C x H x W)      parameters\n";
  auto row = [&](const std::string& name, int64_t c, int64_t hw, torch::nn::Module& mod) {
    int64_t n = 0;
    for (const auto& p : mod.parameters()) n += p.numel();
    char buf[160];
    std::snprintf(buf, sizeof buf, "%-29s %4lld x %4lld x %4lld    %10lld\n", name.c_str(), (long long)c, (long long)hw,
                  (long long)hw, (long long)n);
    s << buf;
  };
  std::vector<int64_t> side = {size};  // each level's grid (ceil-mode pooling)
  for (size_t i = 1; i < down_->size(); ++i) side.push_back((side.back() + 1) / 2);
  for (size_t i = 0; i < down_->size(); ++i)
    row("down" + std::to_string(i + 1) + " (2x conv3x3+IN+LReLU)", options_.base_channels() << i, side[i], *down_[i]);
  for (size_t i = 0; i < up_->size(); ++i) {
    const int64_t hw = side[up_->size() - 1 - i];
    const int64_t k = options_.base_channels() << (up_->size() - 1 - i);
    row("up" + std::to_string(i + 1) + " (convT 2x2 s2)", k, hw, *up_[i]);
    row("dec" + std::to_string(i + 1) + " (cat skip, 2x conv)", k, hw, *dec_[i]);
  }
  row("out (conv1x1 + " + options_.output() + ")", 1, size, *out_);
  s << "total parameters: " << parameter_count() << "\n";
  return s.str();
}

}  // namespace iic

#include "net/unet_summary.h"

namespace iic {

std::string describe_unet(int size, int in_channels, const std::string& output) {
  if (size < 1) throw InputError("net --size: must be >= 1");
  UNet net(UNetOptions().in_channels(in_channels).output(output));
  return net->describe(size);
}

}  // namespace iic
