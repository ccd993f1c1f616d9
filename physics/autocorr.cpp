#include "physics/autocorr.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "physics/fftw_plan.h"

namespace iic {

struct CrossCorrelator::Impl {
  Impl(int ar, int ac, int br, int bc)
      : b_rows(br), b_cols(bc), out_r(ar + br - 1), out_c(ac + bc - 1), P(next_fast_size(out_r)),
        Q(next_fast_size(out_c)), Qh(Q / 2 + 1), fwd(FftPlan2D::Kind::kR2C, P, Q), inv(FftPlan2D::Kind::kC2R, P, Q),
        fa(size_t(P) * Qh) {}
  const int b_rows, b_cols, out_r, out_c, P, Q, Qh;
  FftPlan2D fwd, inv;
  ComplexBuffer fa;  // a's transform

  // `m` zero-padded to P x Q and transformed into `f`.
  void transform(const cv::Mat& m, RealBuffer& buf, ComplexBuffer& f) const {
    for (size_t i = 0; i < buf.size(); ++i) buf[i] = 0.0;
    for (int r = 0; r < m.rows; ++r)
      for (int c = 0; c < m.cols; ++c) buf[size_t(r) * Q + c] = m.at<double>(r, c);
    fwd.r2c(buf.data(), f.data());
  }
};

CrossCorrelator::CrossCorrelator(const cv::Mat& a, int rows, int cols) {
  CV_Assert(a.type() == CV_64FC1 && rows > 0 && cols > 0);
  impl_ = std::make_unique<Impl>(a.rows, a.cols, rows, cols);
  RealBuffer buf(size_t(impl_->P) * impl_->Q);
  impl_->transform(a, buf, impl_->fa);
}

CrossCorrelator::~CrossCorrelator() = default;

cv::Mat CrossCorrelator::correlate(const cv::Mat& b) const {
  const Impl& k = *impl_;
  CV_Assert(b.type() == CV_64FC1 && b.rows == k.b_rows && b.cols == k.b_cols);
  const int P = k.P, Q = k.Q;
  RealBuffer rb(size_t(P) * Q);
  ComplexBuffer fb(size_t(P) * k.Qh);
  k.transform(b, rb, fb);
  // F(a) conj(F(b)) is the transform of sum_x a(x + d) b(x).
  for (size_t i = 0; i < fb.size(); ++i) {
    const double re = k.fa[i][0] * fb[i][0] + k.fa[i][1] * fb[i][1];
    const double im = k.fa[i][1] * fb[i][0] - k.fa[i][0] * fb[i][1];
    fb[i][0] = re;
    fb[i][1] = im;
  }
  k.inv.c2r(fb.data(), rb.data());
  const double norm = 1.0 / (double(P) * Q);
  cv::Mat out(k.out_r, k.out_c, CV_64F);
  for (int i = 0; i < k.out_r; ++i) {
    const int dr = i - (k.b_rows - 1);
    const int sr = (dr % P + P) % P;
    for (int j = 0; j < k.out_c; ++j) {
      const int dc = j - (k.b_cols - 1);
      const int sc = (dc % Q + Q) % Q;
      out.at<double>(i, j) = rb[size_t(sr) * Q + sc] * norm;
    }
  }
  return out;
}

cv::Mat cross_correlation(const cv::Mat& a, const cv::Mat& b) {
  CV_Assert(a.type() == CV_64FC1 && b.type() == CV_64FC1);
  return CrossCorrelator(a, b.rows, b.cols).correlate(b);
}

cv::Mat autocorrelation(const cv::Mat& a) { return cross_correlation(a, a); }

cv::Mat autocorrelation_direct(const cv::Mat& a) {
  CV_Assert(a.type() == CV_64FC1);
  const int R = a.rows, C = a.cols;
  cv::Mat out = cv::Mat::zeros(2 * R - 1, 2 * C - 1, CV_64F);
  for (int dr = -(R - 1); dr <= R - 1; ++dr)
    for (int dc = -(C - 1); dc <= C - 1; ++dc) {
      double s = 0;
      for (int r = std::max(0, -dr); r < std::min(R, R - dr); ++r)
        for (int c = std::max(0, -dc); c < std::min(C, C - dc); ++c) s += a.at<double>(r + dr, c + dc) * a.at<double>(r, c);
      out.at<double>(dr + R - 1, dc + C - 1) = s;
    }
  return out;
}

double power_spectrum_noise_sigma(const double* S, size_t n) {
  double ss = 0, peak = 0;
  size_t cnt = 0;
  for (size_t i = 0; i < n; ++i) {
    peak = std::max(peak, std::abs(S[i]));
    if (S[i] < 0) ss += S[i] * S[i], ++cnt;
  }
  const double sigma = cnt ? std::sqrt(ss / double(cnt)) : 0.0;
  return sigma > 1e-9 * peak ? sigma : 0.0;
}

void autocorr_power_spectrum(const cv::Mat& ac, const FftPlan2D& fwd, RealBuffer& buf, ComplexBuffer& spec,
                             std::vector<double>& S) {
  const int M = ac.rows, c = M / 2, P = fwd.rows();
  CV_Assert(ac.type() == CV_64FC1 && ac.cols == M && M % 2 == 1 && fwd.cols() == P && M <= P);
  for (size_t i = 0; i < buf.size(); ++i) buf[i] = 0.0;
  for (int r = 0; r < M; ++r)
    for (int q = 0; q < M; ++q) buf[size_t((r - c + P) % P) * P + size_t((q - c + P) % P)] = ac.at<double>(r, q);
  fwd.r2c(buf.data(), spec.data());
  S.resize(size_t(P) * (P / 2 + 1));
  for (size_t i = 0; i < S.size(); ++i) S[i] = spec[i][0];
}

namespace {

// The power spectrum of a centred, odd-sized M x M autocorrelation on a
// P >= 2M grid (nothing wraps) and its noise level, with the plans and
// buffers to go on transforming on that grid.
struct MeasuredSpectrum {
  const int M, P;
  FftPlan2D fwd, inv;
  RealBuffer buf;
  ComplexBuffer spec;
  std::vector<double> S;
  double sigma = 0;

