// iic_bench: speed of the hot paths, medians over repeats (these machines
// are noisy; compare only figures from one run). Usage:
//   iic_bench frontend [--frames 20] [--rows 3000 --cols 4000 --subimage 449] [--type f64|u16]
//     [--distinct K]  (K different frames in turn; 1: the same frame each time)
//     [--whole-pass]  (one timed pass from a fresh front end, as iic autocorr times a file)
//   iic_bench write-frames --out PATH [--frames 8] [--rows 3000 --cols 4000] [--folder]
//     (16-bit frames of 12-bit uniform noise, seeded by frame: one TIFF stack,
//     BigTIFF past 4 GB, or a folder of single-page TIFFs; bench/frontend_disk.py)
//   iic_bench read-frames PATH   (decoding alone: every frame into a reused buffer)
//   iic_bench hio [--size 64] [--iters 300]
//   iic_bench dip [--size 64] [--iters 200] [--kernels both|iic|torch] [--pairs 2] [--profile TRACE.json] [--torus 1]
//     (both: the two U-Net kernel sets alternately, side by side)
//   iic_bench fma-peak   (one core's float32 peak: independent fused multiply-adds,
//     AVX-512 where the CPU has it, else AVX2; against bench/dnnl_flops.py's rates)
#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#define IIC_X86 1
#endif

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include "io/image_io.h"
#include "io/tiff_stack.h"
#include "physics/autocorr.h"
#include "physics/fftw_plan.h"
#include "physics/frontend.h"
#include "physics/glyphs.h"
#include "bench/profile_scope.h"
#include "recon/dip.h"
#include "recon/hio.h"

using namespace iic;
using clk = std::chrono::steady_clock;

namespace {

// The value after `name` among the subcommand's arguments, or `fallback`.
const char* arg_string(int argc, char** argv, const char* name, const char* fallback) {
  for (int i = 2; i + 1 < argc; ++i)
    if (!std::strcmp(argv[i], name)) return argv[i + 1];
  return fallback;
}

bool has_flag(int argc, char** argv, const char* name) {
  for (int i = 2; i < argc; ++i)
    if (!std::strcmp(argv[i], name)) return true;
  return false;
}

int arg(int argc, char** argv, const char* name, int fallback) {
  const char* v = arg_string(argc, argv, name, nullptr);
  return v ? std::atoi(v) : fallback;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() / 2];
}

int frontend(int argc, char** argv) {
  const int rows = arg(argc, argv, "--rows", 3000), cols = arg(argc, argv, "--cols", 4000);
  const int S = arg(argc, argv, "--subimage", 449), frames = arg(argc, argv, "--frames", 20);
  const int threads = arg(argc, argv, "--threads", 0);
  const std::string type = arg_string(argc, argv, "--type", "f64");
  // --distinct K: K different frames in turn, so that a frame is not still
  // in the cache from the last transform (as frames from a camera are not).
  const int distinct = std::max(1, arg(argc, argv, "--distinct", 1));
  std::vector<cv::Mat> pool(distinct);
  for (auto& f : pool) {
    f.create(rows, cols, type == "u16" ? CV_16U : CV_64F);
    cv::randu(f, 0, 4095);
  }
  const cv::Mat& frame = pool[0];
  FrontEndOptions o;
  o.subimage = S;
  o.threads = threads;
  FrontEnd fe(o);
  if (has_flag(argc, argv, "--whole-pass")) {
    // What `iic autocorr` times: one pass over the frames from a fresh front
    // end (its first frame and first-touch of every buffer included), the
    // frames handed over by add_frames as from a file, but from memory.
    const auto a = clk::now();
    FrameRows in_memory;
    in_memory.size = [&](size_t i) { return pool[i % pool.size()].size(); };
    in_memory.read = [&](size_t i, int row0, int n, cv::Mat&) { return pool[i % pool.size()].rowRange(row0, row0 + n); };
    in_memory.name = [](size_t i) { return "frame " + std::to_string(i); };
    fe.add_frames(size_t(frames), in_memory);
    const double s = std::chrono::duration<double>(clk::now() - a).count() / frames;
    std::printf("frontend %dx%d %s x%d S=%d, whole pass of %d frames from a fresh start: %.4f s/frame = %.2f frames/s\n",
                cols, rows, type.c_str(), distinct, S, frames, s, 1.0 / s);
    return 0;
  }
  fe.add_frame(frame);  // warm-up (plans, pages)
  std::vector<double> t;
  for (int k = 0; k < frames; ++k) {
    const auto a = clk::now();
    fe.add_frame(pool[size_t(k) % pool.size()]);
    t.push_back(std::chrono::duration<double>(clk::now() - a).count());
  }
  const double m = median(t);
  std::printf("frontend %dx%d %s x%d S=%d (%d sub-images/frame), threads=%d: median %.4f s/frame = %.2f frames/s\n", cols,
              rows, type.c_str(), distinct, S, (rows / S) * (cols / S), threads ? threads : int(std::thread::hardware_concurrency()), m, 1.0 / m);
  return 0;
}

