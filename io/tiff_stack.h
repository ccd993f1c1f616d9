#pragma once
// Camera stacks through libtiff, one page (or band of rows) at a time:
// multi-page TIFF and BigTIFF (over 4 GB), 8- and 16-bit unsigned, 16-bit
// signed and 32/64-bit float samples, strips or tiles, any compression
// libtiff decodes. OpenCV's reader cannot do this: it decodes a whole
// multi-page file (or re-walks it for every page) into freshly allocated
// images, and cannot write BigTIFF.
#include <cstddef>
#include <cstdint>
#include <functional>
#include <mutex>
#include <string>

#include <opencv2/core.hpp>

typedef struct tiff TIFF;

namespace iic {

// Opens a TIFF and counts its pages without decoding them. Not copyable;
// reads are serialised (libtiff keeps one current page per handle).
class TiffStack {
 public:
  // Throws InputError naming the file (and the page, for a directory that
  // cannot be read: a truncated file) if it is not a readable TIFF.
  explicit TiffStack(const std::string& path);
  ~TiffStack();
  TiffStack(const TiffStack&) = delete;
  TiffStack& operator=(const TiffStack&) = delete;

  size_t pages() const { return pages_; }
  const std::string& path() const { return path_; }
  // True if every page is one sample per pixel of a supported type, so read()
  // can decode it (a colour or packed 12-bit file is not: see image_io).
  bool streamable() const { return streamable_; }

  // Decodes page `page` into `out` in the file's own pixel type (CV_8U,
  // CV_16U, CV_16S, CV_32F or CV_64F, one channel). `out` is reused: an
  // image of the same size and type is overwritten, not reallocated. Throws
  // InputError naming the file and page (e.g. "f.tif page 7: ...") for an
  // unsupported layout or data that cannot be decoded (truncated).
  void read(size_t page, cv::Mat& out);

  // Page `page`'s size (columns x rows), from its directory; the same
  // errors as read() for a page it cannot decode.
  cv::Size page_size(size_t page);

  // Rows [row0, row0 + rows) of page `page`, every column, into `out`
  // (reused as by read()). A page of uncompressed strips (what cameras and
  // iic write) is read straight from the file, these rows only, one read
  // per strip they touch, so a frame can be handed on band by band while
  // the rest of it is still on disk; any other page is decoded whole, once,
  // and its rows copied from that decode until another page is asked for.
  void read_rows(size_t page, int row0, int rows, cv::Mat& out);

 private:
  struct Page {
    int width = 0, height = 0, type = -1;
    bool raw = false;  // uncompressed strips: read_raw_rows can read any rows directly
  };
  void count_pages();
  void select(size_t page);  // makes `page` libtiff's current directory
  std::string open_page(size_t page);  // checks and selects `page`; returns "FILE page N" for messages
  size_t checked_row_bytes(const std::string& where, const cv::Mat& out);
  int rows_per_strip(int height);
  Page current_page(const std::string& where);  // the current page's layout, checked
  void decode(const Page& p, const std::string& where, cv::Mat& out);
  void read_strips(const std::string& where, cv::Mat& out);
  void read_tiles(const std::string& where, cv::Mat& out);
  void read_raw_rows(const std::string& where, int row0, int height, cv::Mat& out);

  std::string path_;
  TIFF* tif_ = nullptr;
  size_t pages_ = 0;
  size_t current_ = 0;
  bool streamable_ = true;
  cv::Mat tile_;  // one decoded tile, reused
  cv::Mat decoded_;                // read_rows' whole page where it cannot read rows directly
  size_t decoded_page_ = SIZE_MAX;  // which page decoded_ holds
  std::string last_error_;  // libtiff's last message for this handle
  std::mutex mutex_;
};

// Writes pages one at a time as an uncompressed TIFF, one strip per page
// (BigTIFF if `big`: classic TIFF's offsets end at 4 GB). Writes `path`
// itself: callers wrap it in write_atomically (write_tiff_pages does).
class TiffWriter {
 public:
  TiffWriter(const std::string& path, bool big);
  ~TiffWriter();
  TiffWriter(const TiffWriter&) = delete;
  TiffWriter& operator=(const TiffWriter&) = delete;

  // `page`: one channel of CV_8U, CV_16U, CV_16S, CV_32F or CV_64F.
  void write(const cv::Mat& page);
  void close();  // flushes; throws RunError if the file could not be completed

 private:
  std::string path_;
  TIFF* tif_ = nullptr;
  std::string last_error_;
};

// Whether `count` pages of `page_bytes` each need a BigTIFF: classic TIFF's
// 32-bit offsets end at 4 GB (less a margin for the directories).
bool needs_bigtiff(double page_bytes, size_t count);

// Pages 0..count-1 from page(k), written atomically to `path`; BigTIFF when
// needs_bigtiff, or if `big`.
void write_tiff_pages(const std::string& path, size_t count, const std::function<cv::Mat(size_t)>& page,
                      bool big = false);

}  // namespace iic
