#pragma once
// The physical model of the self-supervised reconstruction, in LibTorch:
// the linear (zero-padded to 2N) autocorrelation of the latent image.
#include <cstdint>

#include <opencv2/core.hpp>
#include <torch/torch.h>

#include "recon/metrics.h"  // holdout_lags

namespace iic {

// l: [1, 1, N, N] -> [1, 1, 2N-1, 2N-1], zero lag at (N-1, N-1); differentiable.
torch::Tensor autocorr_torch(const torch::Tensor& l);

// Scale normalisation of an autocorrelation before comparison: "peak" (unit
// maximum), "peak_unmasked" (unit maximum over the lags where `weight` > 0)
// or "sum" (unit sum). Guarded so an all-zero input stays finite.
torch::Tensor normalize_autocorr(const torch::Tensor& a, const std::string& how, const torch::Tensor& weight = {});

// pred scaled by s = max(0, sum w p m / sum w p^2): the least-squares scale
// onto the target over the unmasked lags (weight undefined: all lags).
torch::Tensor fit_scale(const torch::Tensor& pred, const torch::Tensor& target, const torch::Tensor& weight);

// The total-variation prior (dip.tv): sum |grad l| / sum l over the last
// two axes (anisotropic, forward differences), invariant to scaling l.
torch::Tensor relative_total_variation(const torch::Tensor& l);

// z + sigma * N(0, 1): the DIP's input noise for draw number `draw` of a
// run with this seed. Drawn in parallel, in fixed chunks with generators of
// their own, so the values are the same for any thread count (and twice
// faster than torch::randn_like on 2 cores at the U-Net's 32 x 128 x 128 input).
torch::Tensor noisy_input(const torch::Tensor& z, double sigma, uint64_t seed, int64_t draw);

// min_s ||s p - t|| / ||t|| over the lags where `where` (double) is 1.
double relative_error(const torch::Tensor& pred, const torch::Tensor& target64, const torch::Tensor& where);

}  // namespace iic
