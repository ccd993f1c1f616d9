#pragma once
// A small layer over FFTW (double precision), after FINUFFT's wrapper:
// handles are non-copyable and created under one process-wide mutex because
// FFTW's planner is not thread-safe (executing a plan on new arrays is, so
// one plan serves many threads). Plans are cached per problem for the life
// of the process, so the same transform always runs the same algorithm.
#include <fftw3.h>

#include <cstddef>
#include <memory>
#include <string>

namespace iic {

// fftw_malloc'd storage, so new-array execution keeps the planner's alignment.
template <typename T>
class FftwBuffer {
 public:
  explicit FftwBuffer(size_t n) : n_(n), p_(static_cast<T*>(fftw_malloc(sizeof(T) * (n ? n : 1)))) {
    if (!p_) throw std::bad_alloc();
  }
  ~FftwBuffer() { fftw_free(p_); }
  FftwBuffer(const FftwBuffer&) = delete;
  FftwBuffer& operator=(const FftwBuffer&) = delete;
  FftwBuffer(FftwBuffer&& o) noexcept : n_(o.n_), p_(o.p_) { o.p_ = nullptr; o.n_ = 0; }
  T* data() { return p_; }
  const T* data() const { return p_; }
  size_t size() const { return n_; }
  T& operator[](size_t i) { return p_[i]; }
  const T& operator[](size_t i) const { return p_[i]; }

 private:
  size_t n_;
  T* p_;
};

using RealBuffer = FftwBuffer<double>;
using ComplexBuffer = FftwBuffer<fftw_complex>;

// 2-D transforms on row-major rows x cols arrays. r2c writes rows x (cols/2+1)
// complex values; c2r reads them (and, as FFTW does, may overwrite its input).
// Transforms are unnormalised.
class FftPlan2D {
 public:
  enum class Kind { kR2C, kC2R, kForwardC2C, kBackwardC2C };
  // `flags` FFTW_ESTIMATE plans at once. With FFTW_MEASURE or FFTW_PATIENT
  // and `use_wisdom`, the wisdom file (fftw_wisdom_path()) is read first and
  // written after planning: the measuring is paid once per machine, and every
  // later run gets the same plan, hence the same result to the last bit.
  FftPlan2D(Kind kind, int rows, int cols, unsigned flags = FFTW_ESTIMATE, bool use_wisdom = false);
  ~FftPlan2D();
  FftPlan2D(const FftPlan2D&) = delete;
  FftPlan2D& operator=(const FftPlan2D&) = delete;

  void r2c(double* in, fftw_complex* out) const;
  void c2r(fftw_complex* in, double* out) const;
  void c2c(fftw_complex* in, fftw_complex* out) const;

  int rows() const { return rows_; }
  int cols() const { return cols_; }
  int half_cols() const { return cols_ / 2 + 1; }

 private:
  Kind kind_;
  int rows_, cols_;
  fftw_plan plan_ = nullptr;
};

// True when $IIC_FFTW_PLANNER is "estimate": every plan is then made with
// FFTW_ESTIMATE and no wisdom is read or written, so the plans, and hence
// chaotic solvers' results, depend only on the FFTW build and the CPU's
// instruction set, not on what one machine measured (the test suite runs so).
bool fftw_estimate_forced();

// $IIC_FFTW_WISDOM, else $XDG_CACHE_HOME/iic/fftw-wisdom, else
// ~/.cache/iic/fftw-wisdom ("" if none can be made).
std::string fftw_wisdom_path();

// Smallest n >= min_n of the form 2^a 3^b 5^c 7^d (fast FFT sizes).
int next_fast_size(int min_n);

}  // namespace iic
