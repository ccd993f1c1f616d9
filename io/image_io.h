#pragma once
// Reading measurements and writing results. Every array in iic is a
// single-channel cv::Mat of doubles (CV_64FC1); this is where files become
// such arrays and back.
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace iic {

// Reads one image (8/16-bit integer or 32/64-bit float; PNG, TIFF, ...) as
// CV_64FC1 with its raw values (no rescaling), cropped to `roi` if given. A
// colour image is converted to grey. Multi-page files give their first page.
// Throws InputError naming the file for missing, corrupt or unsupported files.
cv::Mat read_image(const std::string& path, const std::optional<cv::Rect>& roi = std::nullopt);

// Throws InputError if `m` holds NaN or Inf, naming `what` and the first bad pixel.
void require_finite(const cv::Mat& m, const std::string& what);

// Streams frames from a list of paths: single images, multi-page TIFF stacks
// and folders of images (sorted by name). Only one frame is in memory at a time.
class FrameSource {
 public:
  explicit FrameSource(const std::vector<std::string>& paths,
                       std::optional<cv::Rect> roi = std::nullopt);
  // Total number of frames (pages are counted without decoding them).
  size_t size() const { return entries_.size(); }
  // Reads frame i as CV_64FC1; `name` is "file" or "file[page]".
  cv::Mat read(size_t i) const;
  std::string name(size_t i) const;

 private:
  struct Entry {
    std::string file;
    int page;  // -1: single-page file
  };
  std::vector<Entry> entries_;
  std::optional<cv::Rect> roi_;
};

// Frame i of `src`, checked with require_finite (InputError naming it).
cv::Mat read_finite_frame(const FrameSource& src, size_t i);

// Float32 TIFF (one page), readable by ImageJ/Fiji, MATLAB, tifffile and PIL.
void write_tiff_f32(const std::string& path, const cv::Mat& m);
// Multi-page TIFF; 16-bit unsigned if `as_u16` (values are rounded and
// clipped to 0..65535), float32 otherwise.
void write_tiff_stack(const std::string& path, const std::vector<cv::Mat>& pages, bool as_u16);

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
void write_png_preview(const std::string& path, const cv::Mat& m, const PreviewOptions& opt = {});
// Writes an 8-bit (grey or BGR) image as PNG, atomically.
void write_png_8u(const std::string& path, const cv::Mat& img8);

}  // namespace iic
