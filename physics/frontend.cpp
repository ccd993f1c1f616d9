#include "physics/frontend.h"

#include <algorithm>
#include <condition_variable>
#include <exception>
#include <mutex>
#include <cstring>
#include <thread>
#include <vector>

#include "io/error.h"
#include "io/heap_reuse.h"
#include "io/progress.h"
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
  explicit Worker(int S)
      : n(size_t(S) * S),
        memory(offset(4)),
        pair(at<fftw_complex>(0)),
        spec(at<fftw_complex>(1)),
        sum_i(at<double>(2)),
        sum_p(at<double>(3)) {}
  size_t n;              // S^2
  HugePageBlock memory;  // the four arrays below, zero-filled, on huge pages (cheap first touches)
  fftw_complex *pair, *spec;
  double* sum_i;   // sum of the tiles
  double* sum_p;   // sum over pairs of |F(a + i b)|^2, full S x S spectrum
  long count = 0;  // tiles (not pairs)

 private:
  // Where array k starts in the block (k = 4: the block's size): the two
  // complex arrays, then the two real ones, each rounded up to 64 bytes, so
  // that all start on FFTW's SIMD alignment (the block itself is aligned to
  // 2 MiB) and both transform buffers share it.
  size_t offset(int k) const {
    const size_t bytes[4] = {n * sizeof(fftw_complex), n * sizeof(fftw_complex), n * sizeof(double), n * sizeof(double)};
    size_t at = 0;
    for (int i = 0; i < k; ++i) at += (bytes[i] + 63) / 64 * 64;
    return at;
  }
  template <typename T>
  T* at(int k) const { return reinterpret_cast<T*>(static_cast<char*>(memory.data()) + offset(k)); }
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
    plan.c2c(w.pair, w.spec);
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

namespace {

// Tile (r0, c0) of `frame`, less `dark` (empty: none), into the real
// (part 0) or imaginary (part 1) half of `pair`: the conversion to double
// happens here, one tile at a time, so no whole-frame double copy exists.
template <typename T>
void load_tile(const cv::Mat& frame, const cv::Mat& dark, int r0, int c0, int S, fftw_complex* pair, int part) {
  for (int r = 0; r < S; ++r) {
    const T* src = frame.ptr<T>(r0 + r) + c0;
    fftw_complex* dst = pair + size_t(r) * S;
    if (dark.empty()) {
      for (int q = 0; q < S; ++q) dst[q][part] = double(src[q]);
    } else {
      const double* d = dark.ptr<double>(r0 + r) + c0;
      for (int q = 0; q < S; ++q) dst[q][part] = double(src[q]) - d[q];
    }
  }
}

using TileLoader = void (*)(const cv::Mat&, const cv::Mat&, int, int, int, fftw_complex*, int);

TileLoader tile_loader(int depth, const std::string& what) {
  switch (depth) {
    case CV_8U: return load_tile<uint8_t>;
    case CV_16U: return load_tile<uint16_t>;
    case CV_16S: return load_tile<int16_t>;
    case CV_32F: return load_tile<float>;
    case CV_64F: return load_tile<double>;
    default:
      throw InputError(what + ": unsupported pixel type (expected 8/16-bit integer or 32/64-bit float, one channel)");
  }
}

}  // namespace

// A frame checked against the first one and ready for its tiles: what every
// worker needs to transform its share.
struct FrontEnd::Prepared {
  cv::Mat frame, dark;
  TileLoader load_tile = nullptr;
  int tiles_x = 0, tiles = 0, workers = 0;
};

FrontEnd::Prepared FrontEnd::prepare(const cv::Mat& frame, const std::string& what) {
  Impl& m = *impl_;
  if (frame.channels() != 1) throw InputError(what + ": expected one channel, got " + std::to_string(frame.channels()));
  Prepared p;
  p.load_tile = tile_loader(frame.depth(), what);
  const int S = m.S;
  if (frame.rows < S || frame.cols < S)
    throw InputError(what + ": " + std::to_string(frame.cols) + " x " + std::to_string(frame.rows) +
                     " px is smaller than one " + std::to_string(S) + " x " + std::to_string(S) + " sub-image");
  if (m.frame_rows >= 0 && (frame.rows != m.frame_rows || frame.cols != m.frame_cols))
    throw InputError(what + ": " + std::to_string(frame.cols) + " x " + std::to_string(frame.rows) +
                     " px differs from the first frame's " + std::to_string(m.frame_cols) + " x " +
                     std::to_string(m.frame_rows) + " px; all frames must have one size");
  m.frame_rows = frame.rows, m.frame_cols = frame.cols;
  if (m.opt.dark) {
    if (m.opt.dark->size() != frame.size())
      throw InputError("dark frame: " + std::to_string(m.opt.dark->cols) + " x " + std::to_string(m.opt.dark->rows) +
                       " px does not match " + what + " (" + std::to_string(frame.cols) + " x " +
                       std::to_string(frame.rows) + ")");
    CV_Assert(m.opt.dark->type() == CV_64FC1);
    p.dark = *m.opt.dark;
  }
  p.frame = frame;
  p.tiles_x = frame.cols / S;
  p.tiles = p.tiles_x * (frame.rows / S);
  p.workers = std::min<int>(int(m.workers.size()), p.tiles);
  ++m.frames;
  return p;
}

