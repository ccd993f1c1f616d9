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
// Two arrays of n T's in one block of whole huge pages (cheap first touches),
// zero-filled; the second starts on a 64-byte boundary, FFTW's SIMD
// alignment (the block itself is aligned to 2 MiB).
template <typename T>
class ArrayPair {
 public:
  explicit ArrayPair(size_t n) : stride_((n * sizeof(T) + 63) / 64 * 64), memory_(2 * stride_) {}
  T* first() const { return static_cast<T*>(memory_.data()); }
  T* second() const { return reinterpret_cast<T*>(static_cast<char*>(memory_.data()) + stride_); }

 private:
  size_t stride_;
  HugePageBlock memory_;
};

// Tiles go through the transform two at a time, packed as z = a + i b into
// one complex transform: with Z = F(z), |F a|^2 + |F b|^2 =
// (|Z(k)|^2 + |Z(-k)|^2) / 2, so summing |Z|^2 over pairs and symmetrising
// once at the end gives the sum of the tiles' power spectra. At S = 449
// (prime) FFTW's complex transform of a pair costs about what its real
// transform of one tile does, so this halves the work. A tile without a
// partner is paired with zeros, which the same identity covers exactly.
//
// A worker thread's scratch: the pair z (input) and its transform Z.
struct Scratch {
  explicit Scratch(size_t n) : arrays(n) {}
  ArrayPair<fftw_complex> arrays;
  fftw_complex* pair() const { return arrays.first(); }
  fftw_complex* spec() const { return arrays.second(); }
};

// The sums of one lane: the pairs g with g mod lanes == l, in order of g.
// Which thread transforms a pair does not matter: every pair goes to its
// lane's sums in the same order, so the estimate does not depend on how the
// threads were scheduled. Each worker owns a lane and takes its pairs, so
// the sums mostly stay in its core's cache; a worker that is ahead takes
// the next pair of the lane furthest behind.
struct Lane {
  explicit Lane(size_t n) : arrays(n) {}
  ArrayPair<double> arrays;
  double* sum_i() const { return arrays.first(); }   // sum of the tiles
  double* sum_p() const { return arrays.second(); }  // sum over pairs of |F(a + i b)|^2, full S x S spectrum
  long count = 0;                                    // tiles (not pairs)
};

}  // namespace

struct FrontEnd::Impl {
  FrontEndOptions opt;
  int S;
  FftPlan2D plan;
  int threads;
  std::vector<std::unique_ptr<Scratch>> scratch;  // per thread
  std::vector<std::unique_ptr<Lane>> lanes;
  long pairs = 0;  // pairs summed so far, all calls together: pair g of the next call is pair pairs + g of the run
  int frame_rows = -1, frame_cols = -1;
  long frames = 0;

  Impl(FrontEndOptions o)
      : opt(std::move(o)),
        S(opt.subimage),
        plan(FftPlan2D::Kind::kForwardC2C, opt.subimage, opt.subimage,
             opt.fft_plan == "patient" ? FFTW_PATIENT : FFTW_ESTIMATE, opt.fft_plan == "patient"),
        threads(opt.threads > 0 ? opt.threads : int(std::max(1u, std::thread::hardware_concurrency()))) {
    const size_t n = size_t(S) * S;
    for (int k = 0; k < threads; ++k) scratch.push_back(std::make_unique<Scratch>(n));
    for (int k = 0; k < threads; ++k) lanes.push_back(std::make_unique<Lane>(n));
  }

