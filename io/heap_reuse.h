#pragma once
// Keeping freed memory in the process for reuse (glibc malloc tuning).

namespace iic {

// A U-Net step frees and re-allocates the same megabyte-sized tensors every
// iteration. With glibc's defaults, blocks above 128 KiB are mmap'd afresh
// and the freed top of the heap is trimmed, so each step page-faults its
// memory in again, which is expensive on VMs. This raises the mmap threshold
// to glibc's maximum (32 MiB) and stops trimming. Idempotent and thread-safe;
// returns false where the C library refused a setting (or is not glibc).
bool keep_freed_memory_for_reuse();

}  // namespace iic
