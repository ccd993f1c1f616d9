#include "io/heap_reuse.h"

#include <mutex>

#ifdef __GLIBC__
#include <malloc.h>
#endif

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

}  // namespace iic