  // Transforms the pair in s.pair() into s.spec() (the input is kept: an
  // out-of-place complex FFTW plan preserves it).
  void transform(const Scratch& s) { plan.c2c(s.pair(), s.spec()); }
  // Adds the transformed pair (`tiles` = 1 or 2 of them) to `lane`.
  void add(const Scratch& s, Lane& lane, int tiles) const {
    const size_t n = size_t(S) * S;
    const fftw_complex* z = s.pair();
    const fftw_complex* Z = s.spec();
    double *sum_i = lane.sum_i(), *sum_p = lane.sum_p();
    for (size_t i = 0; i < n; ++i) sum_i[i] += z[i][0] + z[i][1];
    for (size_t i = 0; i < n; ++i) sum_p[i] += Z[i][0] * Z[i][0] + Z[i][1] * Z[i][1];
    lane.count += tiles;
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
  for (const auto& l : impl_->lanes) n += l->count;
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

// Where a frame's tiles are (row-major, tiles_x to a row of S pixel rows),
// and how they pair up (tiles 2j and 2j + 1 are pair j).
struct FrontEnd::Layout {
  int tiles_x = 0, tiles_y = 0, tiles = 0, pairs = 0;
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
  l.pairs = (l.tiles + 1) / 2;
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
  checked_loader(frame, what);  // a wrong pixel type fails before the frame is counted
  FrameRows view;
  view.size = [&](size_t) { return frame.size(); };
  view.read = [&](size_t, int row0, int rows, cv::Mat&) { return frame.rowRange(row0, row0 + rows); };
  view.name = [&](size_t) { return what; };
  add_frames(1, view);
}

namespace {
// The hand-over between the reading thread and the workers of add_frames.
// Bands, one row of tiles of one frame (band frame x tiles_y + row), are
// published into a ring of slots in order; a worker takes a pair of tiles
// whose bands are in (the next of its own lane, or of the lane furthest
// behind), transforms it, and adds it to the lane's sums once the lane's
// pair before it is added; a slot is refilled once every pair on the band in
// it is summed.
struct BandRing {
  std::mutex mutex;
  std::condition_variable changed;
  size_t published = 0;          // bands 0..published-1 are in their slots
  size_t frames = 0;             // frames to transform: the count, or fewer after an interrupt
  // Pair g of this call is pair done + g of the run, in lane (done + g) mod
  // lanes: lane v's pairs of this call are first(v), first(v) + lanes, ...;
  // the first taken[v] of them have gone to workers, the first added[v] are summed.
  size_t done = 0;
  std::vector<size_t> taken, added;  // per lane; empty until the first frame's layout
  std::exception_ptr error;          // the first error: everyone leaves

  size_t lanes() const { return taken.size(); }
  size_t first(size_t v) const { return (v + lanes() - done % lanes()) % lanes(); }
  size_t next_taken(size_t v) const { return first(v) + taken[v] * lanes(); }
  size_t next_added(size_t v) const { return first(v) + added[v] * lanes(); }
  size_t furthest_behind() const {  // the lane whose next pair to take comes first
    size_t b = 0;
    for (size_t v = 1; v < lanes(); ++v)
      if (next_taken(v) < next_taken(b)) b = v;
    return b;
  }
  // Every pair before this one is summed.
  size_t summed() const {
    size_t g = SIZE_MAX;
    for (size_t v = 0; v < lanes(); ++v) g = std::min(g, next_added(v));
    return g;
  }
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

// How far a worker's own lane may run ahead of the lane furthest behind, in
// rounds of one pair per lane, before it takes that lane's pairs instead: a
// little slack (a pair is about a millisecond at S = 448), so that a worker
// whose core the reader took for a band's read is helped, and otherwise
// every lane stays with its worker.
constexpr size_t kRoundsAhead = 2;

// Slots in the ring: the bands that pairs being transformed can span (about
// kRoundsAhead rounds of pairs, from anywhere in a row of tiles), the band
// being read and one more, so that the reader runs ahead of the workers.
// Workers take only pairs whose bands are in, so the pairs on the oldest
// band are always summed without the reader's next band (no deadlock).
size_t ring_slots(int tiles_x, int lanes) {
  const int tiles = 2 * int(kRoundsAhead) * lanes;
  return size_t((tiles - 1 + tiles_x - 1) / tiles_x + 1) + 2;
}
}  // namespace

void FrontEnd::add_frames(size_t count, const FrameRows& frames) {
  if (count == 0) return;
  // Bands rather than whole frames: a run touches a few bands of fresh
  // memory instead of two whole frames (a 24 MB frame took 36-53 ms to read
  // into fresh memory, 2-10 ms into a used buffer), the first tiles are
  // transformed while the rest of the first frame is still being read, and
  // a band just read is still in cache when its tiles are loaded
  // (docs/frames.md). Fixed shares with help: each worker takes the pairs
  // of its own lane, and the next pair of the lane furthest behind once it
  // is kRoundsAhead rounds ahead of it. On two cores the reading thread
  // takes its time from one worker at a time, and with fixed shares alone
  // that worker fell behind by all of it (8 frames at S = 448: one worker
  // 16.3 ms a frame, the other 12.9); the workers do not wait for each
  // other at the end of a frame either. Every pair goes to its lane's sums
  // in order, so the sums are add_frame's bit for bit.
  Impl& m = *impl_;
  const int S = m.S;
  const size_t lanes = m.lanes.size();
  BandRing ring;
  std::vector<BandSlot> slots;
  Layout l;
  size_t bands = 0, pairs = 0;  // per frame
  // Pair g of this call: frame g / pairs, tiles 2j and 2j + 1 (j = g % pairs,
  // the second only if there is one), on bands first_band(g)..last_band(g).
  auto first_band = [&](size_t g) { return g / pairs * bands + size_t(2 * (g % pairs)) / size_t(l.tiles_x); };
  auto last_band = [&](size_t g) {
    return g / pairs * bands + std::min(size_t(2 * (g % pairs) + 1), size_t(l.tiles - 1)) / size_t(l.tiles_x);
  };
  Progress progress("front end", long(count), "frames");
  auto wait = [&](std::unique_lock<std::mutex>& lock, auto ready) {
    ring.changed.wait(lock, [&] { return ring.error || ready(); });
    if (ring.error) throw Abandoned{};
  };
  // Worker wi's next pair: the next of its own lane, unless that lane is
  // kRoundsAhead rounds ahead of the lane furthest behind and nobody is
  // working on that one (a pair taken from a lane in use would wait for it
  // to be summed), whose next it then takes; the next of the lane furthest
  // behind, too, where its own has none left. Only pairs whose bands are in.
  // Returns the lane, or lanes where every pair is taken; waits while none
  // is in.
  auto take = [&](std::unique_lock<std::mutex>& lock, size_t own) {
    for (;;) {
      if (ring.error) throw Abandoned{};
      const size_t total = ring.frames * pairs, behind = ring.furthest_behind();
      const size_t mine = ring.next_taken(own), theirs = ring.next_taken(behind);
      if (theirs >= total) return lanes;
      auto in = [&](size_t g) { return g < total && ring.published > last_band(g); };
      const bool idle = ring.taken[behind] == ring.added[behind];
      if (in(theirs) && idle && mine >= theirs + kRoundsAhead * lanes) return behind;
      if (in(mine)) return own;
      if (in(theirs) && mine >= total) return behind;
      ring.changed.wait(lock);
    }
  };
  auto work = [&](int wi) {
    const Scratch& s = *m.scratch[size_t(wi)];
    const size_t own = size_t(wi);  // worker wi's lane, in every call
    try {
      for (;;) {
        size_t v, g;
        {
          std::unique_lock<std::mutex> lock(ring.mutex);
          v = take(lock, own);
          if (v == lanes) return;
          g = ring.next_taken(v);
          ++ring.taken[v];
        }
        const int k = int(2 * (g % pairs));
        const bool second = k + 1 < l.tiles;
        for (int part = 0; part < 1 + second; ++part) {
          const int tile = k + part;
          const BandSlot& b = slots[(g / pairs * bands + size_t(tile / l.tiles_x)) % slots.size()];
          b.load(b.rows, b.dark, 0, (tile % l.tiles_x) * S, S, s.pair(), part);
        }
        if (!second)
          for (size_t i = 0; i < size_t(S) * S; ++i) s.pair()[i][1] = 0.0;
        m.transform(s);
        {
          std::unique_lock<std::mutex> lock(ring.mutex);
          wait(lock, [&] { return ring.next_added(v) == g; });  // the lane's pairs in order
        }
        m.add(s, *m.lanes[v], second ? 2 : 1);
        std::lock_guard<std::mutex> lock(ring.mutex);
        ++ring.added[v];
        ring.changed.notify_all();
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
      // The slot of band q held band q - slots: wait until every pair on it is summed.
      std::unique_lock<std::mutex> lock(ring.mutex);
      wait(lock, [&] { return first_band(ring.summed()) + slots.size() > q; });
      progress.update(long(ring.summed() / pairs));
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
        pairs = size_t(l.pairs);
        slots.resize(ring_slots(l.tiles_x, int(lanes)));
        ring.done = size_t(m.pairs);
        ring.taken.assign(lanes, 0);
        ring.added.assign(lanes, 0);
        const size_t threads = std::min(size_t(m.threads), pairs * count);
        for (size_t wi = 0; wi < threads; ++wi) workers.emplace_back(work, int(wi));
      }
      for (int b = 0; b < l.tiles_y; ++b) read_band(i, b, what);
    }
  } catch (const Abandoned&) {
  } catch (...) {
    ring.fail(std::current_exception());
  }
  {
    std::unique_lock<std::mutex> lock(ring.mutex);
    while (!ring.error && !ring.taken.empty() && ring.summed() < ring.frames * pairs) {
      ring.changed.wait(lock);
      progress.update(long(ring.summed() / pairs));
    }
  }
  for (auto& t : workers) t.join();
  if (!ring.taken.empty()) m.pairs += long(std::min(ring.summed(), ring.frames * pairs));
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
  for (const auto& lane : m.lanes) {
    for (size_t i = 0; i < mean_i.size(); ++i) mean_i[i] += lane->sum_i()[i];
    for (size_t i = 0; i < pair_p.size(); ++i) pair_p[i] += lane->sum_p()[i];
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
