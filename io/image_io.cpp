#include "io/image_io.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <set>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "io/atomic_file.h"
#include "io/error.h"
#include "io/roi.h"

namespace iic {
namespace fs = std::filesystem;

namespace {

cv::Mat to_double_grey(const cv::Mat& raw, const std::string& what) {
  const int depth = raw.depth();
  if (depth != CV_8U && depth != CV_16U && depth != CV_32F && depth != CV_64F)
    throw InputError(what + ": unsupported pixel type (expected 8-bit or 16-bit unsigned, or 32/64-bit float; got OpenCV depth " +
                     std::to_string(depth) + ")");
  cv::Mat grey = raw;
  if (raw.channels() == 3) cv::cvtColor(raw, grey, cv::COLOR_BGR2GRAY);
  else if (raw.channels() == 4) cv::cvtColor(raw, grey, cv::COLOR_BGRA2GRAY);
  else if (raw.channels() != 1)
    throw InputError(what + ": expected 1, 3 or 4 channels, got " + std::to_string(raw.channels()));
  cv::Mat out;
  grey.convertTo(out, CV_64F);
  return out;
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

}  // namespace

cv::Mat read_image(const std::string& path, const std::optional<cv::Rect>& roi) {
  require_readable_file(path);
  cv::Mat raw;
  try {
    raw = cv::imread(path, cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    throw InputError(path + ": cannot decode image (corrupt or truncated?): " + e.msg);
  }
  if (raw.empty()) throw InputError(path + ": cannot decode image (corrupt, truncated or not an image)");
  return crop_to_roi(to_double_grey(raw, path), roi, path);
}

void require_finite(const cv::Mat& m, const std::string& what) {
  for (int r = 0; r < m.rows; ++r) {
    const double* p = m.ptr<double>(r);
    for (int c = 0; c < m.cols; ++c)
      if (!std::isfinite(p[c]))
        throw InputError(what + ": pixel (x=" + std::to_string(c) + ", y=" + std::to_string(r) +
                         ") is " + (std::isnan(p[c]) ? "NaN" : "Inf") + "; expected finite values");
  }
}

FrameSource::FrameSource(const std::vector<std::string>& paths, std::optional<cv::Rect> roi) : roi_(roi) {
  if (paths.empty()) throw InputError("no frames given (expected image files, TIFF stacks or folders)");
  for (const auto& p : paths) {
    std::error_code ec;
    if (fs::is_directory(p, ec)) {
      std::vector<std::string> files;
      for (const auto& e : fs::directory_iterator(p))
        if (e.is_regular_file() && has_image_extension(e.path())) files.push_back(e.path().string());
      if (files.empty()) throw InputError(p + ": folder holds no image files (.tif, .tiff, .png, ...)");
      std::sort(files.begin(), files.end());
      for (const auto& f : files) entries_.push_back({f, -1});
      continue;
    }
    require_readable_file(p);
    size_t pages = 1;
    if (is_tiff(p)) {
      try {
        pages = cv::imcount(p, cv::IMREAD_UNCHANGED);
      } catch (const cv::Exception& e) {
        throw InputError(p + ": cannot read TIFF (corrupt or truncated?): " + e.msg);
      }
      if (pages == 0) throw InputError(p + ": cannot read TIFF (corrupt or truncated?)");
    }
    if (pages == 1) entries_.push_back({p, -1});
    else for (size_t k = 0; k < pages; ++k) entries_.push_back({p, static_cast<int>(k)});
  }
}

std::string FrameSource::name(size_t i) const {
  const Entry& e = entries_.at(i);
  return e.page < 0 ? e.file : e.file + "[" + std::to_string(e.page) + "]";
}

cv::Mat FrameSource::read(size_t i) const {
  const Entry& e = entries_.at(i);
  if (e.page < 0) return read_image(e.file, roi_);
  std::vector<cv::Mat> pages;
  bool ok = false;
  try {
    ok = cv::imreadmulti(e.file, pages, e.page, 1, cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& ex) {
    throw InputError(name(i) + ": cannot decode page: " + ex.msg);
  }
  if (!ok || pages.empty() || pages[0].empty()) throw InputError(name(i) + ": cannot decode page (corrupt or truncated?)");
  return crop_to_roi(to_double_grey(pages[0], name(i)), roi_, name(i));
}

cv::Mat read_finite_frame(const FrameSource& src, size_t i) {
  cv::Mat f = src.read(i);
  require_finite(f, src.name(i));
  return f;
}

void write_tiff_f32(const std::string& path, const cv::Mat& m) {
  cv::Mat f;
  m.convertTo(f, CV_32F);
  write_atomically(path, [&](const std::string& tmp) {
    if (!cv::imwrite(tmp, f)) throw RunError("could not write " + path);
  });
}

void write_tiff_stack(const std::string& path, const std::vector<cv::Mat>& pages, bool as_u16) {
  std::vector<cv::Mat> conv(pages.size());
  for (size_t k = 0; k < pages.size(); ++k) {
    if (as_u16) {
      cv::Mat r;
      pages[k].convertTo(r, CV_16U);  // saturating, rounding
      conv[k] = r;
    } else {
      pages[k].convertTo(conv[k], CV_32F);
    }
  }
  write_atomically(path, [&](const std::string& tmp) {
    if (!cv::imwritemulti(tmp, conv)) throw RunError("could not write " + path);
  });
}

Contrast parse_contrast(const std::string& name) {
  if (name == "linear") return Contrast::kLinear;
  if (name == "sqrt") return Contrast::kSqrt;
  if (name == "log") return Contrast::kLog;
  throw InputError("contrast '" + name + "': expected linear, sqrt or log");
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
