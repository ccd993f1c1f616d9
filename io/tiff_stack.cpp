#include "io/tiff_stack.h"

#include <algorithm>
#include <cstdarg>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <memory>

#include <tiffio.h>
#include <unistd.h>

#include "io/atomic_file.h"
#include "io/error.h"
#include "io/heap_reuse.h"

namespace iic {

namespace {

// libtiff reports through handlers; a per-handle one (not the process-wide
// handler, which OpenCV's own TIFF codec replaces) keeps the last message
// for the exception that follows. Warnings (unknown tags, ...) are dropped.
int keep_error(TIFF*, void* user_data, const char* module, const char* fmt, va_list ap) {
  char msg[512];
  std::vsnprintf(msg, sizeof msg, fmt, ap);
  auto* last = static_cast<std::string*>(user_data);
  *last = module && *module ? std::string(module) + ": " + msg : std::string(msg);
  return 1;
}
int drop_warning(TIFF*, void*, const char*, const char*, va_list) { return 1; }

TIFF* open_tiff(const std::string& path, const char* mode, std::string* last_error) {
  TIFFOpenOptions* o = TIFFOpenOptionsAlloc();
  TIFFOpenOptionsSetErrorHandlerExtR(o, keep_error, last_error);
  TIFFOpenOptionsSetWarningHandlerExtR(o, drop_warning, nullptr);
  TIFF* t = TIFFOpenExt(path.c_str(), mode, o);
  TIFFOpenOptionsFree(o);
  return t;
}

struct SampleLayout {
  uint16_t spp = 1, bits = 1, format = SAMPLEFORMAT_UINT;
};

SampleLayout sample_layout(TIFF* t) {
  SampleLayout l;
  TIFFGetFieldDefaulted(t, TIFFTAG_SAMPLESPERPIXEL, &l.spp);
  TIFFGetFieldDefaulted(t, TIFFTAG_BITSPERSAMPLE, &l.bits);
  TIFFGetFieldDefaulted(t, TIFFTAG_SAMPLEFORMAT, &l.format);
  return l;
}

// OpenCV type of the current page's samples, or -1 if read() cannot decode it.
int page_type(TIFF* t) {
  const SampleLayout l = sample_layout(t);
  if (l.spp != 1) return -1;
  if (l.format == SAMPLEFORMAT_UINT && l.bits == 8) return CV_8U;
  if (l.format == SAMPLEFORMAT_UINT && l.bits == 16) return CV_16U;
  if (l.format == SAMPLEFORMAT_INT && l.bits == 16) return CV_16S;
  if (l.format == SAMPLEFORMAT_IEEEFP && l.bits == 32) return CV_32F;
  if (l.format == SAMPLEFORMAT_IEEEFP && l.bits == 64) return CV_64F;
  return -1;
}

std::string describe_layout(TIFF* t) {
  const SampleLayout l = sample_layout(t);
  const char* kind = l.format == SAMPLEFORMAT_IEEEFP ? "float" : l.format == SAMPLEFORMAT_INT ? "signed" : "unsigned";
  return std::to_string(l.spp) + " sample(s) of " + std::to_string(l.bits) + "-bit " + kind;
}

// ": <libtiff's message>", or nothing if it gave none.
std::string detail(const std::string& last_error) { return last_error.empty() ? "" : ": " + last_error; }

}  // namespace

TiffStack::TiffStack(const std::string& path) : path_(path) {
  // "m": no memory mapping. libtiff maps a whole file for reading by
  // default, and every page touched stays in the resident set (a 4.8 GB
  // stack measured 4.8 GB of RSS); read() into the reused buffer does not.
  // "c": no strip chopping, so an uncompressed page is one read() straight
  // into the buffer rather than one per row (bench/frontend_disk.py).
  tif_ = open_tiff(path, "rmc", &last_error_);
  if (!tif_) throw InputError(path + ": cannot open as TIFF (corrupt or truncated?)" + detail(last_error_));
  try {
    count_pages();
  } catch (...) {
    TIFFClose(tif_);  // a constructor that throws runs no destructor
    throw;
  }
}

// Walks the directory chain once: a truncated file fails here, on the page
// whose directory is missing, before any frame is processed.
void TiffStack::count_pages() {
  pages_ = 1;
  streamable_ = page_type(tif_) >= 0;
  for (;;) {
    last_error_.clear();
    if (!TIFFReadDirectory(tif_)) {
      if (!last_error_.empty())
        throw InputError(path_ + " page " + std::to_string(pages_) + ": cannot read its directory (truncated?): " + last_error_);
      break;
    }
    if (page_type(tif_) < 0) streamable_ = false;
    ++pages_;
  }
  current_ = pages_ - 1;
}

TiffStack::~TiffStack() {
  if (tif_) TIFFClose(tif_);
}

void TiffStack::select(size_t page) {
  if (page == current_) return;
  last_error_.clear();
  const bool ok = page == current_ + 1 ? TIFFReadDirectory(tif_) : TIFFSetDirectory(tif_, tdir_t(page));
  if (!ok) throw InputError(path_ + " page " + std::to_string(page) + ": cannot read its directory: " + last_error_);
  current_ = page;
}

TiffStack::Page TiffStack::current_page(const std::string& where) {
  Page p;
  p.type = page_type(tif_);
  if (p.type < 0) throw InputError(where + ": " + describe_layout(tif_) + "; expected one sample of 8/16-bit integer or 32/64-bit float");
  uint32_t w = 0, h = 0;
  TIFFGetField(tif_, TIFFTAG_IMAGEWIDTH, &w);
  TIFFGetField(tif_, TIFFTAG_IMAGELENGTH, &h);
  if (w == 0 || h == 0 || w > (1u << 20) || h > (1u << 20))
    throw InputError(where + ": image size " + std::to_string(w) + " x " + std::to_string(h) + " is out of range");
  p.width = int(w), p.height = int(h);
  uint16_t compression = COMPRESSION_NONE, fill = FILLORDER_MSB2LSB;
  TIFFGetFieldDefaulted(tif_, TIFFTAG_COMPRESSION, &compression);
  TIFFGetFieldDefaulted(tif_, TIFFTAG_FILLORDER, &fill);
  p.raw = !TIFFIsTiled(tif_) && compression == COMPRESSION_NONE && fill == FILLORDER_MSB2LSB;
  return p;
}

std::string TiffStack::open_page(size_t page) {
  const std::string where = path_ + " page " + std::to_string(page);
  if (page >= pages_) throw InputError(where + ": the file has " + std::to_string(pages_) + " pages");
  select(page);
  return where;
}

void TiffStack::read(size_t page, cv::Mat& out) {
  std::lock_guard<std::mutex> lock(mutex_);
  const std::string where = open_page(page);
  decode(current_page(where), where, out);
}

void TiffStack::decode(const Page& p, const std::string& where, cv::Mat& out) {
  out.allocator = huge_page_allocator();  // used only where `out` needs new memory
  out.create(p.height, p.width, p.type);
  if (TIFFIsTiled(tif_)) read_tiles(where, out);
  else read_strips(where, out);
}

cv::Size TiffStack::page_size(size_t page) {
  std::lock_guard<std::mutex> lock(mutex_);
  const Page p = current_page(open_page(page));
  return {p.width, p.height};
}

void TiffStack::read_rows(size_t page, int row0, int rows, cv::Mat& out) {
  std::lock_guard<std::mutex> lock(mutex_);
  const std::string where = open_page(page);
  const Page p = current_page(where);
  if (row0 < 0 || rows < 1 || row0 + rows > p.height)
    throw InputError(where + ": rows " + std::to_string(row0) + "-" + std::to_string(row0 + rows - 1) +
                     " lie outside its " + std::to_string(p.height) + " rows");
  out.allocator = huge_page_allocator();
  out.create(rows, p.width, p.type);
  if (p.raw) return read_raw_rows(where, row0, p.height, out);
  if (decoded_page_ != page) {
    decoded_page_ = SIZE_MAX;  // until the decode below succeeds
    decode(p, where, decoded_);
    decoded_page_ = page;
  }
  decoded_.rowRange(row0, row0 + rows).copyTo(out);
}

// Uncompressed strips hold their rows one after the other at the strip's
// offset: rows are read with pread() from there (libtiff keeps its own file
// position, which pread leaves alone) and byte-swapped where the file's byte
// order is not the machine's, which is all libtiff's own decode does to them.
void TiffStack::read_raw_rows(const std::string& where, int row0, int height, cv::Mat& out) {
  const size_t row_bytes = checked_row_bytes(where, out);
  const int per_strip = rows_per_strip(height);
  const int fd = TIFFFileno(tif_);
  for (int r = row0; r < row0 + out.rows;) {
    const uint32_t strip = uint32_t(r / per_strip);
    const int in_strip = r - int(strip) * per_strip;
    const int n = std::min(per_strip - in_strip, row0 + out.rows - r);
    const auto cannot = [&](const std::string& why) {
      return InputError(where + ": cannot read rows " + std::to_string(r) + "-" + std::to_string(r + n - 1) + " (" + why + ")");
    };
    if (strip >= TIFFNumberOfStrips(tif_)) throw cannot("no strip holds them");
    const uint64_t offset = TIFFGetStrileOffset(tif_, strip), bytes = TIFFGetStrileByteCount(tif_, strip);
    const uint64_t begin = uint64_t(in_strip) * row_bytes, want = uint64_t(n) * row_bytes;
    if (offset == 0 || begin + want > bytes) throw cannot("the strip is shorter than its rows: truncated or corrupt?");
    char* dst = reinterpret_cast<char*>(out.ptr(r - row0));
    for (uint64_t done = 0; done < want;) {
      const ssize_t got = pread(fd, dst + done, size_t(want - done), off_t(offset + begin + done));
      if (got < 0 && errno == EINTR) continue;
      if (got <= 0) throw cannot(got == 0 ? "the file ends before them: truncated?" : std::strerror(errno));
      done += uint64_t(got);
    }
    r += n;
  }
  if (!TIFFIsByteSwapped(tif_)) return;
  const tmsize_t samples = tmsize_t(out.total());
  switch (out.elemSize()) {
    case 2: TIFFSwabArrayOfShort(reinterpret_cast<uint16_t*>(out.data), samples); break;
    case 4: TIFFSwabArrayOfLong(reinterpret_cast<uint32_t*>(out.data), samples); break;
    case 8: TIFFSwabArrayOfDouble(reinterpret_cast<double*>(out.data), samples); break;
    default: break;  // bytes
  }
}

// The bytes of one of `out`'s rows, which must be the current page's.
size_t TiffStack::checked_row_bytes(const std::string& where, const cv::Mat& out) {
  const size_t row_bytes = out.cols * out.elemSize();
  if (size_t(TIFFScanlineSize64(tif_)) != row_bytes) throw InputError(where + ": unexpected scanline size");
  return row_bytes;
}

// The current page's rows per strip, in 1..height (absent: one strip).
int TiffStack::rows_per_strip(int height) {
  uint32_t rows = 0;
  TIFFGetFieldDefaulted(tif_, TIFFTAG_ROWSPERSTRIP, &rows);
  return int(std::min<uint32_t>(std::max<uint32_t>(rows, 1), uint32_t(height)));
}

// Strips are whole rows: each decodes straight into its rows of `out`.
void TiffStack::read_strips(const std::string& where, cv::Mat& out) {
  const size_t row_bytes = checked_row_bytes(where, out);
  const uint32_t per_strip = uint32_t(rows_per_strip(out.rows));
  const uint32_t strips = TIFFNumberOfStrips(tif_);
  for (uint32_t s = 0; s < strips; ++s) {
    const int r0 = int(s * per_strip);
    if (r0 >= out.rows) break;
    const int n = std::min<int>(int(per_strip), out.rows - r0);
    last_error_.clear();
    const tmsize_t want = tmsize_t(n * row_bytes);
    const tmsize_t got = TIFFReadEncodedStrip(tif_, s, out.ptr(r0), want);
    if (got != want)
      throw InputError(where + ": cannot decode rows " + std::to_string(r0) + "-" + std::to_string(r0 + n - 1) +
                       " (truncated or corrupt?)" + detail(last_error_));
  }
}

// Tiles may overhang the image; each is decoded into a scratch tile and its
// inside part copied.
void TiffStack::read_tiles(const std::string& where, cv::Mat& out) {
  uint32_t tw = 0, th = 0;
  TIFFGetField(tif_, TIFFTAG_TILEWIDTH, &tw);
  TIFFGetField(tif_, TIFFTAG_TILELENGTH, &th);
  if (tw == 0 || th == 0) throw InputError(where + ": tiled page without a tile size");
  tile_.create(int(th), int(tw), out.type());
  const tmsize_t tile_bytes = tmsize_t(tile_.total() * tile_.elemSize());
  for (uint32_t y = 0; y < uint32_t(out.rows); y += th)
    for (uint32_t x = 0; x < uint32_t(out.cols); x += tw) {
      last_error_.clear();
      if (TIFFReadEncodedTile(tif_, TIFFComputeTile(tif_, x, y, 0, 0), tile_.data, tile_bytes) < 0)
        throw InputError(where + ": cannot decode the tile at (x=" + std::to_string(x) + ", y=" + std::to_string(y) +
                         ") (truncated or corrupt?)" + detail(last_error_));
      const cv::Rect inside(int(x), int(y), std::min<int>(int(tw), out.cols - int(x)), std::min<int>(int(th), out.rows - int(y)));
      tile_(cv::Rect(0, 0, inside.width, inside.height)).copyTo(out(inside));
    }
}

TiffWriter::TiffWriter(const std::string& path, bool big) : path_(path) {
  tif_ = open_tiff(path, big ? "w8" : "w", &last_error_);
  if (!tif_) throw RunError("could not create " + path + detail(last_error_));
}

TiffWriter::~TiffWriter() {
  if (tif_) TIFFClose(tif_);
}

void TiffWriter::write(const cv::Mat& page) {
  CV_Assert(tif_ && page.channels() == 1);
  uint16_t bits = 0, format = SAMPLEFORMAT_UINT;
  switch (page.depth()) {
    case CV_8U: bits = 8; break;
    case CV_16U: bits = 16; break;
    case CV_16S: bits = 16, format = SAMPLEFORMAT_INT; break;
    case CV_32F: bits = 32, format = SAMPLEFORMAT_IEEEFP; break;
    case CV_64F: bits = 64, format = SAMPLEFORMAT_IEEEFP; break;
    default: throw RunError("TIFF writer: unsupported pixel type");
  }
  TIFFSetField(tif_, TIFFTAG_IMAGEWIDTH, uint32_t(page.cols));
  TIFFSetField(tif_, TIFFTAG_IMAGELENGTH, uint32_t(page.rows));
  TIFFSetField(tif_, TIFFTAG_SAMPLESPERPIXEL, uint16_t(1));
  TIFFSetField(tif_, TIFFTAG_BITSPERSAMPLE, bits);
  TIFFSetField(tif_, TIFFTAG_SAMPLEFORMAT, format);
  TIFFSetField(tif_, TIFFTAG_PHOTOMETRIC, uint16_t(PHOTOMETRIC_MINISBLACK));
  TIFFSetField(tif_, TIFFTAG_PLANARCONFIG, uint16_t(PLANARCONFIG_CONTIG));
  TIFFSetField(tif_, TIFFTAG_COMPRESSION, uint16_t(COMPRESSION_NONE));
  TIFFSetField(tif_, TIFFTAG_ROWSPERSTRIP, uint32_t(page.rows));
  TIFFSetField(tif_, TIFFTAG_SUBFILETYPE, uint32_t(FILETYPE_PAGE));
  const cv::Mat c = page.isContinuous() ? page : page.clone();
  last_error_.clear();
  const tmsize_t bytes = tmsize_t(c.total() * c.elemSize());
  if (TIFFWriteEncodedStrip(tif_, 0, const_cast<uchar*>(c.data), bytes) != bytes || !TIFFWriteDirectory(tif_))
    throw RunError("could not write a page to " + path_ + detail(last_error_));
}

void TiffWriter::close() {
  if (!tif_) return;
  TIFF* t = tif_;
  tif_ = nullptr;
  last_error_.clear();
  TIFFClose(t);
  if (!last_error_.empty()) throw RunError("could not complete " + path_ + ": " + last_error_);
}

bool needs_bigtiff(double page_bytes, size_t count) { return page_bytes * double(count) > 3.9e9; }

void write_tiff_pages(const std::string& path, size_t count, const std::function<cv::Mat(size_t)>& page, bool big) {
  write_atomically(path, [&](const std::string& tmp) {
    std::unique_ptr<TiffWriter> w;
    for (size_t k = 0; k < count; ++k) {
      const cv::Mat p = page(k);
      if (!w) w = std::make_unique<TiffWriter>(tmp, big || needs_bigtiff(double(p.total() * p.elemSize()), count));
      w->write(p);
    }
    if (!w) throw RunError("could not write " + path + ": no pages");
    w->close();
  });
}

}  // namespace iic
