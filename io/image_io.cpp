#include "io/image_io.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <mutex>
#include <set>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "io/atomic_file.h"
#include "io/error.h"
#include "io/natural_sort.h"
#include "io/roi.h"
#include "io/tiff_stack.h"

namespace iic {
namespace fs = std::filesystem;

namespace {

// A colour file becomes grey silently nowhere: one note per file (not per
// page of a stack) on stderr, saying how.
void note_colour_once(const std::string& what, int channels) {
  static std::mutex m;
  static std::set<std::string> noted;
  const std::string file = what.substr(0, what.rfind('['));
  std::lock_guard<std::mutex> lock(m);
  if (!noted.insert(file).second) return;
  std::cerr << "note: " << file << ": " << channels << " channels (colour) read as grey, the luminance 0.299 R + 0.587 G + "
            << "0.114 B" << (channels == 4 ? " (alpha dropped)" : "") << "\n";
}

// One channel in the file's own depth (a colour image converted to grey).
cv::Mat to_grey(const cv::Mat& raw, const std::string& what) {
  const int depth = raw.depth();
  if (depth != CV_8U && depth != CV_16U && depth != CV_16S && depth != CV_32F && depth != CV_64F)
    throw InputError(what + ": unsupported pixel type (expected 8-bit or 16-bit integer, or 32/64-bit float; got OpenCV depth " +
                     std::to_string(depth) + ")");
  cv::Mat grey = raw;
  if (raw.channels() == 3 || raw.channels() == 4) note_colour_once(what, raw.channels());
  if (raw.channels() == 3) cv::cvtColor(raw, grey, cv::COLOR_BGR2GRAY);
  else if (raw.channels() == 4) cv::cvtColor(raw, grey, cv::COLOR_BGRA2GRAY);
  else if (raw.channels() != 1)
    throw InputError(what + ": expected 1, 3 or 4 channels, got " + std::to_string(raw.channels()));
  return grey;
}

cv::Mat to_double(const cv::Mat& m) {
  cv::Mat out;
  m.convertTo(out, CV_64F);
  return out;
}

cv::Mat decode_with_opencv(const std::string& path) {
  cv::Mat raw;
  try {
    raw = cv::imread(path, cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    throw InputError(path + ": cannot decode image (corrupt or truncated?): " + e.msg);
  }
  if (raw.empty()) throw InputError(path + ": cannot decode image (corrupt, truncated or not an image)");
  return to_grey(raw, path);
}

// A page of a TIFF that libtiff cannot hand over as one sample per pixel
// (colour, packed bits): OpenCV decodes it, re-walking the file.
cv::Mat decode_page_with_opencv(const std::string& file, int page, const std::string& what) {
  std::vector<cv::Mat> pages;
  bool ok = false;
  try {
    ok = cv::imreadmulti(file, pages, page, 1, cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& ex) {
    throw InputError(what + ": cannot decode page: " + ex.msg);
  }
  if (!ok || pages.empty() || pages[0].empty()) throw InputError(what + ": cannot decode page (corrupt or truncated?)");
  return to_grey(pages[0], what);
}

void require_readable_file(const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw InputError(path + ": no such file");
  if (!fs::is_regular_file(path, ec)) throw InputError(path + ": not a regular file");
  if (fs::file_size(path, ec) == 0) throw InputError(path + ": file is empty");
}

bool has_image_extension(const fs::path& p) {
  static const std::set<std::string> ext = {".tif", ".tiff", ".png", ".pgm", ".bmp", ".jpg", ".jpeg"};
  std::string e = p.extension().string();
  std::transform(e.begin(), e.end(), e.begin(), ::tolower);
  return ext.count(e) > 0;
}

bool is_tiff(const std::string& path) {
  std::string e = fs::path(path).extension().string();
  std::transform(e.begin(), e.end(), e.begin(), ::tolower);
  return e == ".tif" || e == ".tiff";
}

// Where one image is asked for (an autocorrelation, a truth, an albedo), a
// stack of camera frames would otherwise give its first page without a word.
void require_one_page(const std::string& path) {
  const size_t pages = TiffStack(path).pages();
  if (pages > 1)
    throw InputError(path + ": holds " + std::to_string(pages) +
                     " pages; expected one image (camera frames go to `iic autocorr --frames`)");
}

}  // namespace

cv::Mat read_image(const std::string& path, const std::optional<cv::Rect>& roi) {
  require_readable_file(path);
  if (is_tiff(path)) require_one_page(path);
  return to_double(roi_view(decode_with_opencv(path), roi, path));
}

namespace {
template <typename T>
void require_finite_as(const cv::Mat& m, const std::string& what, int first_row) {
  for (int r = 0; r < m.rows; ++r) {
    const T* p = m.ptr<T>(r);
    for (int c = 0; c < m.cols; ++c)
      if (!std::isfinite(p[c]))
        throw InputError(what + ": pixel (x=" + std::to_string(c) + ", y=" + std::to_string(first_row + r) +
                         ") is " + (std::isnan(p[c]) ? "NaN" : "Inf") + "; expected finite values");
  }
}
}  // namespace

void require_finite(const cv::Mat& m, const std::string& what, int first_row) {
  if (m.depth() == CV_64F) require_finite_as<double>(m, what, first_row);
  else if (m.depth() == CV_32F) require_finite_as<float>(m, what, first_row);
}

FrameSource::FrameSource(const std::vector<std::string>& paths, std::optional<cv::Rect> roi) : roi_(roi) {
  if (paths.empty()) throw InputError("no frames given (expected image files, TIFF stacks or folders)");
  for (const auto& p : paths) {
    std::error_code ec;
    if (!fs::is_directory(p, ec)) {
      add_file(p);
      continue;
    }
    std::vector<std::string> files;
    for (const auto& e : fs::directory_iterator(p))
      if (e.is_regular_file() && has_image_extension(e.path())) files.push_back(e.path().string());
    if (files.empty()) throw InputError(p + ": folder holds no image files (.tif, .tiff, .png, ...)");
    std::sort(files.begin(), files.end(), natural_less);  // frame2 before frame10
    for (const auto& f : files) add_file(f);
  }
}

FrameSource::~FrameSource() = default;

void FrameSource::add_file(const std::string& path) {
  require_readable_file(path);
  if (!is_tiff(path)) {
    entries_.push_back({path, -1, false});
    return;
  }
  // Counting the pages walks the file's directories: a truncated stack is
  // reported here, before any frame is processed. The last stack opened stays
  // open, so a single stack is not walked again when its frames are read.
  open_ = std::make_unique<TiffStack>(path);
  const bool multi = open_->pages() > 1;
  for (size_t k = 0; k < open_->pages(); ++k) entries_.push_back({path, multi ? int(k) : -1, open_->streamable()});
}

std::string FrameSource::name(size_t i) const {
  const Entry& e = entries_.at(i);
  return e.page < 0 ? e.file : e.file + "[" + std::to_string(e.page) + "]";
}

cv::Mat FrameSource::read(size_t i) const {
  cv::Mat buffer;
  return to_double(read_native(i, buffer));
}

cv::Mat FrameSource::read_native(size_t i, cv::Mat& buffer) const {
  const Entry& e = entries_.at(i);
  const std::string what = name(i);
  if (!e.streamable) {
    buffer = e.page < 0 ? decode_with_opencv(e.file) : decode_page_with_opencv(e.file, e.page, what);
    return roi_view(buffer, roi_, what);
  }
  std::lock_guard<std::mutex> lock(open_mutex_);
  stack(e).read(page_index(e), buffer);
  return roi_view(buffer, roi_, what);
}

TiffStack& FrameSource::stack(const Entry& e) const {
  // One open stack, kept while its pages are read in order.
  if (!open_ || open_->path() != e.file) open_ = std::make_unique<TiffStack>(e.file);
  return *open_;
}

const cv::Mat& FrameSource::decoded(size_t i) const {
  if (decoded_index_ != i) {
    const Entry& e = entries_.at(i);
    decoded_index_ = SIZE_MAX;  // until the decode succeeds
    decoded_ = e.page < 0 ? decode_with_opencv(e.file) : decode_page_with_opencv(e.file, e.page, name(i));
    decoded_index_ = i;
  }
  return decoded_;
}

cv::Rect FrameSource::frame_rect(size_t i) const {
  const Entry& e = entries_.at(i);
  const cv::Size whole = e.streamable ? stack(e).page_size(page_index(e)) : decoded(i).size();
  return roi_rect(whole, roi_, name(i));
}

cv::Size FrameSource::frame_size(size_t i) const {
  std::lock_guard<std::mutex> lock(open_mutex_);
  return frame_rect(i).size();
}

cv::Mat FrameSource::read_rows(size_t i, int row0, int rows, cv::Mat& buffer) const {
  const Entry& e = entries_.at(i);
  const std::string what = name(i);
  std::lock_guard<std::mutex> lock(open_mutex_);
  const cv::Rect r = frame_rect(i);
  if (row0 < 0 || rows < 1 || row0 + rows > r.height)
    throw InputError(what + ": rows " + std::to_string(row0) + "-" + std::to_string(row0 + rows - 1) + " lie outside its " +
                     std::to_string(r.height) + " rows");
  if (!e.streamable) {
    decoded(i)(cv::Rect(r.x, r.y + row0, r.width, rows)).copyTo(buffer);
    return buffer;
  }
  stack(e).read_rows(page_index(e), r.y + row0, rows, buffer);
  return buffer.colRange(r.x, r.x + r.width);
}

cv::Mat read_finite_frame(const FrameSource& src, size_t i) {
  cv::Mat f = src.read(i);
  require_finite(f, src.name(i));
  return f;
}

cv::Mat read_finite_frame(const FrameSource& src, size_t i, cv::Mat& buffer) {
  cv::Mat f = src.read_native(i, buffer);
  require_finite(f, src.name(i));
  return f;
}

cv::Mat mean_frame(const FrameSource& src) {
  cv::Mat sum, buffer;
  for (size_t i = 0; i < src.size(); ++i) {
    const cv::Mat f = read_finite_frame(src, i, buffer);
    if (sum.empty()) sum = cv::Mat::zeros(f.size(), CV_64F);
    else if (f.size() != sum.size())
      throw InputError(src.name(i) + ": " + std::to_string(f.cols) + " x " + std::to_string(f.rows) +
                       " px differs from the first frame's " + std::to_string(sum.cols) + " x " + std::to_string(sum.rows));
    cv::accumulate(f, sum);
  }
  return sum / double(src.size());
}

void write_tiff_f32(const std::string& path, const cv::Mat& m) {
  cv::Mat f;
  m.convertTo(f, CV_32F);
  write_atomically(path, [&](const std::string& tmp) {
    if (!cv::imwrite(tmp, f)) throw RunError("could not write " + path);
  });
}

cv::Mat tiff_stack_page(const cv::Mat& frame, bool as_u16) {
  cv::Mat page;
  frame.convertTo(page, as_u16 ? CV_16U : CV_32F);  // saturating, rounding
  return page;
}

void write_tiff_stack(const std::string& path, const std::vector<cv::Mat>& pages, bool as_u16) {
  write_tiff_pages(path, pages.size(), [&](size_t k) { return tiff_stack_page(pages[k], as_u16); });
}

Contrast parse_contrast(const std::string& name) {
  if (name == "linear") return Contrast::kLinear;
  if (name == "sqrt") return Contrast::kSqrt;
  if (name == "log") return Contrast::kLog;
  throw InputError("contrast '" + name + "': expected linear, sqrt or log");
}

cv::Mat mask_preview_8u(const cv::Mat& mask) {
  cv::Mat out;
  mask.convertTo(out, CV_8U, 255.0);
  return out;
}

cv::Mat to_preview_8u(const cv::Mat& m, const PreviewOptions& opt) {
  std::vector<double> vals;
  vals.reserve(m.total());
  for (int r = 0; r < m.rows; ++r)
    for (int c = 0; c < m.cols; ++c) {
      const double v = m.at<double>(r, c);
      if (std::isfinite(v)) vals.push_back(v);
    }
  double lo = 0, hi = 1;
  if (!vals.empty()) {
    auto pick = [&](double pct) {
      const size_t k = std::min(vals.size() - 1, static_cast<size_t>(std::round(pct / 100.0 * (vals.size() - 1))));
      std::nth_element(vals.begin(), vals.begin() + k, vals.end());
      return vals[k];
    };
    lo = pick(opt.lo_percentile);
    hi = pick(opt.hi_percentile);
  }
  if (!(hi > lo)) hi = lo + 1.0;
  cv::Mat out(m.rows, m.cols, CV_8U);
  for (int r = 0; r < m.rows; ++r)
    for (int c = 0; c < m.cols; ++c) {
      double v = m.at<double>(r, c);
      v = std::isfinite(v) ? std::clamp((v - lo) / (hi - lo), 0.0, 1.0) : 0.0;
      if (opt.contrast == Contrast::kSqrt) v = std::sqrt(v);
      else if (opt.contrast == Contrast::kLog) v = std::log1p(1000.0 * v) / std::log(1001.0);
      out.at<uint8_t>(r, c) = static_cast<uint8_t>(std::lround(255.0 * v));
    }
  if (opt.colormap) {
    cv::Mat colour;
    cv::applyColorMap(out, colour, cv::COLORMAP_INFERNO);
    return colour;
  }
  return out;
}

void write_png_8u(const std::string& path, const cv::Mat& img8) {
  write_atomically(path, [&](const std::string& tmp) {
    if (!cv::imwrite(tmp, img8)) throw RunError("could not write " + path);
  });
}

void write_png_preview(const std::string& path, const cv::Mat& m, const PreviewOptions& opt) {
  write_png_8u(path, to_preview_8u(m, opt));
}

}  // namespace iic
