#include "losses/fitted_ssim.h"

#include <ATen/Parallel.h>
#include <ATen/record_function.h>

#include <algorithm>
#include <cmath>

#include "io/error.h"
#include "losses/gaussian_blur.h"
#include "losses/losses.h"

namespace iic {

using torch::autograd::AutogradContext;
using torch::autograd::tensor_list;

// Everything that does not depend on the prediction: the window, the
// target's local moments over the kept lags, their weights in the mean.
struct FittedSsimLoss::Constants {
  int64_t H = 0, W = 0, Ho = 0, Wo = 0, off = 0;
  std::vector<float> taps;
  double C1 = 0, C2 = 0, weight_sum = 0;
  torch::Tensor t, w, wt;      // H x W: target, weight, their product
  torch::Tensor m0, my, syy;   // Ho x Wo: blurred weight (floored), target's local mean and variance
  torch::Tensor wc;            // Ho x Wo: the weight at each window's centre
};

namespace {

using Constants = FittedSsimLoss::Constants;

float* f(const torch::Tensor& t) { return t.data_ptr<float>(); }

// Blurs `planes` planes of H x W in `in` into Ho x Wo planes of `out` (the
// planes split over the intra-op threads), or their adjoint.
void blur_planes(const Constants& c, const float* in, float* out, int64_t planes, bool adjoint) {
  const int64_t in_n = adjoint ? c.Ho * c.Wo : c.H * c.W, out_n = adjoint ? c.H * c.W : c.Ho * c.Wo;
  at::parallel_for(0, planes, 1, [&](int64_t b, int64_t e) {
    std::vector<float> tmp(static_cast<size_t>(c.Ho * c.W));
    for (int64_t p = b; p < e; ++p) {
      if (adjoint) blur_plane_adjoint(in + p * in_n, tmp.data(), out + p * out_n, c.H, c.W, c.taps);
      else blur_plane(in + p * in_n, tmp.data(), out + p * out_n, c.H, c.W, c.taps);
    }
  });
}

struct ConstantsHolder : torch::CustomClassHolder {
  std::shared_ptr<const Constants> c;
};

// The per-lag terms of SSIM kept for the backward pass (Ho x Wo each).
enum Term { kMx, kA1, kA2, kB1, kB2, kS, kTerms };

struct FittedSsimFunction : public torch::autograd::Function<FittedSsimFunction> {
  // Returns {loss, s a}; only the loss carries a gradient.
  static tensor_list forward(AutogradContext* ctx, const torch::Tensor& a_in, const c10::intrusive_ptr<ConstantsHolder>& h) {
    RECORD_FUNCTION("iic::fitted SSIM forward", std::vector<c10::IValue>());
    const Constants& c = *h->c;
    const torch::Tensor a = a_in.contiguous();
    const int64_t n = c.H * c.W, no = c.Ho * c.Wo;
    const float *pa = f(a), *pw = f(c.w), *pt = f(c.t), *pwt = f(c.wt);
    // The least-squares scale over the kept lags (fit_scale).
    double num = 0, den = 0;
    for (int64_t i = 0; i < n; ++i) num += double(pwt[i]) * pa[i], den += double(pw[i]) * pa[i] * pa[i];
    const double s = std::max(0.0, num / std::max(den, 1e-30));
    torch::Tensor x = torch::empty({1, 1, c.H, c.W});
    torch::Tensor u = torch::empty({3, c.H, c.W}), b = torch::empty({3, c.Ho, c.Wo});
    float *px = f(x), *pu = f(u);
    for (int64_t i = 0; i < n; ++i) {
      px[i] = float(s) * pa[i];
      const float wx = pw[i] * px[i];
      pu[i] = wx, pu[n + i] = wx * px[i], pu[2 * n + i] = wx * pt[i];
    }
    blur_planes(c, pu, f(b), 3, false);
    torch::Tensor terms = torch::empty({kTerms, c.Ho, c.Wo});
    const float *pb = f(b), *m0 = f(c.m0), *my = f(c.my), *syy = f(c.syy), *wc = f(c.wc);
    float* tm = f(terms);
    const float C1 = float(c.C1), C2 = float(c.C2);
    double acc = 0;
    for (int64_t i = 0; i < no; ++i) {
      const float mx = pb[i] / m0[i], exx = pb[no + i] / m0[i], exy = pb[2 * no + i] / m0[i];
      const float sxx = exx - mx * mx, sxy = exy - mx * my[i];
      const float A1 = 2 * mx * my[i] + C1, A2 = 2 * sxy + C2;
      const float B1 = mx * mx + my[i] * my[i] + C1, B2 = sxx + syy[i] + C2;
      const float S = (A1 * A2) / (B1 * B2);
      tm[kMx * no + i] = mx, tm[kA1 * no + i] = A1, tm[kA2 * no + i] = A2;
      tm[kB1 * no + i] = B1, tm[kB2 * no + i] = B2, tm[kS * no + i] = S;
      acc += double(S) * wc[i];
    }
    const torch::Tensor loss = torch::full({}, float(1 - acc / std::max(c.weight_sum, 1e-12)));
    ctx->save_for_backward({a, x, terms});
    ctx->saved_data["h"] = c10::IValue::make_capsule(h);
    ctx->saved_data["s"] = s, ctx->saved_data["num"] = num, ctx->saved_data["den"] = den;
    ctx->mark_non_differentiable({x});
    return {loss, x};
  }

