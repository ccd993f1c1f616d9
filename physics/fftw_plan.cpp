#include "physics/fftw_plan.h"

#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <mutex>
#include <stdexcept>
#include <tuple>

#include "io/progress.h"

namespace iic {
namespace {
std::mutex& planner_mutex() {
  static std::mutex m;
  return m;
}

// The process-wide plans, destroyed at exit (a leak checker would otherwise
// report every plan once the map holding the pointers is gone).
struct PlanCache {
  std::map<std::tuple<int, int, int, unsigned>, fftw_plan> plans;
  PlanCache() = default;
  PlanCache(const PlanCache&) = delete;
  PlanCache& operator=(const PlanCache&) = delete;
  ~PlanCache() {
    std::lock_guard<std::mutex> lock(planner_mutex());
    for (auto& entry : plans) fftw_destroy_plan(entry.second);
  }
};
}  // namespace

bool fftw_estimate_forced() {
  const char* p = std::getenv("IIC_FFTW_PLANNER");
  return p && std::string(p) == "estimate";
}

std::string fftw_wisdom_path() {
  if (const char* p = std::getenv("IIC_FFTW_WISDOM")) return p;
  std::filesystem::path dir;
  if (const char* x = std::getenv("XDG_CACHE_HOME"); x && *x) dir = x;
  else if (const char* h = std::getenv("HOME"); h && *h) dir = std::filesystem::path(h) / ".cache";
  else return "";
  dir /= "iic";
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  return ec ? "" : (dir / "fftw-wisdom").string();
}

FftPlan2D::FftPlan2D(Kind kind, int rows, int cols, unsigned flags, bool use_wisdom)
    : kind_(kind), rows_(rows), cols_(cols) {
  if (rows <= 0 || cols <= 0) throw std::invalid_argument("FFT size must be positive");
  if (fftw_estimate_forced()) {
    flags = FFTW_ESTIMATE;
    use_wisdom = false;
  }
  std::lock_guard<std::mutex> lock(planner_mutex());
  // One plan per problem for the life of the process. Planning the same
  // problem twice need not give the same algorithm (measuring another size
  // can update the wisdom of shared sub-problems, and even FFTW_ESTIMATE
  // uses measured wisdom when there is some), and a different algorithm
  // changes the last bits, which HIO amplifies: with one plan, every solve in
  // a process with one seed gives the same result to the last bit.
  static PlanCache plan_cache;
  auto& cache = plan_cache.plans;
  const auto key = std::make_tuple(int(kind), rows, cols, flags);
  if (auto it = cache.find(key); it != cache.end()) {
    plan_ = it->second;
    return;
  }
  const size_t n = static_cast<size_t>(rows) * cols;
  const size_t nh = static_cast<size_t>(rows) * (cols / 2 + 1);
  // Plan on scratch arrays: FFTW_MEASURE would overwrite the caller's data.
  RealBuffer real(n);
  ComplexBuffer cplx(kind == Kind::kR2C || kind == Kind::kC2R ? nh : n);
  ComplexBuffer cplx2(kind == Kind::kR2C || kind == Kind::kC2R ? 1 : n);
  const std::string wisdom = use_wisdom && flags != FFTW_ESTIMATE ? fftw_wisdom_path() : "";
  // Read the file once per process: a later import could bring in plans
  // another process measured differently.
  static bool imported = false;
  if (!wisdom.empty() && !imported) {
    fftw_import_wisdom_from_filename(wisdom.c_str());  // absent on first use: fine
    imported = true;
  }
  auto make = [&](unsigned f) {
    switch (kind) {
      case Kind::kR2C: return fftw_plan_dft_r2c_2d(rows, cols, real.data(), cplx.data(), f);
      case Kind::kC2R: return fftw_plan_dft_c2r_2d(rows, cols, cplx.data(), real.data(), f);
      case Kind::kForwardC2C: return fftw_plan_dft_2d(rows, cols, cplx.data(), cplx2.data(), FFTW_FORWARD, f);
      case Kind::kBackwardC2C: return fftw_plan_dft_2d(rows, cols, cplx.data(), cplx2.data(), FFTW_BACKWARD, f);
    }
    return fftw_plan(nullptr);
  };
  // A measured plan the wisdom lacks takes seconds to minutes (449 x 449:
  // about 5 s, 1000 x 1000 about 30 s here, patient): say so rather than wait
  // in silence. With the wisdom, the plan is the one it holds.
  if (!wisdom.empty()) plan_ = make(flags | FFTW_WISDOM_ONLY);
  if (!plan_ && flags != FFTW_ESTIMATE)
    progress_note("measuring the FFT plan for " + std::to_string(rows) + " x " + std::to_string(cols) + " (" +
                  (wisdom.empty() ? std::string("not kept: no wisdom file") : "once; kept in " + wisdom) + ")");
  if (!plan_) plan_ = make(flags);
  if (!plan_) throw std::runtime_error("FFTW could not make a plan");
  cache.emplace(key, plan_);
  if (!wisdom.empty()) {
    // Write beside and rename, so concurrent runs (on several hosts, over a
    // shared home) never read a torn file; a write that fails (full disk)
    // leaves the old file and no temporary.
    char host[64] = {};
    ::gethostname(host, sizeof host - 1);
    const std::string tmp = wisdom + ".tmp-" + host + "-" + std::to_string(::getpid());
    if (!fftw_export_wisdom_to_filename(tmp.c_str()) || std::rename(tmp.c_str(), wisdom.c_str()) != 0)
      std::remove(tmp.c_str());
  }
}

// The plan stays in the process-wide cache (see the constructor).
FftPlan2D::~FftPlan2D() = default;

void FftPlan2D::r2c(double* in, fftw_complex* out) const { fftw_execute_dft_r2c(plan_, in, out); }
void FftPlan2D::c2r(fftw_complex* in, double* out) const { fftw_execute_dft_c2r(plan_, in, out); }
void FftPlan2D::c2c(fftw_complex* in, fftw_complex* out) const { fftw_execute_dft(plan_, in, out); }

int next_fast_size(int min_n) {
  for (int n = std::max(1, min_n);; ++n) {
    int m = n;
    for (int p : {2, 3, 5, 7})
      while (m % p == 0) m /= p;
    if (m == 1) return n;
  }
}

}  // namespace iic
