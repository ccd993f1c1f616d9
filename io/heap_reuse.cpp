#include "io/heap_reuse.h"

#include <mutex>
#include <new>
#include <utility>

#ifdef __GLIBC__
#include <malloc.h>
#endif
#ifdef __linux__
#include <sys/mman.h>
#include <unistd.h>
#endif

#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <iomanip>
#include <sstream>

#include <opencv2/core.hpp>

#include "io/error.h"

namespace iic {

bool keep_freed_memory_for_reuse() {
#ifdef __GLIBC__
  static std::once_flag once;
  static bool ok = false;
  std::call_once(once, [] {
    // glibc refuses an mmap threshold above half its heap size (32 MiB on
    // 64-bit) and, once any of these is set, stops adapting the threshold:
    // so the threshold is set explicitly, to the largest value it accepts.
    ok = mallopt(M_MMAP_THRESHOLD, 32 * 1024 * 1024) == 1;
    ok = mallopt(M_TRIM_THRESHOLD, 1024 * 1024 * 1024) == 1 && ok;
    ok = mallopt(M_TOP_PAD, 64 * 1024 * 1024) == 1 && ok;
  });
  return ok;
#else
  return false;
#endif
}

HugePageBlock::HugePageBlock(size_t bytes) : bytes_(bytes) {
  const size_t pages = (bytes + kHugePage - 1) / kHugePage;
  const size_t length = std::max<size_t>(pages, 1) * kHugePage;
#if defined(__linux__)
  // Map one huge page more than needed, then unmap the ends around the
  // 2 MiB-aligned part, which is then all whole huge pages.
  void* raw = mmap(nullptr, length + kHugePage, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  if (raw == MAP_FAILED) throw std::bad_alloc();
  const auto begin = uintptr_t(raw), aligned = (begin + kHugePage - 1) / kHugePage * kHugePage;
  if (aligned > begin) munmap(raw, aligned - begin);
  const uintptr_t end = begin + length + kHugePage, aligned_end = aligned + length;
  if (end > aligned_end) munmap(reinterpret_cast<void*>(aligned_end), end - aligned_end);
  data_ = reinterpret_cast<void*>(aligned);
  mapped_ = length;
#ifdef MADV_HUGEPAGE
  advised_ = madvise(data_, mapped_, MADV_HUGEPAGE) == 0;
#endif
#else
  data_ = std::aligned_alloc(kHugePage, length);
  if (!data_) throw std::bad_alloc();
  std::memset(data_, 0, length);
  mapped_ = length;
#endif
}

HugePageBlock::~HugePageBlock() {
  if (!data_) return;
#if defined(__linux__)
  munmap(data_, mapped_);
#else
  std::free(data_);
#endif
}

HugePageBlock::HugePageBlock(HugePageBlock&& o) noexcept
    : data_(std::exchange(o.data_, nullptr)),
      bytes_(std::exchange(o.bytes_, 0)),
      mapped_(std::exchange(o.mapped_, 0)),
      advised_(std::exchange(o.advised_, false)) {}

namespace {

// cv::Mat data in a HugePageBlock, which UMatData::handle owns.
class HugePageMatAllocator final : public cv::MatAllocator {
 public:
  cv::UMatData* allocate(int dims, const int* sizes, int type, void* data0, size_t* step, cv::AccessFlag,
                         cv::UMatUsageFlags) const override {
    // Dense steps, innermost first, as OpenCV's own allocator lays them out
    // (Mat::create passes no data; given data keep their given steps).
    constexpr size_t kAutoStep = 0x7fffffff;  // OpenCV's CV_AUTOSTEP
    size_t total = CV_ELEM_SIZE(type);
    for (int i = dims - 1; i >= 0; --i) {
      if (step) {
        if (data0 && step[i] != kAutoStep) total = step[i];
        else step[i] = total;
      }
      total *= size_t(sizes[i]);
    }
    auto* block = data0 ? nullptr : new HugePageBlock(total);  // may throw: before anything else is made
    auto* u = new cv::UMatData(this);
    u->handle = block;
    u->data = u->origdata = static_cast<uchar*>(block ? block->data() : data0);
    if (data0) u->flags |= cv::UMatData::USER_ALLOCATED;
    u->size = total;
    return u;
  }
  bool allocate(cv::UMatData* u, cv::AccessFlag, cv::UMatUsageFlags) const override { return u != nullptr; }
  void deallocate(cv::UMatData* u) const override {
    if (!u) return;
    delete static_cast<HugePageBlock*>(u->handle);  // null for user data
    u->handle = nullptr;
    u->origdata = nullptr;
    delete u;
  }
};

}  // namespace

cv::MatAllocator* huge_page_allocator() {
  static HugePageMatAllocator allocator;
  return &allocator;
}

void require_fits_in_memory(double bytes, const std::string& what) {
  const long pages = ::sysconf(_SC_PHYS_PAGES), page = ::sysconf(_SC_PAGESIZE);
  const double memory = pages > 0 && page > 0 ? double(pages) * double(page) : 0.0;
  if (memory <= 0 || bytes <= memory / 2) return;
  std::ostringstream m;
  m << std::setprecision(3) << what << " needs " << bytes / 1e9 << " GB, more than half of this machine's "
    << memory / 1e9 << " GB";
  throw InputError(m.str());
}

}  // namespace iic