// Worker wi's share of a frame: tiles wi, wi + nw, wi + 2 nw, ..., two per
// transform. The share depends only on wi and the frame's size, so every
// tile lands in the same worker's sums whichever way the frames arrive.
void FrontEnd::transform_share(int wi, const Prepared& p) {
  Impl& m = *impl_;
  Worker& w = *m.workers[wi];
  const int S = m.S, nw = p.workers;
  auto load = [&](int k, int part) {
    p.load_tile(p.frame, p.dark, (k / p.tiles_x) * S, (k % p.tiles_x) * S, S, w.pair, part);
  };
  for (int k = wi; k < p.tiles; k += 2 * nw) {
    load(k, 0);
    const bool second = k + nw < p.tiles;
    if (second) load(k + nw, 1);
    else
      for (size_t i = 0; i < w.n; ++i) w.pair[i][1] = 0.0;
    m.accumulate(w, second ? 2 : 1);
  }
}

void FrontEnd::add_frame(const cv::Mat& frame, const std::string& what) {
  const Prepared p = prepare(frame, what);
  std::vector<std::thread> pool;
  for (int wi = 1; wi < p.workers; ++wi) pool.emplace_back([&, wi] { transform_share(wi, p); });
  transform_share(0, p);
  for (auto& t : pool) t.join();
}

namespace {
// The hand-over between the reading thread and the workers of add_frames:
// frames are published into a ring of slots in order; a slot is reused once
// every worker is done with the frame in it.
struct FrameRing {
  static constexpr size_t kSlots = 2;
  std::mutex mutex;
  std::condition_variable changed;
  size_t published = 0;              // frames 0..published-1 are in their slots
  std::vector<size_t> done;          // per worker: frames it has finished
  std::exception_ptr error;          // the first error: everyone leaves

  size_t all_done() const { return done.empty() ? 0 : *std::min_element(done.begin(), done.end()); }
  void fail(std::exception_ptr e) {
    std::lock_guard<std::mutex> lock(mutex);
    if (!error) error = e;
    changed.notify_all();
  }
};
}  // namespace

void FrontEnd::add_frames(size_t count, const FrameReader& read, const std::function<std::string(size_t)>& name) {
  if (count == 0) return;
  // The calling thread reads (decodes) frame i + 1 into one of two buffers
  // while the workers transform frame i from the other; memory stays at two
  // frames whatever the count, and a reader that reuses its buffer
  // (FrameSource::read_native) allocates nothing per frame (a third buffer
  // measured no faster: each fresh 24 MB buffer costs ~6 ms of page faults
  // in a short run). Unlike add_frame, the workers do not wait for each
  // other at the end of a frame: on two cores the reading thread takes its
  // time from one worker at a time, and with a wait at every frame the
  // other would idle that long too (200-frame BigTIFF at S = 448: 44.8-54.2
  // -> 56.6-65.3 frames/s, docs/frames.md). Each worker still takes the same
  // tiles of every frame in the same order, so the sums are add_frame's bit
  // for bit.
  FrameRing ring;
  cv::Mat buffers[FrameRing::kSlots];
  Prepared slots[FrameRing::kSlots];
  Progress progress("front end", long(count), "frames");
  std::vector<std::thread> workers;
  auto work = [&](int wi) {
    try {
      for (size_t i = 0; i < count; ++i) {
        const Prepared* p;
        {
          std::unique_lock<std::mutex> lock(ring.mutex);
          ring.changed.wait(lock, [&] { return ring.error || ring.published > i; });
          if (ring.error) return;
          p = &slots[i % FrameRing::kSlots];
        }
        transform_share(wi, *p);
        std::lock_guard<std::mutex> lock(ring.mutex);
        ring.done[size_t(wi)] = i + 1;
        ring.changed.notify_all();
      }
    } catch (...) {
      ring.fail(std::current_exception());
    }
  };
  try {
    for (size_t i = 0; i < count; ++i) {
      {
        // The slot of frame i held frame i - kSlots: wait until it is done.
        std::unique_lock<std::mutex> lock(ring.mutex);
        ring.changed.wait(lock, [&] { return ring.error || ring.all_done() + FrameRing::kSlots > i; });
        if (ring.error) break;
        progress.update(long(ring.all_done()));
      }
      const size_t slot = i % FrameRing::kSlots;
      Prepared p = prepare(read(i, buffers[slot]), name(i));
      std::lock_guard<std::mutex> lock(ring.mutex);
      slots[slot] = std::move(p);
      ring.published = i + 1;
      if (i == 0) {  // the first frame fixes how many workers there are
        ring.done.assign(size_t(slots[0].workers), 0);
        for (int wi = 0; wi < slots[0].workers; ++wi) workers.emplace_back(work, wi);
      }
      ring.changed.notify_all();
    }
  } catch (...) {
    ring.fail(std::current_exception());
  }
  {
    std::unique_lock<std::mutex> lock(ring.mutex);
    while (!ring.error && ring.all_done() < count) {
      ring.changed.wait(lock);
      progress.update(long(ring.all_done()));
    }
  }
  for (auto& t : workers) t.join();
  if (ring.error) std::rethrow_exception(ring.error);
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
