// Everything that needs LibTorch, in one translation unit (they compile
// slowly): SSIM and the losses, the U-Net, the differentiable model, DIP.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>

#include <opencv2/imgproc.hpp>

#include "io/error.h"
#include "losses/fitted_ssim.h"
#include "losses/gaussian_blur.h"
#include "losses/losses.h"
#include "net/instance_norm_act.h"
#include "net/max_pool2.h"
#include "net/onednn_conv.h"
#include "net/unet.h"
#include "physics/autocorr.h"
#include "physics/drawn_objects.h"
#include "physics/glyphs.h"
#include "recon/dip.h"
#include "recon/dip_model.h"
#include "recon/ensemble_members.h"
#include "recon/fused_adam.h"
#include "recon/metrics.h"
#include "recon/torus.h"
#include "test_util.h"

using namespace iic;

namespace {

torch::Tensor to_t(const cv::Mat& m) {
  cv::Mat d;
  m.convertTo(d, CV_64F);
  return torch::from_blob(d.data, {1, 1, d.rows, d.cols}, torch::kFloat64).clone();
}

// Independent SSIM: explicit window loops in double (Wang et al. 2004).
double ssim_reference(const cv::Mat& x, const cv::Mat& y, double L, int win = 11, double sigma = 1.5) {
  std::vector<double> g(win);
  double gs = 0;
  for (int i = 0; i < win; ++i) gs += g[i] = std::exp(-double((i - win / 2) * (i - win / 2)) / (2 * sigma * sigma));
  const double C1 = std::pow(0.01 * L, 2), C2 = std::pow(0.03 * L, 2);
  double total = 0;
  int count = 0;
  for (int i = 0; i + win <= x.rows; ++i)
    for (int j = 0; j + win <= x.cols; ++j) {
      double mx = 0, my = 0, xx = 0, yy = 0, xy = 0;
      for (int a = 0; a < win; ++a)
        for (int b = 0; b < win; ++b) {
          const double w = g[a] * g[b] / (gs * gs), u = x.at<double>(i + a, j + b), v = y.at<double>(i + a, j + b);
          mx += w * u, my += w * v, xx += w * u * u, yy += w * v * v, xy += w * u * v;
        }
      const double sx = xx - mx * mx, sy = yy - my * my, sxy = xy - mx * my;
      total += ((2 * mx * my + C1) * (2 * sxy + C2)) / ((mx * mx + my * my + C1) * (sx + sy + C2));
      ++count;
    }
  return total / count;
}

double fd_check(const LossFn& fn, const torch::Tensor& p0, const torch::Tensor& t, const torch::Tensor& w, int probes,
                uint64_t seed) {
  auto p = p0.clone().set_requires_grad(true);
  fn(p, t, w).backward();
  const auto grad = p.grad();
  std::mt19937_64 rng(seed);
  double worst = 0;
  for (int k = 0; k < probes; ++k) {
    const int64_t i = rng() % p0.size(2), j = rng() % p0.size(3);
    const double h = 1e-6;
    auto a = p0.clone(), b = p0.clone();
    a[0][0][i][j] += h;
    b[0][0][i][j] -= h;
    const double num = (fn(a, t, w).item<double>() - fn(b, t, w).item<double>()) / (2 * h);
    const double ana = grad[0][0][i][j].item<double>();
    worst = std::max(worst, std::abs(num - ana) / std::max(1e-6, std::abs(num) + std::abs(ana)));
  }
  return worst;
}

// The value and the three gradients of a convolution-like op against
// LibTorch's: run(true) is ours, run(false) LibTorch's; each returns
// {y, dy/dx, dy/dweight, dy/dbias}. Relative to each one's largest entry.
void expect_same_as_torch(const std::function<std::vector<torch::Tensor>(bool)>& run, const std::string& where) {
  const auto a = run(true), r = run(false);
  const char* what[4] = {"value", "d/dx", "d/dweight", "d/dbias"};
  for (int k = 0; k < 4; ++k) {
    ASSERT_EQ(a[k].sizes(), r[k].sizes()) << what[k] << " at " << where;
    const double scale = r[k].abs().max().item<double>();
    EXPECT_GT(scale, 0.0) << what[k] << " at " << where;
    EXPECT_LT((a[k] - r[k]).abs().max().item<double>(), 1e-5 * scale + 1e-6) << what[k] << " at " << where;
  }
}

}  // namespace

TEST(Ssim, MatchesAnIndependentImplementation) {
  for (uint64_t seed : {1, 2, 3}) {
    const cv::Mat a = iic::test::random_image(31, 27, seed), b = iic::test::random_image(31, 27, seed + 10);
    SsimOptions o;
    EXPECT_NEAR(ssim_value(a, b, o), ssim_reference(a, b, 1.0), 1e-6);
    const cv::Mat g1 = render_glyph("latin-F", 40), g2 = render_glyph("latin-R", 40);
    EXPECT_NEAR(ssim_value(g1, g2, o), ssim_reference(g1, g2, 1.0), 1e-6);
    const cv::Mat noisy = g1 + 0.2 * iic::test::random_image(40, 40, seed + 20);
    EXPECT_NEAR(ssim_value(g1, noisy, o), ssim_reference(g1, noisy, 1.0), 1e-6);
  }
  const cv::Mat x = 5.0 * iic::test::random_image(20, 20, 4), y = x + iic::test::random_image(20, 20, 5);
  SsimOptions o;
  o.data_range = 6.0;
  EXPECT_NEAR(ssim_value(x, y, o), ssim_reference(x, y, 6.0), 1e-6);
}

TEST(Ssim, IdenticalImagesGiveOneAndSmallImagesStayDefined) {
  const cv::Mat a = iic::test::random_image(25, 25, 7);
  EXPECT_NEAR(ssim_value(a, a), 1.0, 1e-12);
  for (int n : {1, 2, 5}) {
    const cv::Mat s = iic::test::random_image(n, n, 8);
    EXPECT_TRUE(std::isfinite(ssim_value(s, s * 0.5))) << n;
  }
  EXPECT_THROW(ssim_value(a, a(cv::Rect(0, 0, 5, 5))), InputError);
  SsimOptions bad;
  bad.window = 10;
  EXPECT_THROW(ssim_value(a, a, bad), InputError);
}

TEST(Losses, GradientsMatchCentralDifferences) {
  const auto p = to_t(iic::test::random_image(23, 23, 11, 0.05, 1.0));
  const auto t = to_t(iic::test::random_image(23, 23, 12, 0.05, 1.0));
  cv::Mat wm = cv::Mat::ones(23, 23, CV_64F);
  wm.at<double>(11, 11) = 0;
  const auto w = to_t(wm);
  for (const auto& e : loss_registry()) {
    EXPECT_LT(fd_check(e.fn, p, t, torch::Tensor(), 12, 1), 1e-4) << e.name;
    EXPECT_LT(fd_check(e.fn, p, t, w, 12, 2), 1e-4) << e.name << " (masked)";
  }
}

TEST(Losses, MaskedPixelsHaveNoInfluence) {
  const auto t = to_t(iic::test::random_image(25, 25, 3));
  cv::Mat wm = cv::Mat::ones(25, 25, CV_64F);
  wm.row(12) = 0.0;
  const auto w = to_t(wm);
  auto p = to_t(iic::test::random_image(25, 25, 4));
  for (const auto& e : loss_registry()) {
    auto p1 = p.clone().set_requires_grad(true);
    const auto l1 = e.fn(p1, t, w);
    l1.backward();
    EXPECT_EQ(p1.grad()[0][0][12].abs().max().item<double>(), 0.0) << e.name;
    auto p2 = p.clone();
    p2[0][0][12] = 1e3;  // change only masked pixels, in both inputs
    auto t2 = t.clone();
    t2[0][0][12] = -5.0;
    EXPECT_NEAR(e.fn(p2, t2, w).item<double>(), l1.item<double>(), 1e-12) << e.name;
  }
}

TEST(Losses, StableOnStiffInputs) {
  const int n = 31;
  std::vector<std::pair<std::string, torch::Tensor>> cases;
  cases.push_back({"constant", torch::full({1, 1, n, n}, 0.5, torch::kFloat32)});
  cases.push_back({"zeros", torch::zeros({1, 1, n, n}, torch::kFloat32)});
  cases.push_back({"negative", torch::rand({1, 1, n, n}) - 0.7});
  auto spike = torch::rand({1, 1, n, n}) * 1e-6;
  spike[0][0][n / 2][n / 2] = 1.0;
  cases.push_back({"zero-lag spike 1e6", spike});
  // 1e-12 .. 1e12, normalised as the solver does before comparing.
  auto range = torch::pow(10.0, torch::linspace(-12, 12, n * n)).reshape({1, 1, n, n}).to(torch::kFloat32);
  cases.push_back({"dynamic range 1e-12..1e12", normalize_autocorr(range, "peak")});
  cases.push_back({"all-zero normalised", normalize_autocorr(torch::zeros({1, 1, n, n}), "peak")});
  for (const auto& e : loss_registry())
    for (const auto& [name, x] : cases) {
      auto p = x.clone().set_requires_grad(true);
      const auto l = e.fn(p, x.flip({2, 3}).contiguous(), torch::Tensor());
      l.backward();
      EXPECT_TRUE(std::isfinite(l.item<double>())) << e.name << " / " << name;
      EXPECT_TRUE(torch::isfinite(p.grad()).all().item<bool>()) << e.name << " / " << name;
    }
}

TEST(Losses, RegistryNamesUnknownOnes) {
  EXPECT_NO_THROW(find_loss("ssim"));
  try {
    find_loss("ssmi");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("did you mean 'ssim'"), std::string::npos) << e.what();
  }
}

