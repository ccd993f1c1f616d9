#include "losses/losses.h"

#include <cmath>

#include "io/config.h"
#include "io/error.h"
#include "losses/gaussian_blur.h"

namespace iic {

namespace F = torch::nn::functional;

void SsimOptions::validate() const {
  if (window < 1 || window % 2 == 0) throw InputError("ssim window: must be an odd integer >= 1, got " + std::to_string(window));
  if (!(sigma > 0)) throw InputError("ssim sigma: must be > 0");
  if (!(k1 > 0) || !(k2 > 0)) throw InputError("ssim K1, K2: must be > 0");
  if (!(data_range > 0) || !std::isfinite(data_range)) throw InputError("ssim data range: must be > 0 and finite");
}

namespace {

// The window actually used for an H x W image: shrunk (sigma with it) when
// the image is smaller than the window, so tiny inputs stay defined.
SsimOptions fitted(const SsimOptions& opt, int64_t h, int64_t w) {
  SsimOptions o = opt;
  int64_t fit = std::min<int64_t>({opt.window, h, w});
  if (fit % 2 == 0) --fit;
  if (fit < opt.window) {
    o.sigma = opt.sigma * double(fit) / opt.window;
    o.window = int(fit);
  }
  return o;
}

// The normalised 1-D Gaussian whose outer product is the SSIM window.
std::vector<double> gaussian_taps(const SsimOptions& o) {
  std::vector<double> g(size_t(o.window));
  double sum = 0;
  for (int i = 0; i < o.window; ++i) {
    const double d = i - o.window / 2;
    sum += g[size_t(i)] = std::exp(-(d * d) / (2 * o.sigma * o.sigma));
  }
  for (double& v : g) v /= sum;
  return g;
}

}  // namespace

std::vector<double> ssim_window_taps(const SsimOptions& opt, int64_t h, int64_t w) {
  return gaussian_taps(fitted(opt, h, w));
}

torch::Tensor ssim_map(const torch::Tensor& x, const torch::Tensor& y, const SsimOptions& opt_in,
                       const torch::Tensor& weight) {
  opt_in.validate();
  TORCH_CHECK(x.dim() == 4 && x.sizes() == y.sizes(), "ssim: x and y must be [1,1,H,W] of one size");
  // A window shrunk to a small image keeps the constants (only its size and sigma change).
  const double C1 = std::pow(opt_in.k1 * opt_in.data_range, 2), C2 = std::pow(opt_in.k2 * opt_in.data_range, 2);
  torch::Tensor mx, my, exx, eyy, exy;
  // One separable Gaussian blur per group of moment maps. When only x needs
  // a gradient (the measured target y does not), the maps of y and of the
  // weight are blurred on their own without autograd, so the backward pass
  // blurs 3 maps instead of 5 (6); each map is blurred on its own, so the
  // values are the same.
  const std::vector<double> taps = ssim_window_taps(opt_in, x.size(2), x.size(3));
  auto blur = [&](std::vector<torch::Tensor> maps) { return separable_blur(torch::cat(maps, 1), taps).unbind(1); };
  const bool split = !y.requires_grad() && !(weight.defined() && weight.requires_grad());
  if (!weight.defined()) {
    if (split) {
      auto gx = blur({x, x * x, x * y});
      std::vector<torch::Tensor> gy;
      {
        torch::NoGradGuard ng;
        gy = blur({y, y * y});
      }
      mx = gx[0], exx = gx[1], exy = gx[2], my = gy[0], eyy = gy[1];
    } else {
      auto parts = blur({x, y, x * x, y * y, x * y});
      mx = parts[0], my = parts[1], exx = parts[2], eyy = parts[3], exy = parts[4];
    }
  } else {
    const auto& w = weight;
    std::vector<torch::Tensor> parts;
    if (split) {
      auto gx = blur({w * x, w * x * x, w * x * y});
      std::vector<torch::Tensor> gy;
      {
        torch::NoGradGuard ng;
        gy = blur({w, w * y, w * y * y});
      }
      parts = {gy[0], gx[0], gy[1], gx[1], gy[2], gx[2]};
    } else {
      parts = blur({w, w * x, w * y, w * x * x, w * y * y, w * x * y});
    }
    // Normalised convolution: local moments over the unmasked pixels only.
    auto m0 = parts[0].clamp_min(1e-6);
    mx = parts[1] / m0, my = parts[2] / m0, exx = parts[3] / m0, eyy = parts[4] / m0, exy = parts[5] / m0;
  }
  auto sxx = exx - mx * mx, syy = eyy - my * my, sxy = exy - mx * my;
  auto num = (2 * mx * my + C1) * (2 * sxy + C2);
  auto den = (mx * mx + my * my + C1) * (sxx + syy + C2);
  return (num / den).unsqueeze(1);
}

torch::Tensor ssim(const torch::Tensor& x, const torch::Tensor& y, const SsimOptions& opt, const torch::Tensor& weight) {
  auto map = ssim_map(x, y, opt, weight);
  if (!weight.defined()) return map.mean();
  const int64_t r = (x.size(2) - map.size(2)) / 2, c = (x.size(3) - map.size(3)) / 2;
  auto wc = weight.narrow(2, r, map.size(2)).narrow(3, c, map.size(3));
  auto total = wc.sum();
  return (map * wc).sum() / total.clamp_min(1e-12);
}

double ssim_value(const cv::Mat& a, const cv::Mat& b, const SsimOptions& opt) {
  if (a.size() != b.size() || a.empty()) throw InputError("ssim: the two images must have one, non-empty size");
  cv::Mat ad, bd;
  a.convertTo(ad, CV_64F);
  b.convertTo(bd, CV_64F);
  auto ta = torch::from_blob(ad.data, {1, 1, ad.rows, ad.cols}, torch::kFloat64).clone();
  auto tb = torch::from_blob(bd.data, {1, 1, bd.rows, bd.cols}, torch::kFloat64).clone();
  torch::NoGradGuard ng;
  return ssim(ta, tb, opt).item<double>();
}

namespace {

torch::Tensor weighted_mean(const torch::Tensor& v, const torch::Tensor& w) {
  if (!w.defined()) return v.mean();
  return (v * w).sum() / w.sum().clamp_min(1e-12);
}

// Multi-scale SSIM for small images: as many dyadic scales (up to 5) as keep
// the valid region of the 11 x 11 window non-empty (3 at 127 x 127: 127, 63,
// 31), Wang's 2003 weights renormalised over them, combined as a weighted
// mean of the per-scale SSIM. The weighted mean replaces the product of
// powers of the original, which is NaN when a noisy scale's contrast-
// structure term goes negative.
torch::Tensor ms_ssim_loss(const torch::Tensor& p, const torch::Tensor& t, const torch::Tensor& w) {
  static const double wang[5] = {0.0448, 0.2856, 0.3001, 0.2363, 0.1333};
  SsimOptions o;
  torch::Tensor x = p, y = t, ww = w, acc;
  double wsum = 0;
  for (int s = 0; s < 5; ++s) {
    if (s > 0 && std::min(x.size(2), x.size(3)) < 2 * o.window) break;
    auto v = ssim(x, y, o, ww) * wang[s];
    acc = acc.defined() ? acc + v : v;
    wsum += wang[s];
    if (ww.defined()) {
      auto pw = F::avg_pool2d(ww, F::AvgPool2dFuncOptions(2));
      x = F::avg_pool2d(x * ww, F::AvgPool2dFuncOptions(2)) / pw.clamp_min(1e-6);
      y = F::avg_pool2d(y * ww, F::AvgPool2dFuncOptions(2)) / pw.clamp_min(1e-6);
      ww = (pw > 0).to(x.scalar_type());
    } else {
      x = F::avg_pool2d(x, F::AvgPool2dFuncOptions(2));
      y = F::avg_pool2d(y, F::AvgPool2dFuncOptions(2));
    }
  }
  return 1 - acc / wsum;
}

// Signed square root with a bounded slope at 0 (1 / (2 sqrt(eps))).
torch::Tensor soft_sqrt(const torch::Tensor& x) {
  const double eps = 1e-4;
  return torch::sign(x) * (torch::sqrt(x.abs() + eps) - std::sqrt(eps));
}

}  // namespace

const std::vector<LossEntry>& loss_registry() {
  static const std::vector<LossEntry> reg = {
      {"ssim", "1 - SSIM (Wang 2004, 11x11 Gaussian, sigma 1.5): the paper's loss; structure-driven",
       [](const torch::Tensor& p, const torch::Tensor& t, const torch::Tensor& w) { return 1 - ssim(p, t, SsimOptions{}, w); }},
      {"l1", "mean |p - m|: robust to outliers and spikes, weak at long (faint) lags",
       [](const torch::Tensor& p, const torch::Tensor& t, const torch::Tensor& w) { return weighted_mean((p - t).abs(), w); }},
      {"l2", "mean (p - m)^2: the Gaussian-noise likelihood; dominated by the bright centre",
       [](const torch::Tensor& p, const torch::Tensor& t, const torch::Tensor& w) { return weighted_mean((p - t).square(), w); }},
      {"msssim", "1 - multi-scale SSIM (3 scales at 127x127, weighted mean): when coarse and fine structure both matter",
       [](const torch::Tensor& p, const torch::Tensor& t, const torch::Tensor& w) { return ms_ssim_loss(p, t, w); }},
      {"sqrt_ssim", "1 - SSIM of signed square roots: tames the dynamic range so faint long lags count; fits their noise in real estimates",
       [](const torch::Tensor& p, const torch::Tensor& t, const torch::Tensor& w) {
         SsimOptions o;
         return 1 - ssim(soft_sqrt(p), soft_sqrt(t), o, w);
       }},
      {"ssim_l1", "1 - SSIM + L1: SSIM's structure plus L1's absolute level; a robust combination",
       [](const torch::Tensor& p, const torch::Tensor& t, const torch::Tensor& w) {
         return 1 - ssim(p, t, SsimOptions{}, w) + weighted_mean((p - t).abs(), w);
       }},
  };
  return reg;
}

const LossEntry& find_loss(const std::string& name) {
  for (const auto& e : loss_registry())
    if (e.name == name) return e;
  std::string all, best;
  size_t bd = 1000;
  for (const auto& e : loss_registry()) {
    all += (all.empty() ? "" : ", ") + e.name;
    const size_t d = edit_distance(name, e.name);
    if (d < bd) bd = d, best = e.name;
  }
  throw InputError("unknown loss '" + name + "'; did you mean '" + best + "'? (valid: " + all + ")");
}

}  // namespace iic

#include "losses/loss_names.h"

namespace iic {

std::vector<std::string> loss_names() {
  std::vector<std::string> n;
  for (const auto& e : loss_registry()) n.push_back(e.name);
  return n;
}

std::string loss_descriptions() {
  std::string s;
  for (const auto& e : loss_registry()) {
    std::string n = e.name;
    n.resize(11, ' ');
    s += n + e.description + "\n";
  }
  return s;
}

}  // namespace iic
