#include "physics/frontend.h"

#include <algorithm>
#include <cstring>
#include <future>
#include <thread>
#include <vector>

#include "io/error.h"
#include "physics/fftw_plan.h"

namespace iic {

namespace {
// One worker's scratch and partial sums; workers never share writable memory.
// Tiles go through the transform two at a time, packed as z = a + i b into
// one complex transform: with Z = F(z), |F a|^2 + |F b|^2 =
// (|Z(k)|^2 + |Z(-k)|^2) / 2, so summing |Z|^2 over pairs and symmetrising
// once at the end gives the sum of the tiles' power spectra. At S = 449
// (prime) FFTW's complex transform of a pair costs about what its real
// transform of one tile does, so this halves the work. A tile without a
// partner is paired with zeros, which the same identity covers exactly.
struct Worker {
  Worker(int S) : pair(size_t(S) * S), spec(size_t(S) * S), sum_i(size_t(S) * S, 0.0), sum_p(size_t(S) * S, 0.0) {}
  ComplexBuffer pair, spec;
  std::vector<double> sum_i;  // sum of the tiles
  std::vector<double> sum_p;  // sum over pairs of |F(a + i b)|^2, full S x S spectrum
  long count = 0;             // tiles (not pairs)
};
}  // namespace

struct FrontEnd::Impl {
  FrontEndOptions opt;
  int S;
  FftPlan2D plan;
  std::vector<std::unique_ptr<Worker>> workers;
  int frame_rows = -1, frame_cols = -1;
  long frames = 0;

  Impl(FrontEndOptions o)
      : opt(std::move(o)),
        S(opt.subimage),
        plan(FftPlan2D::Kind::kForwardC2C, opt.subimage, opt.subimage,
             opt.fft_plan == "patient" ? FFTW_PATIENT : FFTW_ESTIMATE, opt.fft_plan == "patient") {
    int t = opt.threads > 0 ? opt.threads : int(std::max(1u, std::thread::hardware_concurrency()));
    for (int k = 0; k < t; ++k) workers.push_back(std::make_unique<Worker>(S));
  }