TEST(Model, TorchAutocorrelationEqualsTheFftwOne) {
  const cv::Mat a = iic::test::random_image(13, 13, 21);
  const auto t = autocorr_torch(to_t(a));
  const cv::Mat ref = autocorrelation(a);
  ASSERT_EQ(t.size(2), 25);
  double worst = 0;
  for (int r = 0; r < 25; ++r)
    for (int c = 0; c < 25; ++c) worst = std::max(worst, std::abs(t[0][0][r][c].item<double>() - ref.at<double>(r, c)));
  EXPECT_LT(worst, 1e-10);
  // And its gradient against central differences.
  const LossFn fn = [](const torch::Tensor& l, const torch::Tensor& m, const torch::Tensor&) {
    return (autocorr_torch(l) - m).square().sum();
  };
  EXPECT_LT(fd_check(fn, to_t(a), to_t(iic::test::random_image(25, 25, 5)), torch::Tensor(), 10, 3), 1e-5);
  // A non-square latent, so rows and columns mixed up in the backward pass show.
  EXPECT_LT(fd_check(fn, to_t(iic::test::random_image(9, 14, 22)), to_t(iic::test::random_image(17, 27, 6)),
                     torch::Tensor(), 10, 4), 1e-5);
}

TEST(OneDnnConv, MatchesTorchConv2dAndItsGradients) {
  // Against LibTorch's own convolution: channel counts on and off oneDNN's
  // 16-wide blocks, batch 2, non-square and 1 x 1 images, the U-Net's
  // deepest shape; values and all three gradients.
  struct Shape { int64_t b, cin, cout, h, w; };
  torch::manual_seed(11);
  for (const Shape s : {Shape{1, 32, 16, 20, 20}, Shape{1, 16, 32, 8, 8}, Shape{2, 3, 5, 7, 9}, Shape{1, 256, 256, 4, 4},
                        Shape{1, 16, 16, 1, 1}}) {
    const auto x0 = torch::randn({s.b, s.cin, s.h, s.w}), w0 = torch::randn({s.cout, s.cin, 3, 3}) * 0.1,
               b0 = torch::randn({s.cout}), gy = torch::randn({s.b, s.cout, s.h, s.w});
    auto run = [&](bool onednn) {
      auto x = x0.clone().requires_grad_(true), w = w0.clone().requires_grad_(true), b = b0.clone().requires_grad_(true);
      auto y = onednn ? onednn_conv3x3(x, w, b) : torch::conv2d(x, w, b, 1, 1);
      y.backward(gy);
      return std::vector<torch::Tensor>{y.detach(), x.grad(), w.grad(), b.grad()};
    };
    expect_same_as_torch(run, std::to_string(s.b) + "x" + std::to_string(s.cin) + "->" + std::to_string(s.cout) + " " +
                                  std::to_string(s.h) + "x" + std::to_string(s.w));
  }
  // Only the gradients asked for: a fixed input (the U-Net's z) and bias.
  auto x = torch::randn({1, 16, 6, 6}), w = torch::randn({16, 16, 3, 3}).requires_grad_(true), b = torch::zeros({16});
  onednn_conv3x3(x, w, b).sum().backward();
  EXPECT_FALSE(x.grad().defined());
  EXPECT_FALSE(b.grad().defined());
  const auto w2 = w.detach().clone().requires_grad_(true);
  torch::conv2d(x, w2, b, 1, 1).sum().backward();
  EXPECT_LT((w.grad() - w2.grad()).abs().max().item<double>(), 1e-4 * w2.grad().abs().max().item<double>());
  // Weights kept in oneDNN's own layout (as the U-Net keeps them): the same
  // convolution, and the gradient in that layout.
  const auto x3 = torch::randn({1, 32, 10, 10}), w3 = torch::randn({64, 32, 3, 3}) * 0.1, b3 = torch::randn({64});
  auto stored = onednn_weights(w3).requires_grad_(true), plain = w3.clone().requires_grad_(true);
  EXPECT_EQ(stored.dim(), 1);
  EXPECT_EQ(stored.numel(), w3.numel());
  EXPECT_EQ((plain_weights(stored.detach(), 64, 32) - w3).abs().max().item<double>(), 0.0);
  const auto ys = onednn_conv3x3(x3, stored, b3), yp = onednn_conv3x3(x3, plain, b3);
  EXPECT_LT((ys - yp).abs().max().item<double>(), 1e-5 * yp.abs().max().item<double>());
  ys.square().sum().backward();
  yp.square().sum().backward();
  ASSERT_EQ(stored.grad().dim(), 1);
  EXPECT_LT((plain_weights(stored.grad(), 64, 32) - plain.grad()).abs().max().item<double>(),
            1e-5 * plain.grad().abs().max().item<double>());
  // Channel counts off oneDNN's blocks keep the plain layout.
  EXPECT_EQ(onednn_weights(torch::randn({5, 3, 3, 3})).dim(), 4);
  EXPECT_THROW(onednn_conv3x3(torch::randn({1, 4, 5, 5}), torch::randn({2, 3, 3, 3}), torch::zeros({2})), InputError);
  EXPECT_THROW(onednn_conv3x3(torch::randn({1, 3, 5, 5}), torch::randn({2, 3, 3, 3}), {}), InputError);
  EXPECT_THROW(onednn_conv3x3(torch::randn({1, 3, 5, 5}, torch::kFloat64), torch::randn({2, 3, 3, 3}), torch::zeros({2})),
               InputError);
}

TEST(OneDnnConv, UpSamplingMatchesTorchsTransposedConvolutionAndItsGradients) {
  struct Shape { int64_t b, cin, cout, h, w; };
  torch::manual_seed(12);
  for (const Shape s : {Shape{1, 256, 128, 4, 4}, Shape{1, 32, 16, 32, 32}, Shape{2, 5, 3, 3, 6}}) {
    const auto x0 = torch::randn({s.b, s.cin, s.h, s.w}), w0 = torch::randn({s.cin, s.cout, 2, 2}) * 0.1,
               b0 = torch::randn({s.cout}), gy = torch::randn({s.b, s.cout, 2 * s.h, 2 * s.w});
    auto run = [&](bool onednn) {
      auto x = x0.clone().requires_grad_(true), w = w0.clone().requires_grad_(true), b = b0.clone().requires_grad_(true);
      auto y = onednn ? onednn_up2x2(x, w, b) : torch::conv_transpose2d(x, w, b, 2);
      y.backward(gy);
      return std::vector<torch::Tensor>{y.detach(), x.grad(), w.grad(), b.grad()};
    };
    expect_same_as_torch(run, std::to_string(s.cin) + "->" + std::to_string(s.cout));
  }
  EXPECT_THROW(onednn_up2x2(torch::randn({1, 4, 3, 3}), torch::randn({3, 2, 2, 2}), torch::zeros({2})), InputError);
}

TEST(InstanceNormLeakyRelu, MatchesLibTorchsModulesAndTheirGradient) {
  // Planes below and above the parallel grain, a large mean (cancellation),
  // both dtypes; the gradient through LibTorch's autograd of the two modules.
  torch::manual_seed(8);
  for (auto dtype : {torch::kFloat64, torch::kFloat32})
    for (const auto& shape : {std::vector<int64_t>{1, 16, 64, 64}, std::vector<int64_t>{2, 5, 3, 7}}) {
      const auto x0 = (torch::randn(shape, dtype) * 3 + 100).to(dtype), gy = torch::randn(shape, dtype);
      auto x = x0.clone().requires_grad_(true), xr = x0.clone().requires_grad_(true);
      const auto y = instance_norm_leaky_relu(x, 0.2);
      const auto yr = torch::leaky_relu(torch::instance_norm(xr, {}, {}, {}, {}, true, 0.1, 1e-5, false), 0.2);
      (y * gy).sum().backward();
      (yr * gy).sum().backward();
      const double tol = dtype == torch::kFloat64 ? 1e-10 : 2e-4;
      EXPECT_LT((y - yr).abs().max().item<double>(), tol) << shape[1];
      EXPECT_LT((x.grad() - xr.grad()).abs().max().item<double>(), tol * xr.grad().abs().max().item<double>()) << shape[1];
    }
  EXPECT_THROW(instance_norm_leaky_relu(torch::randn({1, 2, 3, 3}), 0.0), InputError);
}

TEST(MaxPool2, MatchesLibTorchsMaxPoolAndItsGradient) {
  torch::manual_seed(9);
  for (auto dtype : {torch::kFloat64, torch::kFloat32}) {
    // Random values, and ties (a constant block, a repeated maximum): the
    // first maximum in row-major order takes the gradient, as in LibTorch.
    auto x0 = torch::randn({2, 3, 8, 6}, dtype);
    x0[0][0].fill_(1.5);
    x0[1][2][2][3] = x0[1][2][3][2] = 9.0;
    const auto gy = torch::randn({2, 3, 4, 3}, dtype);
    auto x = x0.clone().requires_grad_(true), xr = x0.clone().requires_grad_(true);
    const auto y = max_pool2(x);
    const auto yr = torch::max_pool2d(xr, {2, 2});
    (y * gy).sum().backward();
    (yr * gy).sum().backward();
    EXPECT_EQ((y - yr).abs().max().item<double>(), 0.0);
    EXPECT_EQ((x.grad() - xr.grad()).abs().max().item<double>(), 0.0);
  }
  EXPECT_THROW(max_pool2(torch::randn({1, 1, 3, 4})), InputError);
}

