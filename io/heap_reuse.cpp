#include "io/heap_reuse.h"

#include <mutex>

#ifdef __GLIBC__
#include <malloc.h>
#endif
#ifdef __linux__
#include <sys/mman.h>
#include <unistd.h>
#endif

#include <cstdint>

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

bool advise_huge_pages(void* p, size_t bytes) {
#if defined(__linux__) && defined(MADV_HUGEPAGE)
  // madvise wants page-aligned ranges: the whole pages inside the buffer.
  const auto page = uintptr_t(sysconf(_SC_PAGESIZE));
  const uintptr_t begin = (uintptr_t(p) + page - 1) / page * page, end = (uintptr_t(p) + bytes) / page * page;
  if (end <= begin) return false;
  return madvise(reinterpret_cast<void*>(begin), end - begin, MADV_HUGEPAGE) == 0;
#else
  (void)p, (void)bytes;
  return false;
#endif
}

}  // namespace iic