  static tensor_list backward(AutogradContext* ctx, tensor_list grads) {
    RECORD_FUNCTION("iic::fitted SSIM backward", std::vector<c10::IValue>());
    const auto h = c10::static_intrusive_pointer_cast<ConstantsHolder>(ctx->saved_data["h"].toCapsule());
    const Constants& c = *h->c;
    const auto saved = ctx->get_saved_variables();
    const torch::Tensor &a = saved[0], &x = saved[1], &terms = saved[2];
    const double s = ctx->saved_data["s"].toDouble(), num = ctx->saved_data["num"].toDouble(),
                 den = ctx->saved_data["den"].toDouble();
    const int64_t n = c.H * c.W, no = c.Ho * c.Wo;
    // d loss / d S at each window: the mean's weight, with the sign of 1 - SSIM.
    const float g = float(-grads[0].item<double>() / std::max(c.weight_sum, 1e-12));
    torch::Tensor d = torch::empty({3, c.Ho, c.Wo}), hb = torch::empty({3, c.H, c.W});
    const float *tm = f(terms), *m0 = f(c.m0), *my = f(c.my), *wc = f(c.wc);
    float* pd = f(d);
    for (int64_t i = 0; i < no; ++i) {
      const float mx = tm[kMx * no + i], A1 = tm[kA1 * no + i], A2 = tm[kA2 * no + i];
      const float B1 = tm[kB1 * no + i], B2 = tm[kB2 * no + i], S = tm[kS * no + i];
      const float gS = g * wc[i], q = gS / (B1 * B2);
      const float g_sxx = -gS * S / B2, g_sxy = 2 * A1 * q;
      // mx enters S directly (A1, B1) and through sxx = exx - mx^2 and sxy = exy - mx my.
      const float g_mx = 2 * my[i] * A2 * q - 2 * gS * S * mx / B1 - 2 * mx * g_sxx - my[i] * g_sxy;
      pd[i] = g_mx / m0[i], pd[no + i] = g_sxx / m0[i], pd[2 * no + i] = g_sxy / m0[i];
    }
    blur_planes(c, pd, f(hb), 3, true);
    // d loss / d x = w (h1 + 2 x h2 + t h3), then through x = s a with s(a).
    const float *ph = f(hb), *px = f(x), *pa = f(a), *pw = f(c.w), *pt = f(c.t), *pwt = f(c.wt);
    torch::Tensor gx = torch::empty({c.H, c.W}), ga = torch::empty({1, 1, c.H, c.W});
    float *pgx = f(gx), *pga = f(ga);
    double gs = 0;
    for (int64_t i = 0; i < n; ++i) {
      pgx[i] = pw[i] * (ph[i] + 2 * px[i] * ph[n + i] + pt[i] * ph[2 * n + i]);
      gs += double(pgx[i]) * pa[i];
    }
    // s = max(0, num / max(den, 1e-30)): ds/da = (w t - 2 s w a) / den where both clamps are open.
    const bool scaled = num / std::max(den, 1e-30) >= 0, den_open = den > 1e-30;
    const double k = scaled ? gs / std::max(den, 1e-30) : 0;
    for (int64_t i = 0; i < n; ++i)
      pga[i] = float(s * pgx[i] + k * (pwt[i] - (den_open ? 2 * s * pw[i] * pa[i] : 0.0)));
    return {ga, torch::Tensor()};
  }
};

torch::Tensor plane(const torch::Tensor& t, const char* what, int64_t H = -1, int64_t W = -1) {
  if (t.dim() != 4 || t.size(0) != 1 || t.size(1) != 1 || t.scalar_type() != torch::kFloat32 ||
      (H >= 0 && (t.size(2) != H || t.size(3) != W)))
    throw InputError(std::string("fitted SSIM: ") + what + " must be float32 [1, 1, H, W] of the target's size");
  return t.detach().contiguous().reshape({t.size(2), t.size(3)});
}

}  // namespace

FittedSsimLoss::FittedSsimLoss(const torch::Tensor& target, const torch::Tensor& weight, const SsimOptions& opt) {
  opt.validate();
  auto c = std::make_shared<Constants>();
  c->t = plane(target, "the target");
  c->H = c->t.size(0), c->W = c->t.size(1);
  c->w = weight.defined() ? plane(weight, "the weight", c->H, c->W) : torch::ones({c->H, c->W});
  c->wt = c->w * c->t;
  const std::vector<double> taps = ssim_window_taps(opt, c->H, c->W);
  c->taps.assign(taps.begin(), taps.end());
  const int64_t k = int64_t(taps.size());
  c->Ho = c->H - k + 1, c->Wo = c->W - k + 1, c->off = k / 2;
  // The window shrunk to the image keeps the caller's constants (losses.cpp ssim_map).
  c->C1 = std::pow(opt.k1 * opt.data_range, 2), c->C2 = std::pow(opt.k2 * opt.data_range, 2);
  const torch::Tensor u = torch::stack({c->w, c->wt, c->wt * c->t}).contiguous();
  torch::Tensor b = torch::empty({3, c->Ho, c->Wo});
  blur_planes(*c, f(u), f(b), 3, false);
  c->m0 = b[0].clamp_min(1e-6).contiguous();
  c->my = (b[1] / c->m0).contiguous();
  c->syy = (b[2] / c->m0 - c->my * c->my).contiguous();
  c->wc = c->w.narrow(0, c->off, c->Ho).narrow(1, c->off, c->Wo).contiguous();
  c->weight_sum = c->wc.sum().item<double>();
  c_ = std::move(c);
}

FittedSsimValue FittedSsimLoss::operator()(const torch::Tensor& a) const {
  if (a.dim() != 4 || a.size(2) != c_->H || a.size(3) != c_->W || a.scalar_type() != torch::kFloat32)
    throw InputError("fitted SSIM: the prediction must be float32 [1, 1, H, W] of the target's size");
  auto h = c10::make_intrusive<ConstantsHolder>();
  h->c = c_;
  const tensor_list out = FittedSsimFunction::apply(a, h);
  return {out[0], out[1].detach()};
}

}  // namespace iic