namespace {

using BlockedOp = std::function<torch::Tensor(const torch::Tensor& x, const std::vector<torch::Tensor>& params)>;

// Runs `op` on x (plain) and on to_blocked(x), with the same gradient, and
// checks that the blocked result and every gradient (the input's, the
// parameters') are the plain ones to the bit: the U-Net's step must not
// depend on the layout it runs in.
void expect_blocked_same_bits(const BlockedOp& op, const torch::Tensor& x0, const std::vector<torch::Tensor>& params,
                              int64_t block, const std::string& where) {
  auto run = [&](bool blocked) {
    std::vector<torch::Tensor> ps;
    for (const auto& p : params) ps.push_back(p.detach().clone().requires_grad_(true));
    auto x = (blocked ? to_blocked(x0, block) : x0.clone()).requires_grad_(true);
    const torch::Tensor y = op(x, ps);
    const torch::Tensor y_plain = blocked ? to_plain(y) : y;
    torch::manual_seed(5);
    const auto gy = torch::randn(y_plain.sizes(), y_plain.options());
    y.backward(blocked ? to_blocked(gy, block) : gy);
    std::vector<torch::Tensor> out{y_plain.detach(), blocked ? to_plain(x.grad()) : x.grad()};
    for (const auto& p : ps) out.push_back(p.grad());
    return out;
  };
  const auto plain = run(false), blocked = run(true);
  for (size_t i = 0; i < plain.size(); ++i) EXPECT_TRUE(torch::equal(plain[i], blocked[i])) << where << ", output " << i;
}

}  // namespace

TEST(BlockedLayout, EveryKernelGivesThePlainBitsInTheBlockedLayout) {
  EXPECT_TRUE(activation_block() == 0 || activation_block() == 8 || activation_block() == 16) << activation_block();
  torch::manual_seed(13);
  const auto x = torch::randn({2, 32, 9, 6});
  EXPECT_TRUE(torch::equal(to_plain(to_blocked(x, 16)), x));
  EXPECT_EQ(to_blocked(x, 8)[1][2][4][3][5].item<float>(), x[1][21][4][3].item<float>());  // channel 2 * 8 + 5
  // Outside autograd the copy is iic's own loop, inside it LibTorch's permute: the same values.
  for (int64_t b : {8, 16}) {
    const auto tracked = to_blocked(x.clone().requires_grad_(true), b);
    EXPECT_TRUE(tracked.requires_grad());
    EXPECT_TRUE(torch::equal(to_blocked(x, b), tracked.detach())) << "block " << b;
  }
  const BlockedOp conv = [](const torch::Tensor& v, const std::vector<torch::Tensor>& p) { return onednn_conv3x3(v, p[0], p[1]); };
  const BlockedOp up = [](const torch::Tensor& v, const std::vector<torch::Tensor>& p) { return onednn_up2x2(v, p[0], p[1]); };
  const BlockedOp norm = [](const torch::Tensor& v, const std::vector<torch::Tensor>&) { return instance_norm_leaky_relu(v, 0.2); };
  const BlockedOp pool = [](const torch::Tensor& v, const std::vector<torch::Tensor>&) { return max_pool2(v); };
  for (int64_t block : {8, 16}) {
    const std::string b = "block " + std::to_string(block);
    const std::vector<torch::Tensor> cw{onednn_weights(torch::randn({16, 32, 3, 3}) * 0.1), torch::randn({16})};
    expect_blocked_same_bits(conv, torch::randn({1, 32, 12, 10}), cw, block, b + ", conv3x3");
    expect_blocked_same_bits(conv, torch::randn({2, 32, 4, 4}), cw, block, b + ", conv3x3 batch 2, 4 x 4");
    expect_blocked_same_bits(up, torch::randn({1, 32, 5, 6}), {torch::randn({32, 16, 2, 2}) * 0.1, torch::randn({16})}, block,
                             b + ", up2x2");
    // The norm's sums: positions a multiple of 4, with a tail, and a single one.
    for (const auto& shape : {std::vector<int64_t>{2, 32, 8, 8}, std::vector<int64_t>{1, 16, 9, 7}, std::vector<int64_t>{1, 16, 1, 1}})
      expect_blocked_same_bits(norm, torch::randn(shape) * 3 + 1, {}, block, b + ", norm " + std::to_string(shape[2]));
    auto tied = torch::randn({1, 16, 8, 6});
    tied[0][3].fill_(1.5);
    expect_blocked_same_bits(pool, tied, {}, block, b + ", max-pool");
  }
  EXPECT_THROW(to_blocked(torch::randn({1, 12, 4, 4}), 8), InputError);
  EXPECT_THROW(onednn_conv3x3(to_blocked(torch::randn({1, 16, 4, 4}), 16), torch::randn({12, 16, 3, 3}), torch::zeros({12})),
               InputError);
}

// The fused default data term against its definition composed from
// LibTorch operators in double precision (autograd's gradient, which
// Losses.GradientsMatchCentralDifferences checks against differences):
// loss, scaled prediction and gradient, with and without masked lags, and
// on an image smaller than the window.
TEST(FittedSsim, EqualsTheComposedLossAndItsGradient) {
  for (const int n : {41, 7}) {
    const auto a = to_t(iic::test::random_image(n, n, 21, 0.0, 1.0)).to(torch::kFloat32);
    const auto t = to_t(iic::test::random_image(n, n, 22, 0.0, 1.0)).to(torch::kFloat32);
    cv::Mat wm = cv::Mat::ones(n, n, CV_64F);
    cv::Mat held = iic::test::random_image(n, n, 23, 0.0, 1.0) < 0.1;
    wm.setTo(0.0, held);
    wm.at<double>(n / 2, n / 2) = 1;  // 7 px: the window's one centre must count
    wm.at<double>(n / 2, n / 2 + 1) = 0;
    for (const torch::Tensor& w : {to_t(wm).to(torch::kFloat32), torch::Tensor()}) {
      const std::string what = std::to_string(n) + (w.defined() ? " px, masked" : " px, all lags");
      auto af = a.clone().requires_grad_(true);
      const FittedSsimValue v = FittedSsimLoss(t, w)(af);
      v.loss.backward();
      auto ad = a.to(torch::kFloat64).requires_grad_(true);
      const auto w64 = w.defined() ? w.to(torch::kFloat64) : torch::ones_like(ad);
      const auto scaled = fit_scale(ad, t.to(torch::kFloat64), w64);
      const auto loss = 1 - ssim(scaled, t.to(torch::kFloat64), SsimOptions{}, w64);
      loss.backward();
      EXPECT_NEAR(v.loss.item<double>(), loss.item<double>(), 1e-5) << what;
      EXPECT_LT((v.scaled.to(torch::kFloat64) - scaled).abs().max().item<double>(), 1e-5 * scaled.abs().max().item<double>())
          << what;
      const double gmax = ad.grad().abs().max().item<double>();
      ASSERT_GT(gmax, 0) << what;
      EXPECT_LT((af.grad().to(torch::kFloat64) - ad.grad()).abs().max().item<double>(), 1e-4 * gmax) << what;
      EXPECT_FALSE(v.scaled.requires_grad());
    }
  }
}

TEST(FittedSsim, StableOnStiffInputsAndRefusesOtherSizes) {
  const int n = 31;
  const auto t = to_t(iic::test::random_image(n, n, 5, 0.0, 1.0)).to(torch::kFloat32);
  auto spike = torch::rand({1, 1, n, n}) * 1e-6;
  spike[0][0][n / 2][n / 2] = 1.0;
  const std::vector<std::pair<std::string, torch::Tensor>> cases = {
      {"zeros", torch::zeros({1, 1, n, n})}, {"negative", torch::rand({1, 1, n, n}) - 2.0}, {"zero-lag spike 1e6", spike}};
  const FittedSsimLoss loss(t, torch::Tensor());
  for (const auto& [name, x] : cases) {
    auto p = x.clone().requires_grad_(true);
    const FittedSsimValue v = loss(p);
    v.loss.backward();
    EXPECT_TRUE(std::isfinite(v.loss.item<double>())) << name;
    EXPECT_TRUE(torch::isfinite(p.grad()).all().item<bool>()) << name;
  }
  EXPECT_THROW(loss(torch::zeros({1, 1, n - 2, n - 2})), InputError);
  EXPECT_THROW(FittedSsimLoss(t, torch::ones({1, 1, n, n - 1})), InputError);
}

TEST(SeparableBlur, EqualsTheDepthwiseConvolutionWithTheOuterWindow) {
  // An asymmetric kernel, so a flipped pass or a transposed adjoint shows.
  const std::vector<double> g = {0.1, 0.5, 0.3, -0.2, 0.05};
  const auto gt = torch::tensor(g, torch::kFloat64);
  torch::manual_seed(4);
  for (auto dtype : {torch::kFloat64, torch::kFloat32}) {
    const auto x0 = torch::randn({2, 3, 12, 9}, dtype), gy = torch::randn({2, 3, 8, 5}, dtype);
    const auto window = torch::outer(gt, gt).to(dtype).expand({3, 1, 5, 5}).contiguous();
    auto x = x0.clone().requires_grad_(true), xr = x0.clone().requires_grad_(true);
    const auto y = separable_blur(x, g);
    const auto yr = torch::nn::functional::conv2d(xr, window, torch::nn::functional::Conv2dFuncOptions().groups(3));
    ASSERT_EQ(y.sizes(), yr.sizes());
    (y * gy).sum().backward();
    (yr * gy).sum().backward();
    const double tol = dtype == torch::kFloat64 ? 1e-12 : 1e-5;
    EXPECT_LT((y - yr).abs().max().item<double>(), tol * yr.abs().max().item<double>());
    EXPECT_LT((x.grad() - xr.grad()).abs().max().item<double>(), tol * xr.grad().abs().max().item<double>());
  }
  EXPECT_THROW(separable_blur(torch::randn({1, 1, 4, 9}), g), InputError);
}