cv::Mat noise_frame(int rows, int cols, size_t k) {
  cv::Mat f(rows, cols, CV_16U);
  cv::RNG rng(1000 + k);
  rng.fill(f, cv::RNG::UNIFORM, 0, 4096);
  return f;
}

int read_frames(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: iic_bench read-frames PATH\n");
    return 2;
  }
  const FrameSource src({argv[2]});
  cv::Mat buffer;
  const auto a = clk::now();
  double sum = 0;  // touch a pixel per frame so nothing is optimised away
  for (size_t i = 0; i < src.size(); ++i) sum += double(src.read_native(i, buffer).at<uint16_t>(0, 0));
  const double s = std::chrono::duration<double>(clk::now() - a).count();
  std::printf("read %zu frames in %.3f s = %.2f frames/s (checksum %.0f)\n", src.size(), s, src.size() / s, sum);
  return 0;
}

int write_frames(int argc, char** argv) {
  const int rows = arg(argc, argv, "--rows", 3000), cols = arg(argc, argv, "--cols", 4000);
  const int frames = arg(argc, argv, "--frames", 8);
  const std::string out = arg_string(argc, argv, "--out", "");
  const bool folder = has_flag(argc, argv, "--folder");
  if (out.empty() || frames < 1) {
    std::fprintf(stderr, "usage: iic_bench write-frames --out PATH [--frames 8] [--rows R --cols C] [--folder]\n");
    return 2;
  }
  if (folder) {
    std::filesystem::create_directories(out);
    for (int k = 0; k < frames; ++k) {
      char name[32];
      std::snprintf(name, sizeof name, "/frame%d.tif", k);
      write_tiff_pages(out + name, 1, [&](size_t) { return noise_frame(rows, cols, size_t(k)); });
    }
  } else {
    write_tiff_pages(out, size_t(frames), [&](size_t k) { return noise_frame(rows, cols, k); });
  }
  std::printf("wrote %d frames of %d x %d, 16-bit, to %s\n", frames, cols, rows, out.c_str());
  return 0;
}

int hio(int argc, char** argv) {
  const int N = arg(argc, argv, "--size", 64), iters = arg(argc, argv, "--iters", 300);
  const cv::Mat ac = autocorrelation(render_glyph("latin-F", N));
  HioOptions o;
  o.iterations = iters, o.er_iterations = 0, o.starts = 1;
  solve_hio(ac, o);  // warm-up (and wisdom)
  const HioSummary s = solve_hio(ac, o);
  std::vector<double> dt;
  for (size_t i = 1; i < s.records.size(); ++i) dt.push_back(s.records[i].seconds - s.records[i - 1].seconds);
  const double m = median(dt), mean = s.seconds / s.iterations;
  std::printf("hio N=%d (grid %d): one start: median %.3f ms/iteration = %.0f iterations/s; mean %.3f ms with the trace's data error every %d\n",
              N, next_fast_size(2 * N), 1e3 * m, 1.0 / m, 1e3 * mean, o.trace_every);
  // The default solve: 4 starts, run side by side on all cores.
  o.starts = 4;
  std::vector<double> per_it;
  for (int k = 0; k < 5; ++k) {
    const HioSummary p = solve_hio(ac, o);
    per_it.push_back(p.seconds / p.iterations);
  }
  std::printf("hio N=%d: 4 starts on %u threads: median %.3f ms per iteration (wall / iterations over 5 solves) = %.0f iterations/s\n",
              N, std::thread::hardware_concurrency(), 1e3 * median(per_it), 1.0 / median(per_it));
  return 0;
}

