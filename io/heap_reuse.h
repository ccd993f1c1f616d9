#pragma once
// Keeping freed memory in the process for reuse (glibc malloc tuning), and
// large buffers on huge pages.
#include <cstddef>

namespace iic {

// A U-Net step frees and re-allocates the same megabyte-sized tensors every
// iteration. With glibc's defaults, blocks above 128 KiB are mmap'd afresh
// and the freed top of the heap is trimmed, so each step page-faults its
// memory in again, which is expensive on VMs. This raises the mmap threshold
// to glibc's maximum (32 MiB) and stops trimming. Idempotent and thread-safe;
// returns false where the C library refused a setting (or is not glibc).
bool keep_freed_memory_for_reuse();

// Asks the kernel to back [p, p + bytes) with transparent huge pages (2 MiB)
// where it is set to do so on request (`madvise`, Debian's default): a
// frame buffer's first touch then takes a dozen page faults instead of
// thousands, which on a VM is most of a short run's first frame. Call it
// before the memory is first written. Returns false where the kernel
// refused (or on systems without it); nothing else changes.
bool advise_huge_pages(void* p, size_t bytes);

}  // namespace iic