// The blur runs a clone for the CPU's widest vectors (AVX2, AVX-512); each
// must give the bits of the plain loop, so a DIP run does not depend on the
// CPU's vector width. The reference below adds the taps in the kernel's
// order, one value at a time (this file has no vector clones).
TEST(SeparableBlur, TheCpusVectorCloneGivesThePlainLoopsBits) {
  const std::vector<double> gd = {0.1, 0.5, 0.3, -0.2, 0.05};
  const std::vector<float> g(gd.begin(), gd.end());
  const int64_t H = 37, W = 45, k = 5, Ho = H - k + 1, Wo = W - k + 1;  // odd sizes: every vector tail
  torch::manual_seed(5);
  const auto x = torch::randn({1, 2, H, W});
  const auto y = separable_blur(x, gd).contiguous();
  for (int64_t p = 0; p < 2; ++p) {
    const float* xp = x.data_ptr<float>() + p * H * W;
    const float* yp = y.data_ptr<float>() + p * Ho * Wo;
    std::vector<float> rows(size_t(Ho * W));
    for (int64_t i = 0; i < Ho; ++i)
      for (int64_t j = 0; j < W; ++j) {
        float r = g[0] * xp[i * W + j];
        for (int64_t t = 1; t < k; ++t) r += g[t] * xp[(i + t) * W + j];
        rows[size_t(i * W + j)] = r;
      }
    int64_t differ = 0;
    for (int64_t i = 0; i < Ho; ++i)
      for (int64_t j = 0; j < Wo; ++j) {
        float o = g[0] * rows[size_t(i * W + j)];
        for (int64_t t = 1; t < k; ++t) o += g[t] * rows[size_t(i * W + j + t)];
        differ += o != yp[i * Wo + j];
      }
    EXPECT_EQ(differ, 0) << "plane " << p;
  }
}

TEST(Dip, InputNoiseIsTheSameForAnyThreadCountAndHasTheRightMoments) {
  const auto z = torch::rand({1, 32, 40, 40});
  const int before = torch::get_num_threads();
  torch::set_num_threads(1);
  const auto one = noisy_input(z, 0.03, 7, 5);
  torch::set_num_threads(2);
  const auto two = noisy_input(z, 0.03, 7, 5);
  torch::set_num_threads(before);
  EXPECT_EQ((one - two).abs().max().item<double>(), 0.0);
  const auto d = one - z;
  EXPECT_NEAR(d.mean().item<double>(), 0.0, 5e-4);  // 51200 draws: standard error 1.3e-4
  EXPECT_NEAR(d.std().item<double>(), 0.03, 5e-4);
  // Another draw, or another seed, is other noise; the chunks are not copies of each other.
  EXPECT_GT((noisy_input(z, 0.03, 7, 6) - one).abs().max().item<double>(), 0.01);
  EXPECT_GT((noisy_input(z, 0.03, 8, 5) - one).abs().max().item<double>(), 0.01);
  const auto flat = d.view(-1);
  EXPECT_GT((flat.narrow(0, 0, 6400) - flat.narrow(0, 6400, 6400)).abs().max().item<double>(), 0.01);
}

TEST(UNet, ShapesParameterCountAndNonNegativeOutput) {
  UNet net(UNetOptions{});
  // Independent count: 3x3 conv = 9 cin cout + cout; 2x2 transposed = 4 cin cout + cout.
  auto conv = [](int64_t i, int64_t o, int64_t k) { return k * k * i * o + o; };
  const int64_t ch[5] = {16, 32, 64, 128, 256};
  int64_t expect = 0, cin = 32;
  for (int64_t c : ch) expect += conv(cin, c, 3) + conv(c, c, 3), cin = c;
  for (int l = 3; l >= 0; --l) expect += conv(ch[l + 1], ch[l], 2) + conv(2 * ch[l], ch[l], 3) + conv(ch[l], ch[l], 3);
  expect += conv(16, 1, 1);
  EXPECT_EQ(net->parameter_count(), expect);
  torch::manual_seed(0);
  for (int n : {64, 50, 15, 1}) {
    const auto y = net->forward(torch::rand({1, 32, n, n}));
    ASSERT_EQ(y.size(2), n);
    ASSERT_EQ(y.size(3), n);
    EXPECT_GE(y.min().item<double>(), 0.0);
  }
  for (const char* o : {"softplus", "relu", "square"}) {
    UNet other(UNetOptions().output(o));
    EXPECT_GE(other->forward(torch::rand({1, 32, 16, 16})).min().item<double>(), 0.0) << o;
  }
  EXPECT_THROW(UNet(UNetOptions().output("tanh")), InputError);
  EXPECT_THROW(UNet(UNetOptions().kernels("cudnn")), InputError);
  // Both convolution paths compute the same network (same initialisation).
  torch::manual_seed(2);
  UNet a(UNetOptions{});
  torch::manual_seed(2);
  UNet b(UNetOptions().kernels("torch"));
  for (int64_t batch : {1, 2}) {
    const auto z = torch::rand({batch, 32, 24, 24});
    EXPECT_LT((a->forward(z) - b->forward(z)).abs().max().item<double>(), 1e-4) << batch;
  }
}

TEST(UNet, EachLevelComputesOnItsOwnGrid) {
  // No padding to a multiple of 16: a 33 x 33 latent runs on 33, 17, 9, 5
  // and 3 (ceil-mode pooling), each up-sampling cropped to its skip; the
  // -inf that pads an odd side for the pooling reaches neither the output
  // nor a gradient, and both convolution paths agree there too.
  UNet net(UNetOptions{});
  const std::string d = net->describe(33);
  for (const char* level : {" 16 x   33 x   33", " 32 x   17 x   17", " 64 x    9 x    9", "128 x    5 x    5",
                            "256 x    3 x    3"})
    EXPECT_NE(d.find(level), std::string::npos) << level << "\n" << d;
  EXPECT_EQ(d.find("padded"), std::string::npos) << d;
  torch::manual_seed(3);
  UNet a(UNetOptions{});
  torch::manual_seed(3);
  UNet b(UNetOptions().kernels("torch"));
  for (int n : {33, 21}) {
    const auto z = torch::rand({1, 32, n, n + 2}).requires_grad_(true);
    const auto y = a->forward(z);
    ASSERT_EQ(y.size(2), n);
    ASSERT_EQ(y.size(3), n + 2);
    EXPECT_LT((y - b->forward(z)).abs().max().item<double>(), 1e-4) << n;
    y.sum().backward();
    EXPECT_TRUE(torch::isfinite(y).all().item<bool>()) << n;
    EXPECT_TRUE(torch::isfinite(z.grad()).all().item<bool>()) << n;
    for (const auto& p : a->parameters()) ASSERT_TRUE(torch::isfinite(p.grad()).all().item<bool>()) << n;
    EXPECT_GT(z.grad().abs().sum().item<double>(), 0.0) << n;
    a->zero_grad();
  }
}

TEST(FusedAdam, MatchesLibTorchsAdam) {
  // Same parameters and gradient sequence through both optimisers: the
  // trajectories agree to float rounding, over tensors below and above the
  // parallel grain (so both the serial and the split loop are checked).
  torch::manual_seed(5);
  std::vector<torch::Tensor> a, b;
  for (int64_t n : {7, 3000, 70001}) {
    a.push_back(torch::randn({n}));
    b.push_back(a.back().clone());
  }
  torch::optim::Adam ref(a, torch::optim::AdamOptions(3e-2));
  FusedAdam fused(b, 3e-2);
  for (int t = 0; t < 30; ++t) {
    if (t == 20) {  // a change of rate mid-run, as the cosine schedule does
      for (auto& g : ref.param_groups()) static_cast<torch::optim::AdamOptions&>(g.options()).lr(1e-3);
      fused.set_lr(1e-3);
    }
    ref.zero_grad();
    fused.zero_grad();
    for (size_t k = 0; k < a.size(); ++k) {
      const torch::Tensor g = torch::randn_like(a[k]) * double(1 + k);
      a[k].mutable_grad() = g.clone();
      b[k].mutable_grad() = g.clone();
    }
    ref.step();
    fused.step();
  }
  for (size_t k = 0; k < a.size(); ++k) {
    const double moved = (a[k] - b[k]).abs().max().item<double>();
    EXPECT_LT(moved, 1e-5) << "parameter " << k;
    EXPECT_GT((a[k] - torch::zeros_like(a[k])).abs().max().item<double>(), 0.1);
  }
  EXPECT_EQ(fused.steps(), 30);
  // A parameter without a gradient is left alone.
  torch::Tensor c = torch::ones({4});
  FusedAdam idle({c}, 1.0);
  idle.step();
  EXPECT_EQ(c.sum().item<double>(), 4.0);
  EXPECT_THROW(FusedAdam({torch::ones({4}, torch::kFloat64)}, 1.0), InputError);
}