  // Transform the pair in w.pair (`tiles` = 1 or 2 of them) and accumulate it.
  void accumulate(Worker& w, int tiles) {
    const size_t n = size_t(S) * S;
    for (size_t i = 0; i < n; ++i) w.sum_i[i] += w.pair[i][0] + w.pair[i][1];
    plan.c2c(w.pair.data(), w.spec.data());
    for (size_t i = 0; i < n; ++i) w.sum_p[i] += w.spec[i][0] * w.spec[i][0] + w.spec[i][1] * w.spec[i][1];
    w.count += tiles;
  }
};

FrontEnd::FrontEnd(FrontEndOptions opt) {
  if (opt.subimage < 2) throw InputError("subimage size must be >= 2, got " + std::to_string(opt.subimage));
  if (opt.fft_plan != "patient" && opt.fft_plan != "estimate")
    throw InputError("--fft-plan '" + opt.fft_plan + "': expected patient or estimate");
  impl_ = std::make_unique<Impl>(std::move(opt));
}
FrontEnd::~FrontEnd() = default;

long FrontEnd::subimages() const {
  long n = 0;
  for (const auto& w : impl_->workers) n += w->count;
  return n;
}

void FrontEnd::add_frame(const cv::Mat& frame_in, const std::string& what) {
  Impl& m = *impl_;
  CV_Assert(frame_in.type() == CV_64FC1);
  const int S = m.S;
  if (frame_in.rows < S || frame_in.cols < S)
    throw InputError(what + ": " + std::to_string(frame_in.cols) + " x " + std::to_string(frame_in.rows) +
                     " px is smaller than one " + std::to_string(S) + " x " + std::to_string(S) + " sub-image");
  if (m.frame_rows >= 0 && (frame_in.rows != m.frame_rows || frame_in.cols != m.frame_cols))
    throw InputError(what + ": " + std::to_string(frame_in.cols) + " x " + std::to_string(frame_in.rows) +
                     " px differs from the first frame's " + std::to_string(m.frame_cols) + " x " +
                     std::to_string(m.frame_rows) + " px; all frames must have one size");
  m.frame_rows = frame_in.rows, m.frame_cols = frame_in.cols;
  cv::Mat frame = frame_in;
  if (m.opt.dark) {
    if (m.opt.dark->size() != frame_in.size())
      throw InputError("dark frame: " + std::to_string(m.opt.dark->cols) + " x " + std::to_string(m.opt.dark->rows) +
                       " px does not match " + what + " (" + std::to_string(frame_in.cols) + " x " +
                       std::to_string(frame_in.rows) + ")");
    frame = frame_in - *m.opt.dark;
  }
  const int tx = frame.cols / S, ty = frame.rows / S, ntiles = tx * ty;
  const int nw = std::min<int>(int(m.workers.size()), ntiles);
  auto work = [&](int wi) {
    Worker& w = *m.workers[wi];
    // This worker's tiles are wi, wi + nw, wi + 2 nw, ...: two per transform.
    auto load = [&](int k, int part) {
      const int r0 = (k / tx) * S, c0 = (k % tx) * S;
      for (int r = 0; r < S; ++r) {
        const double* src = frame.ptr<double>(r0 + r) + c0;
        fftw_complex* dst = &w.pair[size_t(r) * S];
        for (int q = 0; q < S; ++q) dst[q][part] = src[q];
      }
    };
    for (int k = wi; k < ntiles; k += 2 * nw) {
      load(k, 0);
      const bool second = k + nw < ntiles;
      if (second) load(k + nw, 1);
      else
        for (size_t i = 0; i < w.pair.size(); ++i) w.pair[i][1] = 0.0;
      m.accumulate(w, second ? 2 : 1);
    }
  };
  std::vector<std::thread> pool;
  for (int wi = 1; wi < nw; ++wi) pool.emplace_back(work, wi);
  work(0);
  for (auto& t : pool) t.join();
  ++m.frames;
}

void FrontEnd::add_frames(size_t count, const std::function<cv::Mat(size_t)>& read,
                          const std::function<std::string(size_t)>& name) {
  if (count == 0) return;
  // One frame ahead: memory stays at two frames whatever the count.
  std::future<cv::Mat> next = std::async(std::launch::async, read, size_t(0));
  for (size_t i = 0; i < count; ++i) {
    const cv::Mat frame = next.get();
    if (i + 1 < count) next = std::async(std::launch::async, read, i + 1);
    add_frame(frame, name(i));
  }
}

FrontEndResult FrontEnd::finish() const {
  const Impl& m = *impl_;
  const int S = m.S, Sh = S / 2 + 1;
  const long K = subimages();
  if (K == 0) throw InputError("front end: no sub-images were accumulated");
  std::vector<double> mean_i(size_t(S) * S, 0.0), pair_p(size_t(S) * S, 0.0), mean_p(size_t(S) * Sh);
  for (const auto& w : m.workers) {
    for (size_t i = 0; i < mean_i.size(); ++i) mean_i[i] += w->sum_i[i];
    for (size_t i = 0; i < pair_p.size(); ++i) pair_p[i] += w->sum_p[i];
  }
  // Sum of the tiles' power spectra on the half spectrum: (P(k) + P(-k)) / 2.
  for (int r = 0; r < S; ++r)
    for (int q = 0; q < Sh; ++q)
      mean_p[size_t(r) * Sh + q] =
          0.5 * (pair_p[size_t(r) * S + q] + pair_p[size_t((S - r) % S) * S + size_t((S - q) % S)]);
  RealBuffer buf(size_t(S) * S);
  ComplexBuffer spec(size_t(S) * Sh);
  for (size_t i = 0; i < mean_i.size(); ++i) buf[i] = mean_i[i] / K;
  FftPlan2D fwd(FftPlan2D::Kind::kR2C, S, S), inv(FftPlan2D::Kind::kC2R, S, S);
  fwd.r2c(buf.data(), spec.data());
  const double norm = 1.0 / (double(S) * S);
  // D = mean |F I_k|^2 - |F mean I|^2 on the half spectrum.
  std::vector<double> D(size_t(S) * Sh);
  for (size_t i = 0; i < D.size(); ++i)
    D[i] = (mean_p[i] / K - (spec[i][0] * spec[i][0] + spec[i][1] * spec[i][1])) * norm;

  FrontEndResult res;
  res.frames = m.frames;
  res.subimages = K;
  if (m.frame_cols > 0) res.tiles_x = m.frame_cols / S, res.tiles_y = m.frame_rows / S;
  // Expand the half spectrum by Hermitian symmetry and centre it.
  res.autocorr = cv::Mat(S, S, CV_64F);
  const int c = S / 2;
  for (int r = 0; r < S; ++r)
    for (int q = 0; q < S; ++q) {
      double v;
      if (q < Sh) v = D[size_t(r) * Sh + q];
      else v = D[size_t((S - r) % S) * Sh + (S - q)];
      res.autocorr.at<double>((r + c) % S, (q + c) % S) = v;
    }
  // Autocovariance = inverse transform of D (Wiener-Khinchin, circular at S).
  for (size_t i = 0; i < D.size(); ++i) spec[i][0] = D[i], spec[i][1] = 0.0;
  inv.c2r(spec.data(), buf.data());
  res.power_spectrum = cv::Mat(S, S, CV_64F);
  for (int r = 0; r < S; ++r)
    for (int q = 0; q < S; ++q) res.power_spectrum.at<double>((r + c) % S, (q + c) % S) = buf[size_t(r) * S + q] * norm;
  return res;
}

}  // namespace iic
