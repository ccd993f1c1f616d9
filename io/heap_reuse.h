#pragma once
// Keeping freed memory in the process for reuse (glibc malloc tuning), and
// large buffers on huge pages.
#include <cstddef>
#include <string>

namespace cv {
class MatAllocator;
}

namespace iic {

// A U-Net step frees and re-allocates the same megabyte-sized tensors every
// iteration. With glibc's defaults, blocks above 128 KiB are mmap'd afresh
// and the freed top of the heap is trimmed, so each step page-faults its
// memory in again, which is expensive on VMs. This raises the mmap threshold
// to glibc's maximum (32 MiB) and stops trimming. Idempotent and thread-safe;
// returns false where the C library refused a setting (or is not glibc).
bool keep_freed_memory_for_reuse();

// A requested size checked up front instead of failing to allocate it (or
// running out of memory late): InputError "`what` needs X GB, more than half
// of this machine's Y GB" where `bytes` exceed half the physical memory
// (nothing where the system does not say how much there is).
void require_fits_in_memory(double bytes, const std::string& what);

// Memory for the front end's large buffers (camera frames, transform scratch,
// sums), in whole 2 MiB pages aligned to 2 MiB, on which the kernel is asked
// for transparent huge pages where it gives them on request (`madvise`,
// Debian's default). On a VM with shadow page tables (the machines this was
// measured on) a first touch of a 4 KiB page costs about 13 us: 24 MB of
// fresh 4 KiB pages take ~75 ms to fault in, the same on huge pages ~2 ms
// (docs/frames.md). A block of malloc'd memory can only be advised for the
// whole huge pages inside it, and its ragged ends (up to 4 MiB) stay on small
// pages, so the block is mapped whole and aligned instead. Falls back to
// ordinary pages where huge pages are off. Zero-filled (fresh anonymous
// memory). Non-copyable, movable by construction; the mapping lives as
// long as the block.
class HugePageBlock {
 public:
  explicit HugePageBlock(size_t bytes);  // throws std::bad_alloc
  ~HugePageBlock();
  HugePageBlock(const HugePageBlock&) = delete;
  HugePageBlock& operator=(const HugePageBlock&) = delete;
  HugePageBlock(HugePageBlock&& o) noexcept;
  HugePageBlock& operator=(HugePageBlock&&) = delete;

  void* data() const { return data_; }
  size_t size() const { return bytes_; }     // as asked for
  bool huge_pages() const { return advised_; }  // the kernel accepted the advice

  static constexpr size_t kHugePage = size_t(2) << 20;

 private:
  void* data_ = nullptr;
  size_t bytes_ = 0, mapped_ = 0;
  bool advised_ = false;
};

// An OpenCV allocator whose matrices live in HugePageBlocks: set a Mat's
// `allocator` to it before `create` and the data are mapped as above. For
// buffers that are made once and reused (the frame buffers), not for
// short-lived images: each allocation is a mapping of its own.
cv::MatAllocator* huge_page_allocator();

}  // namespace iic