TEST(Dip, SameSeedSameResultAndLossDecreases) {
  const cv::Mat t = render_glyph("latin-F", 16);
  const cv::Mat ac = autocorrelation(t);
  DipOptions o;
  o.iterations = 25, o.seed = 3, o.lr = 1e-2, o.threads = 2;
  o.holdout = 0;  // the result is then the lowest-loss iterate, which must beat the first
  o.ensemble = 1;  // one run's records (the ensemble's are the members' in sequence)
  // Two threads as well: oneDNN's weight-gradient reductions must not depend on timing.
  const DipSummary two = solve_dip(ac, o, cv::Mat(), t), two_again = solve_dip(ac, o, cv::Mat(), t);
  EXPECT_EQ(cv::norm(two.best - two_again.best), 0.0);
  o.threads = 1;
  const DipSummary a = solve_dip(ac, o, cv::Mat(), t), b = solve_dip(ac, o, cv::Mat(), t);
  EXPECT_EQ(cv::norm(a.best - b.best), 0.0);
  ASSERT_EQ(a.records.size(), 25u);
  EXPECT_LT(a.best_loss, a.records.front().loss);
  EXPECT_TRUE(std::isfinite(a.records.back().image_error));
}

TEST(Dip, PolishRecoversACleanGlyphAndIsKeptOnlyWhenItExplainsTheData) {
  const cv::Mat t = render_glyph("latin-F", 32);
  const cv::Mat ac = autocorrelation(t);
  DipOptions o;
  o.iterations = 200, o.threads = 1;
  o.holdout = 0;  // the polish from the lowest-loss iterate, as measured below
  o.ensemble = 1;  // from one run's (the ensemble polishes its average the same way)
  // DIP and the HIO after it are chaotic, and which seeds land in the
  // right basin changes with the last bits of the arithmetic (another
  // machine, another default): twelve seeds, judged by how many recover the
  // glyph. Seeds 0-11 measured with the defaults: kept on all 12; error
  // after the polish below 0.001 on all 12 (on 9 before the last attempt,
  // HIO's own starts, was added: the other three 0.17-0.20, the letter
  // without its exact shape); DIP alone 0.20-0.33.
  // Under the sanitizers (a debug build, 20x slower) twelve seeds would
  // outlast the test's timeout: two seeds check the memory and the
  // keeping rule there, the count is judged in the optimised build.
#if defined(__SANITIZE_ADDRESS__)
  const uint64_t seeds = 2;
#else
  const uint64_t seeds = 12;
#endif
  std::vector<double> errors;
  int kept = 0;
  for (uint64_t seed = 0; seed < seeds; ++seed) {
    o.seed = seed;
    const DipSummary s = solve_dip(ac, o, cv::Mat(), t);
    ASSERT_TRUE(s.polish_ran);
    kept += s.polished;
    if (s.polished) {
      EXPECT_LT(s.polish_fourier_after, o.polish_tolerance);
    }
    EXPECT_GT(s.polish_fourier_before, s.polish_fourier_after);
    errors.push_back(register_to_truth(s.best, t).error);
    const double dip_alone = s.records.back().image_error;  // the trace is DIP's own
    std::printf("seed %d: DIP alone %.3f, result %.4f\n", static_cast<int>(seed), dip_alone, errors.back());
    EXPECT_GT(dip_alone, 0.05);
  }
  if (seeds == 12) {
    EXPECT_GE(kept, 8);
    EXPECT_GE(std::count_if(errors.begin(), errors.end(), [](double e) { return e < 0.01; }), 9)
        << "seeds whose polished result is the glyph (of 12)";
  }
  o.seed = 0;
  // Tolerance 0: polished but not kept, so the result is DIP's best
  // (short runs: only the keeping rule is checked from here on).
  o.iterations = 30;
  DipOptions strict = o, none = o;
  strict.polish_tolerance = 0, none.polish_iterations = 0;
  const DipSummary a = solve_dip(ac, strict), b = solve_dip(ac, none);
  EXPECT_TRUE(a.polish_ran);
  EXPECT_FALSE(a.polished);
  EXPECT_FALSE(b.polish_ran);
  EXPECT_EQ(cv::norm(a.best - b.best), 0.0);
  // Noisy data cannot be explained to 1% without fitting their noise: the
  // polish is skipped and DIP's result kept.
  cv::Mat noisy = ac.clone(), noise(ac.size(), CV_64F);
  double peak;
  cv::minMaxLoc(ac, nullptr, &peak);
  cv::randn(noise, 0.0, 0.05 * peak);
  noisy += noise;
  noisy = (noisy + rotate180(noisy)) / 2;
  const DipSummary n = solve_dip(noisy, o);
  EXPECT_FALSE(n.polish_ran);
  EXPECT_GT(n.polish_noise_error, o.polish_tolerance);
  EXPECT_NE(n.brief_report().find("no HIO polish"), std::string::npos) << n.brief_report();
  o.polish_tolerance = -1;
  EXPECT_THROW(solve_dip(ac, o), InputError);
}

TEST(Dip, PolishOnTheLocatorSetFindsGlintsTheNetworkMissed) {
  // A letter with two glints in opposite corners: the network finds the
  // letter, not the faint far glints, and its letter sits where the grid
  // leaves no room for them; the polish on the locator set, on a grown
  // grid, finds them. Seeds 0-2 of a 300-iteration run, by the median.
  const cv::Mat t = render_glyph("F-glints", 32);
  const cv::Mat ac = autocorrelation(t);
  DipOptions o;
  o.iterations = 300, o.threads = 1, o.ensemble = 1;
  std::vector<double> errors, dip_alone;
  int on_locator = 0;
  // Under the sanitizers (a debug build, about 35x slower here: 489 s of the
  // 600 s timeout for three seeds on a busy machine) one seed checks the
  // memory and the polish's tolerance; the counts are judged in the
  // optimised build.
#if defined(__SANITIZE_ADDRESS__)
  const uint64_t seeds = 1;
#else
  const uint64_t seeds = 3;
#endif
  for (uint64_t seed = 0; seed < seeds; ++seed) {
    o.seed = seed;
    const DipSummary s = solve_dip(ac, o, cv::Mat(), t);
    errors.push_back(register_to_truth(s.best, t).error);
    dip_alone.push_back(s.records.back().image_error);  // the trace is the network's own
    on_locator += s.polished && s.polish_start.find("locator") != std::string::npos;
    if (s.polished) {
      EXPECT_LT(s.polish_fourier_after, o.polish_tolerance);
    }
  }
  if (seeds < 3) return;
  EXPECT_GE(on_locator, 2);
  EXPECT_LT(test::median(errors), 0.01);
  EXPECT_GT(test::median(dip_alone), 0.1) << "the network alone found the glints: the test no longer tests the polish";
}

TEST(Dip, OnExactDataHiosOwnStartsAreTheLastPolishAttempt) {
  // After one step the network's output is a blob over the whole latent: no
  // polish from it comes near the object. HIO's own starts in the object's
  // box (as the pipeline gives it the conditioned support's) find it, and
  // the result is centred in the latent as the network's results are.
  cv::Mat t = cv::Mat::zeros(24, 24, CV_64F);
  iic::test::random_image(9, 7, 3, 0.2, 1.0).copyTo(t(cv::Rect(8, 7, 7, 9)));
  const cv::Mat ac = autocorrelation(t);
  DipOptions o;
  o.iterations = 1, o.threads = 1, o.ensemble = 1;
  o.refine_iterations = 0;  // refined pixel by pixel, the blob becomes a start the polish finishes
  o.hio.support_rows = 9, o.hio.support_cols = 7, o.hio.threads = 1;
  const DipSummary s = solve_dip(ac, o, cv::Mat(), t);
  ASSERT_TRUE(s.polished) << s.brief_report();
  EXPECT_EQ(s.polish_start, "HIO's own starts");
  EXPECT_LT(s.polish_fourier_after, 0.01 * o.polish_tolerance);
  EXPECT_LT(register_to_truth(s.best, t).error, 1e-3);
  const cv::Moments m = cv::moments(s.best);
  EXPECT_NEAR(m.m10 / m.m00, 11.5, 1.5);
  EXPECT_NEAR(m.m01 / m.m00, 11.5, 1.5);
  // In a box too small for the object HIO cannot explain the data, and
  // what does not is not kept.
  o.hio.support_rows = 3, o.hio.support_cols = 3;
  const DipSummary small = solve_dip(ac, o, cv::Mat(), t);
  EXPECT_EQ(small.polish_attempts, s.polish_attempts);
  EXPECT_NE(small.polish_start, "HIO's own starts");
  EXPECT_GT(register_to_truth(small.best, t).error, 0.1);
}

TEST(Dip, HeldOutLagsAreCentrosymmetricPairsOfMeasuredLagsNeverTheZeroLag) {
  cv::Mat w = cv::Mat::ones(31, 31, CV_64F);
  w(cv::Rect(0, 0, 31, 4)).setTo(0.0);  // masked rows (and, by symmetry, not their twins' partners)
  const cv::Mat held = holdout_lags(w, 0.2, 1);
  EXPECT_EQ(cv::norm(held - rotate180(held), cv::NORM_INF), 0.0);
  EXPECT_EQ(held.at<double>(15, 15), 0.0);
  EXPECT_EQ(cv::norm(held(cv::Rect(0, 0, 31, 4))), 0.0);
  EXPECT_EQ(cv::norm(held(cv::Rect(0, 27, 31, 4))), 0.0);  // twins of masked lags
  const double eligible = 31.0 * 23 - 1, fraction = cv::countNonZero(held) / eligible;
  EXPECT_NEAR(fraction, 0.2, 0.04);
  EXPECT_EQ(cv::countNonZero(holdout_lags(w, 0.0, 1)), 0);
  EXPECT_GT(cv::norm(held - holdout_lags(w, 0.2, 2)), 0.0);
  EXPECT_EQ(cv::norm(held - holdout_lags(w, 0.2, 1)), 0.0);
}

