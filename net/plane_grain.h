#pragma once
// How many H x W planes one intra-op task takes in the U-Net's own kernels:
// planes of a few thousand values stay together on the calling thread (a
// task switch costs more than they do), larger ones are split.
#include <algorithm>
#include <cstdint>

namespace iic {

inline int64_t plane_grain(int64_t plane_size) { return std::max<int64_t>(1, 16384 / std::max<int64_t>(1, plane_size)); }

}  // namespace iic