  explicit MeasuredSpectrum(const cv::Mat& a)
      : M(a.rows), P(next_fast_size(2 * a.rows)), fwd(FftPlan2D::Kind::kR2C, P, P), inv(FftPlan2D::Kind::kC2R, P, P),
        buf(size_t(P) * P), spec(size_t(P) * (P / 2 + 1)) {
    CV_Assert(a.type() == CV_64FC1 && a.rows == a.cols && a.rows % 2 == 1);
    autocorr_power_spectrum(a, fwd, buf, spec, S);
    sigma = power_spectrum_noise_sigma(S.data(), S.size());
  }
};

}  // namespace

FlooredSpectrum floor_power_spectrum(const cv::Mat& a, double k) {
  CV_Assert(k >= 0);
  MeasuredSpectrum m(a);
  const int M = m.M, c = M / 2, P = m.P;
  std::vector<double>& S = m.S;
  ComplexBuffer& spec = m.spec;
  RealBuffer& buf = m.buf;
  FlooredSpectrum out;
  out.sigma = m.sigma;
  out.floor = k * out.sigma;
  size_t zeroed = 0;
  for (size_t i = 0; i < S.size(); ++i) {
    const double v = std::max(0.0, S[i] - out.floor);
    zeroed += v == 0.0;
    // The imaginary part is round-off for symmetric input and noise
    // otherwise: dropped, which also makes the result centrosymmetric.
    spec[i][0] = v, spec[i][1] = 0.0;
  }
  out.zeroed_fraction = double(zeroed) / double(S.size());
  m.inv.c2r(spec.data(), buf.data());
  const double norm = 1.0 / (double(P) * P);
  out.autocorr.create(M, M, CV_64F);
  for (int r = 0; r < M; ++r)
    for (int q = 0; q < M; ++q)
      out.autocorr.at<double>(r, q) = buf[size_t((r - c + P) % P) * P + size_t((q - c + P) % P)] * norm;
  return out;
}

bool is_exact_autocorrelation(const cv::Mat& a, double tolerance, double* pedestal) {
  const int M = a.rows, c = M / 2;
  const double peak = std::abs(a.at<double>(c, c));
  if (!(peak > 0)) return false;
  double ring_min = std::numeric_limits<double>::infinity();
  for (int k = 0; k < M; ++k)
    ring_min = std::min({ring_min, std::abs(a.at<double>(0, k)), std::abs(a.at<double>(M - 1, k)),
                         std::abs(a.at<double>(k, 0)), std::abs(a.at<double>(k, M - 1))});
  if (ring_min > tolerance * peak) return false;
  const MeasuredSpectrum m(a);
  const auto [lo, hi] = std::minmax_element(m.S.begin(), m.S.end());
  if (pedestal) *pedestal = std::max(0.0, *lo);
  return *hi > 0 && std::min(0.0, *lo) >= -tolerance * *hi;
}

double noise_fourier_error(const cv::Mat& a) {
  const MeasuredSpectrum m(a);
  if (m.sigma == 0) return 0;
  double noise = 0, signal = 0;
  for (const double s : m.S) {
    signal += std::max(0.0, s);
    // A bin of signal: the magnitude's error from power noise sigma; of
    // noise (the truth ~0 there): the measured magnitude itself.
    if (s > 0) noise += std::min(s, m.sigma * m.sigma / (4 * s));
  }
  return signal > 0 ? std::sqrt(noise / signal) : 1.0;
}

BandLimited band_limit_to_spectrum(const cv::Mat& image, const cv::Mat& a, double k) {
  CV_Assert(k >= 0 && image.type() == CV_64FC1 && image.rows <= a.rows && image.cols <= a.cols);
  MeasuredSpectrum m(a);
  const int P = m.P;
  const std::vector<double>& S = m.S;
  ComplexBuffer& spec = m.spec;
  RealBuffer& buf = m.buf;
  BandLimited out;
  out.sigma = m.sigma;
  if (out.sigma == 0) {  // exact data: nothing to remove
    out.image = image.clone();
    return out;
  }
  const double floor = k * out.sigma;
  // The image at the grid's origin: a zero-phase filter keeps it in place;
  // P >= 2M leaves room for the filter's tails on both sides.
  for (size_t i = 0; i < buf.size(); ++i) buf[i] = 0.0;
  for (int r = 0; r < image.rows; ++r)
    for (int q = 0; q < image.cols; ++q) buf[size_t(r) * P + size_t(q)] = image.at<double>(r, q);
  m.fwd.r2c(buf.data(), spec.data());
  for (size_t i = 0; i < S.size(); ++i) {
    const double w = S[i] > 0 ? std::sqrt(std::max(0.0, S[i] - floor) / S[i]) : 0.0;
    spec[i][0] *= w, spec[i][1] *= w;
  }
  m.inv.c2r(spec.data(), buf.data());
  const double norm = 1.0 / (double(P) * P);
  out.image.create(image.size(), CV_64F);
  for (int r = 0; r < image.rows; ++r)
    for (int q = 0; q < image.cols; ++q) out.image.at<double>(r, q) = std::max(0.0, buf[size_t(r) * P + size_t(q)] * norm);
  const double before = image.dot(image);
  out.removed_fraction = before > 0 ? std::max(0.0, 1.0 - out.image.dot(out.image) / before) : 0.0;
  return out;
}

cv::Mat rotate180(const cv::Mat& a) {
  cv::Mat out;
  cv::flip(a, out, -1);
  return out;
}

cv::Mat centered_odd_square(const cv::Mat& a) {
  // Lags on both sides of the centre: (n-1)/2 for odd and even n alike,
  // along the longer axis; the shorter one is padded with zeros.
  const int half = std::max((a.rows - 1) / 2, (a.cols - 1) / 2), side = 2 * half + 1;
  const cv::Rect window(a.cols / 2 - half, a.rows / 2 - half, side, side);
  const cv::Rect inside = window & cv::Rect(0, 0, a.cols, a.rows);
  cv::Mat out = cv::Mat::zeros(side, side, a.type());
  a(inside).copyTo(out(cv::Rect(inside.x - window.x, inside.y - window.y, inside.width, inside.height)));
  return out;
}

cv::Mat crop_center(const cv::Mat& a, int size_rows, int size_cols) {
  if (size_rows > a.rows || size_cols > a.cols || size_rows <= 0 || size_cols <= 0)
    throw std::invalid_argument("crop larger than the array");
  const int r0 = a.rows / 2 - size_rows / 2, c0 = a.cols / 2 - size_cols / 2;
  return a(cv::Rect(c0, r0, size_cols, size_rows)).clone();
}

}  // namespace iic