TEST(Dip, HoldoutKeepsTheIterateWithTheLowestHeldOutErrorAndPatienceStopsTheRun) {
  const cv::Mat t = render_glyph("latin-F", 16);
  const cv::Mat ac = autocorrelation(t);
  const cv::Mat noisy = test::with_noise_of_peak(ac, 0.03, 4);
  DipOptions o;
  o.iterations = 1500, o.threads = 1, o.holdout = 0.1, o.patience = 40, o.polish_iterations = 0;
  o.ensemble = 1, o.band_limit = -1;  // one run's iterate as it was chosen
  const DipSummary s = solve_dip(noisy, o, cv::Mat(), t);
  EXPECT_GT(s.holdout_lags, 0);
  EXPECT_LT(s.records.size(), 1500u) << s.termination;
  EXPECT_NE(s.termination.find("converged"), std::string::npos) << s.termination;
  double lowest = 1e300;
  for (const auto& r : s.records) lowest = std::min(lowest, r.holdout_error);
  EXPECT_EQ(s.best_holdout_error, lowest);
  ASSERT_GE(s.best_iter, 0);
  EXPECT_EQ(s.records[size_t(s.best_iter)].holdout_error, lowest);
  // The run stopped `patience` iterations after the last improvement.
  EXPECT_LE(long(s.records.size()), s.best_iter + 1 + o.patience + 1);
  o.holdout = 0.6;
  EXPECT_THROW(solve_dip(noisy, o), InputError);
}

TEST(Dip, TheSpectrumFloorFitsTheFlooredMeasurement) {
  // dip.spectrum_floor = k is the DIP run on floor_power_spectrum(A, k): the
  // same target, so the same run bit for bit; and on noisy data the floor
  // changes the target (noise-only frequencies zeroed), hence the run.
  const cv::Mat t = render_glyph("latin-F", 16);
  const cv::Mat noisy = test::with_noise_of_peak(autocorrelation(t), 0.03, 5);
  DipOptions floored;
  floored.iterations = 20, floored.threads = 1, floored.polish_iterations = 0, floored.spectrum_floor = 2;
  floored.ensemble = 1, floored.band_limit = -1;  // the band limit would see the floored input as measured
  floored.tv = 0;  // the prior's weight follows the measured input's noise, which the floored input lacks
  DipOptions plain = floored;
  plain.spectrum_floor = 0;
  const FlooredSpectrum f = floor_power_spectrum(noisy, 2);
  ASSERT_GT(f.zeroed_fraction, 0.1);
  const DipSummary a = solve_dip(noisy, floored), b = solve_dip(f.autocorr, plain), c = solve_dip(noisy, plain);
  EXPECT_EQ(cv::norm(a.best - b.best, cv::NORM_INF), 0.0);
  EXPECT_GT(cv::norm(a.best - c.best, cv::NORM_INF), 0.0);
  floored.spectrum_floor = -1;
  EXPECT_THROW(solve_dip(noisy, floored), InputError);
}

TEST(Dip, AnEnsembleIsTheRegisteredMeanOfItsMembers) {
  // dip.ensemble = 2 without held-out lags is the runs of seeds s and s + 1,
  // each registered onto the first, averaged, then registered again onto
  // that mean and averaged (an independent re-computation from two single
  // runs); its spread is the members' median error against the mean.
  const cv::Mat noisy = test::with_noise_of_peak(autocorrelation(render_glyph("latin-F", 16)), 0.03, 5);
  DipOptions one;
  one.iterations = 25, one.threads = 1, one.polish_iterations = 0, one.holdout = 0, one.patience = 0, one.seed = 3;
  one.band_limit = -1, one.ensemble = 1;  // single runs, their images as they are
  DipOptions two = one;
  two.ensemble = 2;
  const DipSummary e = solve_dip(noisy, two);
  const DipSummary a = solve_dip(noisy, one);
  one.seed = 4;
  const DipSummary b = solve_dip(noisy, one);
  ASSERT_GT(cv::norm(a.best - b.best, cv::NORM_INF), 0.0);  // two different members
  auto mean_onto = [&](const cv::Mat& ref) {
    return (register_to_truth(a.best, ref).aligned + register_to_truth(b.best, ref).aligned) / 2.0;
  };
  const cv::Mat expected = mean_onto(mean_onto(a.best));
  EXPECT_EQ(e.ensemble_members, 2);
  EXPECT_LT(cv::norm(e.best - expected, cv::NORM_INF), 1e-12 * cv::norm(expected, cv::NORM_INF));
  const double ea = register_to_truth(a.best, expected).error, eb = register_to_truth(b.best, expected).error;
  EXPECT_NEAR(e.ensemble_spread, std::max(ea, eb), 1e-9);  // the upper median of two
  EXPECT_GT(e.ensemble_spread, 0.0);
  EXPECT_EQ(e.records.size(), a.records.size() + b.records.size());
  EXPECT_NE(e.brief_report().find("ensemble of 2 runs"), std::string::npos) << e.brief_report();
  two.ensemble = 0;
  EXPECT_THROW(solve_dip(noisy, two), InputError);
}

TEST(Dip, AnEnsembleReportsEachMembersHeldOutErrorAndAveragesTheMembersThatFitAlike) {
  // With held-out lags each member's figure is its kept iterate's error on
  // them (the least in its records: no stopping rule here), and the members
  // averaged are those recon/ensemble_members.h keeps; the figures quoted
  // are the first averaged member's.
  const cv::Mat noisy = test::with_noise_of_peak(autocorrelation(render_glyph("latin-F", 16)), 0.03, 5);
  DipOptions o;
  o.iterations = 25, o.threads = 1, o.polish_iterations = 0, o.patience = 0, o.seed = 3, o.band_limit = -1;
  const DipSummary e = solve_dip(noisy, o);
  ASSERT_EQ(e.ensemble_holdout_errors.size(), 2u);
  for (int m = 0; m < 2; ++m) {
    double least = 1e300;
    for (const auto& r : e.records)
      if (r.start == m) least = std::min(least, r.holdout_error);
    EXPECT_EQ(e.ensemble_holdout_errors[size_t(m)], least) << "member " << m + 1;
  }
  const std::vector<size_t> kept = members_to_average(e.ensemble_holdout_errors);
  std::vector<int> left_out;
  for (size_t k = 0; k < 2; ++k)
    if (std::find(kept.begin(), kept.end(), k) == kept.end()) left_out.push_back(int(k) + 1);
  EXPECT_EQ(e.ensemble_left_out, left_out);
  EXPECT_EQ(e.figures_member, int(kept.front()) + 1);
  EXPECT_EQ(e.best_holdout_error, e.ensemble_holdout_errors[kept.front()]);
  o.holdout = 0;  // nothing to rank them by: both averaged
  const DipSummary all = solve_dip(noisy, o);
  EXPECT_TRUE(all.ensemble_left_out.empty());
  EXPECT_EQ(all.figures_member, 1);
}