int dip(int argc, char** argv) {
  const int N = arg(argc, argv, "--size", 64), iters = arg(argc, argv, "--iters", 200);
  const int threads = arg(argc, argv, "--threads", int(std::thread::hardware_concurrency()));
  const int pairs = arg(argc, argv, "--pairs", 2);
  const std::string which = arg_string(argc, argv, "--kernels", "both");
  std::vector<std::string> kernel_sets = {which};
  if (which == "both") kernel_sets = {"iic", "torch"};
  // --profile FILE: one run of the first kernel set under LibTorch's
  // profiler (a Chrome trace; bench/profile_report.py FILE ITERS sums it
  // by part); its step time is the profiler's, the run without it follows.
  const std::string profile = arg_string(argc, argv, "--profile", "");
  const bool torus = arg(argc, argv, "--torus", 0) != 0;  // --torus 1: dip.torus
  const cv::Mat ac = autocorrelation(render_glyph("latin-F", N));
  if (!profile.empty()) {
    DipOptions o;
    o.iterations = iters, o.threads = threads, o.kernels = kernel_sets.front(), o.ensemble = 1;
    o.polish_iterations = 0, o.patience = 0;  // the steps only
    o.torus = torus;
    solve_dip(ac, o);  // warm-up: plans, allocator
    const auto scope = bench::start_profile(profile);
    solve_dip(ac, o);
  }
  for (int p = 0; p < (which == "both" ? pairs : 1); ++p)
    for (const std::string& kernels : kernel_sets) {
      DipOptions o;
      o.iterations = iters;
      o.threads = threads;
      o.kernels = kernels;
      o.ensemble = 1;  // one run's steps (an ensemble repeats them)
      o.torus = torus;
      o.validate(ac.rows);
      const DipSummary s = solve_dip(ac, o);
      std::vector<double> dt;
      for (size_t i = 1; i < s.records.size(); ++i) dt.push_back(s.records[i].seconds - s.records[i - 1].seconds);
      std::printf("dip N=%d threads=%d kernels=%s: median %.2f ms/iteration over %d iterations (1500 iterations: %.1f s)\n",
                  N, torch_threads(), kernels.c_str(), 1e3 * median(dt), iters, 1500 * median(dt));
      std::fflush(stdout);
    }
  return 0;
}

// Each runs twelve independent chains of fused multiply-adds (more chains
// than the FMA units' latency x throughput, so the loop runs at the units'
// peak) and returns the float32 operations done; each is compiled for its
// instruction set alone (no global flags).
#ifdef IIC_X86
constexpr long kFmaRounds = 20000000;
volatile float fma_sink;  // the chains' results go here, so the loops are kept
__attribute__((target("avx512f"))) double fma_chains_avx512() {
  __m512 a[12];
  const __m512 b = _mm512_set1_ps(1.0000001f), c = _mm512_set1_ps(1e-7f);
  for (int i = 0; i < 12; ++i) a[i] = _mm512_set1_ps(float(i));
  for (long k = 0; k < kFmaRounds; ++k)
    for (int i = 0; i < 12; ++i) a[i] = _mm512_fmadd_ps(a[i], b, c);
  alignas(64) float lanes[16];
  for (int i = 0; i < 12; ++i) {
    _mm512_store_ps(lanes, a[i]);
    fma_sink = fma_sink + lanes[0];
  }
  return 12.0 * kFmaRounds * 16 * 2;
}
__attribute__((target("avx2,fma"))) double fma_chains_avx2() {
  __m256 a[12];
  const __m256 b = _mm256_set1_ps(1.0000001f), c = _mm256_set1_ps(1e-7f);
  for (int i = 0; i < 12; ++i) a[i] = _mm256_set1_ps(float(i));
  for (long k = 0; k < kFmaRounds; ++k)
    for (int i = 0; i < 12; ++i) a[i] = _mm256_fmadd_ps(a[i], b, c);
  alignas(32) float lanes[8];
  for (int i = 0; i < 12; ++i) {
    _mm256_store_ps(lanes, a[i]);
    fma_sink = fma_sink + lanes[0];
  }
  return 12.0 * kFmaRounds * 8 * 2;
}

int fma_peak() {
  const bool avx512 = __builtin_cpu_supports("avx512f");
  if (!avx512 && !(__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma"))) {
    std::fprintf(stderr, "fma-peak: this CPU has neither AVX-512 nor AVX2 with FMA\n");
    return 2;
  }
  std::vector<double> gflops;
  for (int r = 0; r < 5; ++r) {
    const auto t0 = clk::now();
    const double flop = avx512 ? fma_chains_avx512() : fma_chains_avx2();
    gflops.push_back(flop / std::chrono::duration<double>(clk::now() - t0).count() / 1e9);
  }
  std::printf("fma-peak (%s, one thread): median %.1f GFLOPS float32 (%.1f-%.1f over 5 runs)\n",
              avx512 ? "AVX-512" : "AVX2", median(gflops), *std::min_element(gflops.begin(), gflops.end()),
              *std::max_element(gflops.begin(), gflops.end()));
  return 0;
}
#else
int fma_peak() {
  std::fprintf(stderr, "fma-peak: written for x86 (AVX-512 or AVX2); not available on this architecture\n");
  return 2;
}
#endif

}  // namespace

int main(int argc, char** argv) {
  const std::string what = argc > 1 ? argv[1] : "";
  if (what == "frontend") return frontend(argc, argv);
  if (what == "write-frames") return write_frames(argc, argv);
  if (what == "read-frames") return read_frames(argc, argv);
  if (what == "hio") return hio(argc, argv);
  if (what == "dip") return dip(argc, argv);
  if (what == "fma-peak") return fma_peak();
  std::fprintf(stderr, "usage: iic_bench frontend|write-frames|read-frames|hio|dip|fma-peak [--size N] [--iters K] [--frames F] [--threads T]\n");
  return 2;
}
