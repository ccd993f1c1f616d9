#pragma once
// The profiler as a scope: events are recorded while the returned handle
// lives and written to `path` (a Chrome trace, JSON) when it goes. Kept out
// of bench_main.cpp so that only this file includes LibTorch.
#include <memory>
#include <string>

namespace iic::bench {

std::shared_ptr<void> start_profile(const std::string& path);

}  // namespace iic::bench