TEST(Dip, EnsembleMembersSideBySideGiveTheOneThreadResult) {
  // With two threads the two members run at once, one thread each: the
  // same computations as taking turns on one thread, so the same
  // result bit for bit, whatever the timing; records tagged by member.
  const cv::Mat noisy = test::with_noise_of_peak(autocorrelation(render_glyph("latin-F", 16)), 0.03, 5);
  DipOptions o;
  o.iterations = 25, o.polish_iterations = 0, o.patience = 0, o.ensemble = 2, o.seed = 3;
  o.threads = 1;
  const DipSummary in_turn = solve_dip(noisy, o);
  o.threads = 2;
  const DipSummary side = solve_dip(noisy, o), side_again = solve_dip(noisy, o);
  EXPECT_EQ(in_turn.ensemble_side_by_side, 1);
  EXPECT_EQ(side.ensemble_side_by_side, 2);
  EXPECT_EQ(cv::norm(side.best - in_turn.best, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(side.best - side_again.best, cv::NORM_INF), 0.0);
  EXPECT_EQ(side.ensemble_spread, in_turn.ensemble_spread);
  ASSERT_EQ(side.records.size(), 50u);
  EXPECT_EQ(side.records.front().start, 0);
  EXPECT_EQ(side.records.back().start, 1);
  // (Not checked by the clock: on a loaded machine the second member's
  // thread can start after the first member has finished its 25 steps.)
  EXPECT_EQ(torch_threads(), 2);  // the caller's count, restored
  EXPECT_NE(side.brief_report().find("side by side"), std::string::npos) << side.brief_report();
}

TEST(Dip, AnEnsembleStopsWhenItsFirstMemberStopsItself) {
  // Each member alone stops by its own rule at t_a and t_b; together they
  // stop at T = min(t_a, t_b): the other ends at e, the first iteration from
  // T on that has gone a quarter of the patience without improving (found
  // here from its own run's trace), each keeping its best iterate up to its
  // end (the one a single run holds after that iteration: its checkpoint
  // there), so the ensemble is the registered mean of those; the same bits
  // whether the members take turns on one thread or run side by side.
  const cv::Mat noisy = test::with_noise_of_peak(autocorrelation(render_glyph("latin-F", 16)), 0.03, 5);
  DipOptions one;
  one.iterations = 300, one.threads = 1, one.polish_iterations = 0, one.holdout = 0;
  one.patience = 16, one.tolerance = 0.01;  // the loss watched; stops early
  one.band_limit = -1, one.ensemble = 1;
  const long stall = one.patience / 4;
  const auto best_after = [&](uint64_t seed, long at) {
    DipOptions o = one;
    o.seed = seed, o.checkpoint_every = 1;
    cv::Mat kept;
    o.checkpoint = [&](const cv::Mat& best, long it) {
      if (it == at) kept = best.clone();
    };
    const DipSummary s = solve_dip(noisy, o);
    return std::make_pair(kept, s);
  };
  // The first iteration from T on at least `stall` after the last
  // improvement of the watched loss by the tolerance.
  const auto end_from = [&](const DipSummary& s, long T) {
    double last = 1e300;
    long last_it = 0;
    for (const auto& r : s.records) {
      if (r.loss < last * (1 - one.tolerance)) last = r.loss, last_it = r.iter;
      if (r.iter >= T && r.iter - last_it >= stall) return r.iter;
    }
    return long(s.records.size()) - 1;
  };
  // Members seed and seed + 1 (an ensemble's), for the first seed whose
  // pair tells the rule from its neighbours: both stop themselves, at
  // different iterations, and the later member, still improving at T,
  // finds a better iterate before its end and another after it. Several
  // candidates, so that another CPU's rounding does not leave the test
  // without a case (on AVX-512 the first serves with this build: 14, and
  // 6 with the build before the default loss became one autograd node).
  uint64_t seed = 0;
  long t_a = 0, t_b = 0, T = 0, e_a = 0, e_b = 0;
  cv::Mat a, b;
  std::vector<uint64_t> candidates = {14, 6, 3, 7, 9, 12};  // those that served on the CPUs measured first
  for (uint64_t s = 1; s <= 30; ++s)
    if (std::find(candidates.begin(), candidates.end(), s) == candidates.end()) candidates.push_back(s);
  for (uint64_t s : candidates) {
    const DipSummary alone_a = best_after(s, -1).second, alone_b = best_after(s + 1, -1).second;
    t_a = long(alone_a.records.size()) - 1, t_b = long(alone_b.records.size()) - 1;
    if (t_a == t_b || std::max(t_a, t_b) >= one.iterations - 1) continue;
    T = std::min(t_a, t_b), e_a = end_from(alone_a, T), e_b = end_from(alone_b, T);
    const long e_later = std::max(e_a, e_b);
    if (e_later <= T || e_later >= std::max(t_a, t_b)) continue;
    a = best_after(s, e_a).first, b = best_after(s + 1, e_b).first;
    const cv::Mat later = t_a > t_b ? a : b;
    if (cv::norm(best_after(t_a > t_b ? s : s + 1, T).first - later, cv::NORM_INF) == 0.0 ||
        cv::norm((t_a > t_b ? alone_a : alone_b).best - later, cv::NORM_INF) == 0.0)
      continue;
    seed = s;
    break;
  }
  ASSERT_NE(seed, 0u) << "no candidate seed pair tells the rule from stopping at T or at the own stops";
  EXPECT_EQ(std::min(e_a, e_b), T);  // the first member ends where it stopped itself
  auto mean_onto = [&](const cv::Mat& ref) {
    return (register_to_truth(a, ref).aligned + register_to_truth(b, ref).aligned) / 2.0;
  };
  const cv::Mat expected = mean_onto(mean_onto(a));
  DipOptions two = one;
  two.ensemble = 2, two.seed = seed;
  const DipSummary in_turn = solve_dip(noisy, two);
  EXPECT_LT(cv::norm(in_turn.best - expected, cv::NORM_INF), 1e-12 * cv::norm(expected, cv::NORM_INF));
  const int limiting = t_a < t_b ? 1 : 2;
  EXPECT_EQ(in_turn.ensemble_stop_iteration, T);
  EXPECT_EQ(in_turn.ensemble_stop_member, limiting);
  EXPECT_EQ(in_turn.ensemble_member_ends, (std::vector<long>{e_a, e_b}));
  EXPECT_NE(in_turn.termination.find("member " + std::to_string(limiting) + ", at its iteration " + std::to_string(T)),
            std::string::npos)
      << in_turn.termination;
  // On one thread the members take turns, an iteration each: each ends at its end.
  EXPECT_EQ(in_turn.records.size(), size_t(e_a + 1 + e_b + 1));
  two.threads = 2;
  const DipSummary side = solve_dip(noisy, two);
  EXPECT_EQ(side.ensemble_side_by_side, 2);
  EXPECT_EQ(cv::norm(side.best - in_turn.best, cv::NORM_INF), 0.0);
  EXPECT_EQ(side.ensemble_member_ends, in_turn.ensemble_member_ends);
}

TEST(Dip, TheBandLimitFiltersTheResultByTheMeasuredSpectrum) {
  // dip.band_limit = k: the result is band_limit_to_spectrum of the
  // unlimited run's result against the measurement (not the floored target).
  const cv::Mat noisy = test::with_noise_of_peak(autocorrelation(render_glyph("latin-F", 16)), 0.03, 5);
  DipOptions plain;
  plain.iterations = 20, plain.threads = 1, plain.polish_iterations = 0, plain.band_limit = -1;
  DipOptions limited = plain;
  const DipSummary a = solve_dip(noisy, plain);
  for (double k : {0.0, 2.0}) {  // 0: only the bins of negative measured power
    limited.band_limit = k;
    const DipSummary b = solve_dip(noisy, limited);
    const BandLimited expected = band_limit_to_spectrum(a.best, noisy, k);
    ASSERT_GT(expected.removed_fraction, 0.0) << k;
    EXPECT_TRUE(b.band_limited);
    EXPECT_DOUBLE_EQ(b.band_removed_fraction, expected.removed_fraction);
    EXPECT_EQ(cv::norm(b.best - expected.image, cv::NORM_INF), 0.0) << k;
  }
  EXPECT_FALSE(solve_dip(autocorrelation(render_glyph("latin-F", 16)), limited).band_limited);  // exact data
  limited.band_limit = 101;
  EXPECT_THROW(solve_dip(noisy, limited), InputError);
}

namespace {

// The pixel refinement's bookkeeping on one input: its figures against the
// held-out error recomputed with the FFTW autocorrelation (data_error over
// holdout_lags), the result the refined image only where it was kept.
// Returns whether it was kept.
bool check_pixel_refinement(const cv::Mat& noisy, DipOptions o) {
  o.spectrum_floor = 0;  // the loss's target is the measurement itself
  DipOptions plain = o;
  plain.refine_iterations = 0;
  const DipSummary a = solve_dip(noisy, plain), b = solve_dip(noisy, o);
  EXPECT_FALSE(a.refine_ran);
  EXPECT_TRUE(b.refine_ran);
  const cv::Mat held = holdout_lags(cv::Mat::ones(noisy.size(), CV_64F), o.holdout, o.seed);
  const double before = data_error(a.best, noisy, held), after = data_error(b.best, noisy, held);
  EXPECT_NEAR(b.refine_holdout_before, before, 1e-4);
  EXPECT_LE(b.refine_holdout_after, b.refine_holdout_before);
  EXPECT_EQ(b.refine_kept, b.refine_holdout_after <= 0.9 * b.refine_holdout_before);
  if (b.refine_kept) {
    EXPECT_NEAR(b.refine_holdout_after, after, 1e-4);
  } else {
    EXPECT_EQ(cv::norm(a.best - b.best, cv::NORM_INF), 0.0);  // the network's result, to the bit
  }
  double lo;
  cv::minMaxLoc(b.best, &lo);
  EXPECT_GE(lo, 0.0);  // projected onto nonnegative images
  // It stops `patience` steps after its best step.
  EXPECT_EQ(b.refine_steps, std::min(o.refine_iterations, b.refine_best_step + o.patience));
  return b.refine_kept;
}

}  // namespace

TEST(Dip, PixelRefinementReplacesTheResultOnlyWhereItPredictsTheHeldOutLagsATenthBetter) {
  DipOptions o;
  o.threads = 1, o.ensemble = 1, o.polish_iterations = 0, o.band_limit = -1, o.refine_iterations = 300;
  // A glyph the network fits (150 steps): the refinement gains about 1 %, not kept.
  o.iterations = 150;
  EXPECT_FALSE(check_pixel_refinement(test::with_noise_of_peak(autocorrelation(render_glyph("latin-F", 16)), 0.03, 4), o));
  // A point cloud the network has blurred (60 steps): kept.
  o.iterations = 60;
  const cv::Mat cloud = test::with_noise_of_peak(autocorrelation(draw_object("points", 7001, 24)), 0.01, 7001);
  EXPECT_TRUE(check_pixel_refinement(cloud, o));
  // Without held-out lags there is nothing to judge it by: no refinement.
  o.holdout = 0;
  EXPECT_FALSE(solve_dip(cloud, o).refine_ran);
  o.refine_iterations = -1;
  EXPECT_THROW(solve_dip(cloud, o), InputError);
}

TEST(Dip, PixelRefinementRecoversPointsAnUnderTrainedNetworkSmoothed) {
  // A sparse cloud of points of unequal brightness after 60 network steps
  // (a blurred cloud, as the network's prior leaves isolated points): the
  // pixels refined on the same loss recover them (drawn clouds, seeds
  // outside the benchmark's sets; 0.89 / 0.66 / 0.95 -> 0.20 / 0.21 / 0.90).
  std::vector<double> gain;
  for (uint64_t seed : {7001, 7002, 7003}) {
    const cv::Mat t = draw_object("points", seed, 24);
    const cv::Mat noisy = test::with_noise_of_peak(autocorrelation(t), 0.01, seed);
    DipOptions o;
    o.threads = 1, o.ensemble = 1, o.polish_iterations = 0, o.iterations = 60;
    DipOptions plain = o;
    plain.refine_iterations = 0;
    const double e_net = register_to_truth(solve_dip(noisy, plain).best, t).error;
    const double e_refined = register_to_truth(solve_dip(noisy, o).best, t).error;
    std::printf("points %llu: network %.3f, refined %.3f\n", (unsigned long long)seed, e_net, e_refined);
    gain.push_back(e_net - e_refined);
  }
  EXPECT_GT(test::median(gain), 0.2);
}

TEST(Dip, SupportBoxKeepsTheLatentInsideIt) {
  const cv::Mat t = render_glyph("latin-F", 16);
  DipOptions o;
  o.iterations = 20, o.threads = 1, o.support_rows = 10, o.support_cols = 6;
  const DipSummary s = solve_dip(autocorrelation(t), o);
  ASSERT_EQ(s.best.rows, 16);
  const cv::Rect box((16 - 6) / 2, (16 - 10) / 2, 6, 10);  // centred
  cv::Mat outside = s.best.clone();
  outside(box).setTo(0.0);
  EXPECT_EQ(cv::norm(outside), 0.0);
  EXPECT_GT(cv::norm(s.best(box)), 0.0);
  o.support_cols = 17;
  EXPECT_THROW(solve_dip(autocorrelation(t), o), InputError);
}

// The latent is the network's output read as a torus (recon/torus.h): a
// small object, which the network may draw anywhere, ends centred (each
// step's shift follows the image it gave, so the kept iterate is within a
// pixel or two of the middle), whatever the seed (without dip.torus two of
// these three seeds end 3 px or more off); a support box is refused.
TEST(Dip, TheLatentIsReadAsATorusSoItsObjectEndsCentred) {
  cv::Mat obj = cv::Mat::zeros(24, 24, CV_64F);
  render_glyph("latin-F", 10).copyTo(obj(cv::Rect(0, 0, 10, 10)));
  DipOptions o;
  o.iterations = 150, o.threads = 1, o.ensemble = 1, o.polish_iterations = 0, o.patience = 0, o.torus = true;
  for (uint64_t seed : {0, 1, 2}) {
    o.seed = seed;
    const DipSummary s = solve_dip(autocorrelation(obj), o);
    ASSERT_EQ(s.best.rows, 24);
    cv::Mat img;
    s.best.convertTo(img, CV_64F);
    const auto [dr, dc] = recentring_shifts(img.ptr<double>(), 24);
    EXPECT_LE(std::abs(dr), 2) << "seed " << seed;
    EXPECT_LE(std::abs(dc), 2) << "seed " << seed;
  }
  o.support_rows = 12;
  EXPECT_THROW(solve_dip(autocorrelation(obj), o), InputError);
}

TEST(Model, MaskedPeakNormalisationIgnoresTheMaskedZeroLag) {
  // With the zero lag masked, "peak_unmasked" is the largest unmasked lag: a latent
  // whose autocorrelation matches the target there scores the same
  // whatever its zero lag (its own sum l^2 is always larger).
  torch::Tensor a = torch::rand({1, 1, 9, 9}) * 0.5;
  a.index_put_({0, 0, 4, 4}, 7.0);
  torch::Tensor w = torch::ones({1, 1, 9, 9});
  w.index_put_({0, 0, 4, 4}, 0.0);
  const torch::Tensor n = normalize_autocorr(a, "peak_unmasked", w);
  EXPECT_NEAR(((n * w).amax()).item<double>(), 1.0, 1e-6);
  EXPECT_NEAR(n.index({0, 0, 4, 4}).item<double>(), 7.0 / (a * w).amax().item<double>(), 1e-5);
  EXPECT_NEAR(normalize_autocorr(a, "peak", w).amax().item<double>(), 1.0, 1e-6);  // "peak": the zero lag
}

TEST(Model, FitScaleIsTheLeastSquaresScaleOverTheUnmaskedLags) {
  // A prediction 3x the target on the unmasked lags, garbage on the masked
  // zero lag: the fitted scale is 1/3 whatever the masked value (a filled-in
  // zero lag cannot set it), and on unmasked lags the result is the target.
  torch::Tensor t = torch::rand({1, 1, 9, 9}, torch::kFloat64) + 0.1;
  torch::Tensor w = torch::ones_like(t);
  w.index_put_({0, 0, 4, 4}, 0.0);
  torch::Tensor p = 3 * t;
  for (double masked : {0.0, 1e6}) {
    p.index_put_({0, 0, 4, 4}, masked);
    const torch::Tensor s = fit_scale(p, t, w);
    EXPECT_LT(((s - t) * w).abs().max().item<double>(), 1e-12) << "masked value " << masked;
    EXPECT_NEAR(s.index({0, 0, 4, 4}).item<double>(), masked / 3, 1e-9 * (1 + masked));
  }
  // Against the closed form on arbitrary data: s = sum w p t / sum w p^2.
  const torch::Tensor q = torch::rand({1, 1, 9, 9}, torch::kFloat64);
  const double s = ((w * q * t).sum() / (w * q * q).sum()).item<double>();
  EXPECT_LT((fit_scale(q, t, w) - s * q).abs().max().item<double>(), 1e-12);
  // Anti-correlated: the scale is clamped at 0 (an autocorrelation is not negated).
  EXPECT_EQ(fit_scale(-q, t, w).abs().max().item<double>(), 0.0);
}

TEST(Dip, HugeLearningRateStopsWithAFiniteBest) {
  const cv::Mat ac = autocorrelation(render_glyph("latin-F", 16));
  DipOptions o;
  o.iterations = 200, o.lr = 1e3, o.threads = 1;
  const DipSummary s = solve_dip(ac, o);
  EXPECT_TRUE(cv::checkRange(s.best));
  EXPECT_TRUE(std::isfinite(s.best_loss));
  for (const auto& r : s.records) ASSERT_TRUE(std::isfinite(r.loss));
}

TEST(Dip, ZeroIterationsAndBadOptions) {
  const cv::Mat ac = autocorrelation(render_glyph("latin-F", 16));
  DipOptions o;
  o.iterations = 0;
  const DipSummary s = solve_dip(ac, o);
  EXPECT_EQ(s.best.rows, 16);
  EXPECT_TRUE(cv::checkRange(s.best));
  o = DipOptions();
  o.loss = "nope";
  EXPECT_THROW(solve_dip(ac, o), InputError);
  o = DipOptions();
  o.lr = 0;
  EXPECT_THROW(solve_dip(ac, o), InputError);
  o = DipOptions();
  o.size = 17;  // needs 33 x 33
  EXPECT_THROW(solve_dip(ac, o), InputError);
  EXPECT_THROW(solve_dip(cv::Mat::zeros(31, 31, CV_64F), DipOptions()), InputError);
}

TEST(Dip, TheTotalVariationWeightFollowsTheDatasNoise) {
  // The prior's weight is tv * min(1, (e / 0.35)^2), e the Fourier error the
  // data's noise alone gives: none on an exact autocorrelation (the run is
  // then the run without a prior, bit for bit), more on noisier data, tv
  // from e = 0.35 up.
  EXPECT_DOUBLE_EQ(total_variation_weight(0.025, kTvReferenceNoise / 2), 0.025 / 4);
  EXPECT_DOUBLE_EQ(total_variation_weight(0.025, kTvReferenceNoise), 0.025);
  EXPECT_DOUBLE_EQ(total_variation_weight(0.025, 2 * kTvReferenceNoise), 0.025);
  EXPECT_EQ(total_variation_weight(0.025, 0.0), 0.0);
  const cv::Mat exact = autocorrelation(render_glyph("latin-F", 16));
  DipOptions o;
  o.iterations = 15, o.threads = 1, o.polish_iterations = 0, o.ensemble = 1, o.tv = 0.025;
  DipOptions none = o;
  none.tv = 0;
  const DipSummary a = solve_dip(exact, o), b = solve_dip(exact, none);
  EXPECT_LT(a.tv_weight, 1e-12);
  EXPECT_EQ(cv::norm(a.best - b.best, cv::NORM_INF), 0.0);
  double previous_error = a.noise_error, previous_weight = a.tv_weight;
  for (const double noise : {0.002, 0.01}) {
    const cv::Mat noisy = test::with_noise_of_peak(exact, noise, 3);
    const DipSummary s = solve_dip(noisy, o), plain = solve_dip(noisy, none);
    ASSERT_LT(s.noise_error, kTvReferenceNoise) << noise;  // below the reference: the weight still rising
    EXPECT_GT(s.noise_error, previous_error) << noise;
    EXPECT_GT(s.tv_weight, previous_weight) << noise;
    EXPECT_DOUBLE_EQ(s.tv_weight, 0.025 * std::pow(s.noise_error / 0.35, 2)) << noise;
    EXPECT_GT(cv::norm(s.best - plain.best, cv::NORM_INF), 0.0) << noise;  // the weight is applied
    previous_error = s.noise_error, previous_weight = s.tv_weight;
  }
}

TEST(Model, RelativeTotalVariationHasItsClosedFormAndIgnoresScale) {
  // A 3 x 3 image, one bright pixel of 2 in the middle of ones: each of its
  // four forward differences is 1, the rest 0; the mass is 10.
  auto l = torch::ones({1, 1, 3, 3}, torch::kFloat64);
  l[0][0][1][1] = 2.0;
  EXPECT_NEAR(relative_total_variation(l).item<double>(), 4.0 / 10.0, 1e-12);
  EXPECT_NEAR(relative_total_variation(7.5 * l).item<double>(), 0.4, 1e-12);  // scale-free
  EXPECT_EQ(relative_total_variation(torch::ones({1, 1, 4, 4})).item<double>(), 0.0);
  EXPECT_TRUE(std::isfinite(relative_total_variation(torch::zeros({1, 1, 4, 4})).item<double>()));
}
