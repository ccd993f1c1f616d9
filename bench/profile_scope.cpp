// LibTorch's profiler around a piece of the benchmark: every ATen op and
// every iic:: scope (RECORD_FUNCTION in the kernels) with its start and
// duration, written as a Chrome trace (bench/profile_report.py sums it).
#include "bench/profile_scope.h"

#include <torch/csrc/autograd/profiler_legacy.h>

namespace iic::bench {

std::shared_ptr<void> start_profile(const std::string& path) {
  return std::make_shared<torch::autograd::profiler::RecordProfile>(path);
}

}  // namespace iic::bench
