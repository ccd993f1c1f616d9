#pragma once
// Reading measurements and writing results. Every array in iic is a
// single-channel cv::Mat of doubles (CV_64FC1); this is where files become
// such arrays and back.
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace iic {

class TiffStack;

// Reads one image (8/16-bit integer or 32/64-bit float; PNG, TIFF, ...) as
// CV_64FC1 with its raw values (no rescaling), cropped to `roi` if given. A
// colour image is converted to grey. Throws InputError naming the file for
// missing, corrupt or unsupported files, and for a TIFF of several pages (a
// stack of frames, which FrameSource reads).
cv::Mat read_image(const std::string& path, const std::optional<cv::Rect>& roi = std::nullopt);

// Throws InputError if a float `m` holds NaN or Inf, naming `what` and the
// first bad pixel (integer images are finite by construction); `first_row`:
// the image row that m's row 0 is (for a band of rows).
void require_finite(const cv::Mat& m, const std::string& what, int first_row = 0);

// Streams frames from a list of paths: single images, multi-page TIFF and
// BigTIFF stacks (through libtiff, page by page: io/tiff_stack.h) and folders
// of images (in natural order: frame2 before frame10). Only the frame being
// read is in memory, in a buffer the caller reuses.
class FrameSource {
 public:
  // Counts every stack's pages (without decoding them); a truncated stack
  // throws InputError here, naming the file and the page.
  explicit FrameSource(const std::vector<std::string>& paths,
                       std::optional<cv::Rect> roi = std::nullopt);
  ~FrameSource();
  size_t size() const { return entries_.size(); }
  // Frame i as CV_64FC1 (a fresh image); `name` is "file" or "file[page]".
  cv::Mat read(size_t i) const;
  // Frame i in the file's own pixel type (CV_8U, CV_16U, CV_16S, CV_32F or
  // CV_64F, one channel), decoded into `buffer` (reused when its size and
  // type match: a TIFF stack read in order allocates nothing per frame); the
  // result is a view of the ROI inside it. Reads may come from another
  // thread than the constructor's, one at a time per buffer.
  cv::Mat read_native(size_t i, cv::Mat& buffer) const;
  // Frame i's size (the ROI's, where one is given, checked to lie inside):
  // from the file's directory for a TIFF libtiff reads, else by decoding it
  // (kept for its rows).
  cv::Size frame_size(size_t i) const;
  // Rows [row0, row0 + rows) of frame i (in the ROI's coordinates), in its
  // own pixel type, into `buffer` (reused when its size and type match);
  // the result is a view inside it. A TIFF page of uncompressed strips is
  // read straight from the file, these rows only (TiffStack::read_rows);
  // anything else is decoded once per frame and its rows copied. One thread
  // at a time.
  cv::Mat read_rows(size_t i, int row0, int rows, cv::Mat& buffer) const;
  std::string name(size_t i) const;

 private:
  struct Entry {
    std::string file;
    int page;         // -1: single-page file
    bool streamable;  // a TIFF libtiff decodes directly (else OpenCV)
  };
  void add_file(const std::string& path);
  static size_t page_index(const Entry& e) { return size_t(e.page < 0 ? 0 : e.page); }
  // The three below: the caller holds open_mutex_.
  TiffStack& stack(const Entry& e) const;    // the entry's stack, opened
  const cv::Mat& decoded(size_t i) const;    // frame i decoded by OpenCV, kept until another is asked for
  cv::Rect frame_rect(size_t i) const;       // the ROI inside frame i (the whole frame without one), checked
  std::vector<Entry> entries_;
  std::optional<cv::Rect> roi_;
  mutable std::unique_ptr<TiffStack> open_;  // the stack being read
  mutable std::mutex open_mutex_;
  mutable cv::Mat decoded_;                 // the last frame decoded by OpenCV (read_rows, frame_size)
  mutable size_t decoded_index_ = SIZE_MAX;
};

// Frame i of `src`, checked with require_finite (InputError naming it):
// as CV_64FC1, or in its own type into `buffer` (FrameSource::read_native).
cv::Mat read_finite_frame(const FrameSource& src, size_t i);
cv::Mat read_finite_frame(const FrameSource& src, size_t i, cv::Mat& buffer);

// The mean of every frame of `src` (a dark stack), CV_64FC1.
cv::Mat mean_frame(const FrameSource& src);

// Float32 TIFF (one page), readable by ImageJ/Fiji, MATLAB, tifffile and PIL.
void write_tiff_f32(const std::string& path, const cv::Mat& m);
// Multi-page TIFF (BigTIFF past 4 GB); 16-bit unsigned if `as_u16` (values
// are rounded and clipped to 0..65535), float32 otherwise.
void write_tiff_stack(const std::string& path, const std::vector<cv::Mat>& pages, bool as_u16);
// One page of such a stack: `frame` as 16-bit unsigned (rounded, clipped)
// or float32.
cv::Mat tiff_stack_page(const cv::Mat& frame, bool as_u16);

enum class Contrast { kLinear, kSqrt, kLog };
Contrast parse_contrast(const std::string& name);  // "linear" | "sqrt" | "log"

struct PreviewOptions {
  Contrast contrast = Contrast::kLinear;
  bool colormap = false;  // false: grey; true: OpenCV's "inferno"
  // Display range: values at or below `lo_percentile` map to black, at or
  // above `hi_percentile` to white (0 and 100: min and max).
  double lo_percentile = 0.0;
  double hi_percentile = 100.0;
};

// Maps `m` to 8 bits: v' = (clip(v, lo, hi) - lo) / (hi - lo), then
// sqrt(v') or log(1 + 1000 v') / log(1001) for the sqrt and log mappings.
cv::Mat to_preview_8u(const cv::Mat& m, const PreviewOptions& opt = {});
// A mask (1 = used, 0 = masked) as 8-bit on a fixed scale: white used,
// black masked, whatever its share of each (to_preview_8u would stretch an
// all-used mask to black).
cv::Mat mask_preview_8u(const cv::Mat& mask);
void write_png_preview(const std::string& path, const cv::Mat& m, const PreviewOptions& opt = {});
// Writes an 8-bit (grey or BGR) image as PNG, atomically.
void write_png_8u(const std::string& path, const cv::Mat& img8);

}  // namespace iic
