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
#include "io/image_io.h"
#include "io/interrupt.h"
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

  // Worker wi's share of a frame of `tiles` tiles among nw workers: tiles
  // wi, wi + nw, wi + 2 nw, ..., two per transform (k with k + nw). The
  // share depends only on wi and the frame's size, so every tile lands in
  // the same worker's sums whichever way the frames arrive. `load(k, part)`
  // puts tile k into half `part` of the pair; `need(k)` comes first with the
  // last tile the pair loads, `past(k)` after it with the first tile the
  // worker will load next (or `tiles`).
  template <class Need, class Load, class Past>
  void transform_share(int wi, int nw, int tiles, Need need, Load load, Past past) {
    Worker& w = *workers[size_t(wi)];
    for (int k = wi; k < tiles; k += 2 * nw) {
      const bool second = k + nw < tiles;
      need(second ? k + nw : k);
      load(w, k, 0);
      if (second) load(w, k + nw, 1);
      else
        for (size_t i = 0; i < w.n; ++i) w.pair[i][1] = 0.0;
      accumulate(w, second ? 2 : 1);
      past(std::min(k + 2 * nw, tiles));
    }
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

// Where a frame's tiles are (row-major, tiles_x to a row of S pixel rows)
// and how many workers share them.
struct FrontEnd::Layout {
  int tiles_x = 0, tiles_y = 0, tiles = 0, workers = 0;
};

void require_frame_fits(const FrontEndOptions& opt, cv::Size frame, const std::string& what) {
  const int S = opt.subimage;
  if (frame.height < S || frame.width < S)
    throw InputError(what + ": " + std::to_string(frame.width) + " x " + std::to_string(frame.height) +
                     " px is smaller than one " + std::to_string(S) + " x " + std::to_string(S) + " sub-image");
  if (opt.dark && opt.dark->size() != frame)
    throw InputError("dark frame: " + std::to_string(opt.dark->cols) + " x " + std::to_string(opt.dark->rows) +
                     " px does not match " + what + " (" + std::to_string(frame.width) + " x " +
                     std::to_string(frame.height) + ")");
}

FrontEnd::Layout FrontEnd::layout(cv::Size frame, const std::string& what) {
  Impl& m = *impl_;
  const int S = m.S;
  if (m.frame_rows >= 0 && (frame.height != m.frame_rows || frame.width != m.frame_cols))
    throw InputError(what + ": " + std::to_string(frame.width) + " x " + std::to_string(frame.height) +
                     " px differs from the first frame's " + std::to_string(m.frame_cols) + " x " +
                     std::to_string(m.frame_rows) + " px; all frames must have one size");
  require_frame_fits(m.opt, frame, what);
  if (m.opt.dark) CV_Assert(m.opt.dark->type() == CV_64FC1);
  m.frame_rows = frame.height, m.frame_cols = frame.width;
  Layout l;
  l.tiles_x = frame.width / S;
  l.tiles_y = frame.height / S;
  l.tiles = l.tiles_x * l.tiles_y;
  l.workers = std::min<int>(int(m.workers.size()), l.tiles);
  ++m.frames;
  return l;
}

namespace {
TileLoader checked_loader(const cv::Mat& pixels, const std::string& what) {
  if (pixels.channels() != 1) throw InputError(what + ": expected one channel, got " + std::to_string(pixels.channels()));
  return tile_loader(pixels.depth(), what);
}
}  // namespace

void FrontEnd::add_frame(const cv::Mat& frame, const std::string& what) {
  Impl& m = *impl_;
  const TileLoader load_tile = checked_loader(frame, what);
  const Layout l = layout(frame.size(), what);
  const cv::Mat dark = m.opt.dark ? *m.opt.dark : cv::Mat();
  const int S = m.S;
  auto share = [&](int wi) {
    m.transform_share(
        wi, l.workers, l.tiles, [](int) {},
        [&](Worker& w, int k, int part) {
          load_tile(frame, dark, (k / l.tiles_x) * S, (k % l.tiles_x) * S, S, w.pair, part);
        },
        [](int) {});
  };
  std::vector<std::thread> pool;
  for (int wi = 1; wi < l.workers; ++wi) pool.emplace_back(share, wi);
  share(0);
  for (auto& t : pool) t.join();
}

namespace {
// The hand-over between the reading thread and the workers of add_frames.
// Bands, one row of tiles of one frame (band frame x tiles_y + row), are
// published into a ring of slots in order; a slot is refilled once every
// worker has moved past the band in it.
struct BandRing {
  std::mutex mutex;
  std::condition_variable changed;
  size_t published = 0;        // bands 0..published-1 are in their slots
  size_t frames = 0;           // frames to transform: the count, or fewer after an interrupt
  std::vector<size_t> next;    // per worker: the first band it may still read
  std::exception_ptr error;    // the first error: everyone leaves

  size_t all_past() const { return next.empty() ? 0 : *std::min_element(next.begin(), next.end()); }
  void fail(std::exception_ptr e) {
    std::lock_guard<std::mutex> lock(mutex);
    if (!error) error = e;
    changed.notify_all();
  }
};

struct BandSlot {
  cv::Mat buffer;           // the reader's, reused
  cv::Mat rows, dark;       // S rows of the frame (a view inside the buffer or the reader's memory) and of the dark frame
  TileLoader load = nullptr;
};

struct Abandoned {};  // a worker leaves: another thread failed, or the reading stopped

// Slots in the ring: a worker's pair (tiles k and k + nw) spans up to
// (tiles_x - 1 + nw) / tiles_x + 1 bands, all of which must fit beside the
// band being read; two more let the reader run ahead of the slowest worker.
size_t ring_slots(int tiles_x, int workers) { return size_t((tiles_x - 1 + workers) / tiles_x) + 3; }
}  // namespace

void FrontEnd::add_frames(size_t count, const FrameRows& frames) {
  if (count == 0) return;
  // Bands rather than whole frames: a run touches a few bands of fresh
  // memory instead of two whole frames (a 24 MB frame took 36-53 ms to read
  // into fresh memory, 2-10 ms into a used buffer), the first tiles are
  // transformed while the rest of the first frame is still being read, and
  // a band just read is still in cache when its tiles are loaded
  // (docs/frames.md). Unlike add_frame, the workers do not wait for each
  // other at the end of a frame: on two cores the reading thread takes its
  // time from one worker at a time, and with a wait at every frame the
  // other would idle that long too (200-frame BigTIFF at S = 448: 44.8-54.2
  // -> 56.6-65.3 frames/s). Each worker still takes the same tiles of every
  // frame in the same order, so the sums are add_frame's bit for bit.
  Impl& m = *impl_;
  const int S = m.S;
  BandRing ring;
  std::vector<BandSlot> slots;
  Layout l;
  size_t bands = 0;  // per frame
  Progress progress("front end", long(count), "frames");
  auto wait = [&](std::unique_lock<std::mutex>& lock, auto ready) {
    ring.changed.wait(lock, [&] { return ring.error || ready(); });
    if (ring.error) throw Abandoned{};
  };
  auto work = [&](int wi) {
    try {
      for (size_t i = 0; i < count; ++i) {
        const size_t first = i * bands;
        auto band_of = [&](int k) { return first + size_t(k / l.tiles_x); };
        m.transform_share(
            wi, l.workers, l.tiles,
            [&](int k) {
              std::unique_lock<std::mutex> lock(ring.mutex);
              wait(lock, [&] { return ring.published > band_of(k) || i >= ring.frames; });
              if (i >= ring.frames) throw Abandoned{};  // the reading stopped before this frame
            },
            [&](Worker& w, int k, int part) {
              const BandSlot& b = slots[band_of(k) % slots.size()];
              b.load(b.rows, b.dark, 0, (k % l.tiles_x) * S, S, w.pair, part);
            },
            [&](int k) {
              std::lock_guard<std::mutex> lock(ring.mutex);
              ring.next[size_t(wi)] = k < l.tiles ? band_of(k) : first + bands;
              ring.changed.notify_all();
            });
      }
    } catch (const Abandoned&) {
    } catch (...) {
      ring.fail(std::current_exception());
    }
  };
  std::vector<std::thread> workers;
  auto read_band = [&](size_t i, int b, const std::string& what) {
    const size_t q = i * bands + size_t(b);
    {
      // The slot of band q held band q - slots: wait until every worker is past it.
      std::unique_lock<std::mutex> lock(ring.mutex);
      wait(lock, [&] { return ring.all_past() + slots.size() > q; });
      progress.update(long(ring.all_past() / bands));
    }
    BandSlot& slot = slots[q % slots.size()];
    slot.rows = frames.read(i, b * S, S, slot.buffer);
    if (slot.rows.rows != S || slot.rows.cols != m.frame_cols)
      throw InputError(what + ": rows " + std::to_string(b * S) + "-" + std::to_string(b * S + S - 1) + " came as " +
                       std::to_string(slot.rows.cols) + " x " + std::to_string(slot.rows.rows) + " px; expected " +
                       std::to_string(m.frame_cols) + " x " + std::to_string(S));
    slot.load = checked_loader(slot.rows, what);
    slot.dark = m.opt.dark ? m.opt.dark->rowRange(b * S, b * S + S) : cv::Mat();
    std::lock_guard<std::mutex> lock(ring.mutex);
    ring.published = q + 1;
    ring.changed.notify_all();
  };
  ring.frames = count;
  try {
    for (size_t i = 0; i < count; ++i) {
      if (i > 0 && interrupted()) {  // Ctrl-C: the estimate from the frames read so far
        std::lock_guard<std::mutex> lock(ring.mutex);
        ring.frames = i;
        ring.changed.notify_all();
        break;
      }
      const std::string what = frames.name(i);
      const Layout frame = layout(frames.size(i), what);
      if (i == 0) {  // the first frame fixes the layout, and so the ring and the workers
        l = frame;
        bands = size_t(l.tiles_y);
        slots.resize(ring_slots(l.tiles_x, l.workers));
        ring.next.assign(size_t(l.workers), 0);
        for (int wi = 0; wi < l.workers; ++wi) workers.emplace_back(work, wi);
      }
      for (int b = 0; b < l.tiles_y; ++b) read_band(i, b, what);
    }
  } catch (const Abandoned&) {
  } catch (...) {
    ring.fail(std::current_exception());
  }
  {
    std::unique_lock<std::mutex> lock(ring.mutex);
    while (!ring.error && ring.all_past() < ring.frames * bands) {
      ring.changed.wait(lock);
      progress.update(long(ring.all_past() / bands));
    }
  }
  for (auto& t : workers) t.join();
  if (ring.error) std::rethrow_exception(ring.error);
}

FrameRows frame_rows(const FrameSource& src) {
  FrameRows f;
  f.size = [&src](size_t i) { return src.frame_size(i); };
  f.read = [&src](size_t i, int row0, int rows, cv::Mat& buffer) {
    cv::Mat band = src.read_rows(i, row0, rows, buffer);
    require_finite(band, src.name(i), row0);
    return band;
  };
  f.name = [&src](size_t i) { return src.name(i); };
  return f;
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
