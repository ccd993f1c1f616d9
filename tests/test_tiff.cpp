// Camera stacks from disk: libtiff's page-by-page reader (every pixel type,
// strips and tiles, BigTIFF, truncated files), folders in natural order,
// dark stacks, and the front end from files against the same frames in memory.
#include <gtest/gtest.h>

#include <tiffio.h>

#include <opencv2/imgcodecs.hpp>

#include <filesystem>
#include <fstream>

#include "io/error.h"
#include "io/image_io.h"
#include "io/tiff_stack.h"
#include "physics/frontend.h"
#include "test_util.h"

using namespace iic;
using iic::test::TempDir;

namespace {

// rows x cols of type `type`, pixel (r, c) = (r * cols + c + 7 * page) % modulus
// (minus an offset for signed types), exactly representable in every type.
cv::Mat pattern(int rows, int cols, int type, int page, int modulus = 4096) {
  cv::Mat m(rows, cols, CV_64F);
  const double offset = CV_MAT_DEPTH(type) == CV_16S ? 2000 : 0;
  for (int r = 0; r < rows; ++r)
    for (int c = 0; c < cols; ++c) m.at<double>(r, c) = double((r * cols + c + 7 * page) % modulus) - offset;
  cv::Mat out;
  m.convertTo(out, type);
  return out;
}

bool same(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() && cv::norm(a, b, cv::NORM_INF) == 0;
}

// An independent writer for the reader's other layouts: tiles and LZW.
void write_tiled_lzw(const std::string& path, const std::vector<cv::Mat>& pages, int tile) {
  TIFF* t = TIFFOpen(path.c_str(), "w");
  ASSERT_NE(t, nullptr);
  for (const cv::Mat& p : pages) {
    ASSERT_EQ(p.type(), CV_16UC1);
    TIFFSetField(t, TIFFTAG_IMAGEWIDTH, uint32_t(p.cols));
    TIFFSetField(t, TIFFTAG_IMAGELENGTH, uint32_t(p.rows));
    TIFFSetField(t, TIFFTAG_SAMPLESPERPIXEL, uint16_t(1));
    TIFFSetField(t, TIFFTAG_BITSPERSAMPLE, uint16_t(16));
    TIFFSetField(t, TIFFTAG_PHOTOMETRIC, uint16_t(PHOTOMETRIC_MINISBLACK));
    TIFFSetField(t, TIFFTAG_PLANARCONFIG, uint16_t(PLANARCONFIG_CONTIG));
    TIFFSetField(t, TIFFTAG_COMPRESSION, uint16_t(COMPRESSION_LZW));
    TIFFSetField(t, TIFFTAG_TILEWIDTH, uint32_t(tile));
    TIFFSetField(t, TIFFTAG_TILELENGTH, uint32_t(tile));
    cv::Mat buf(tile, tile, CV_16U);
    for (int y = 0; y < p.rows; y += tile)
      for (int x = 0; x < p.cols; x += tile) {
        buf.setTo(0);
        const cv::Rect in(x, y, std::min(tile, p.cols - x), std::min(tile, p.rows - y));
        p(in).copyTo(buf(cv::Rect(0, 0, in.width, in.height)));
        ASSERT_GE(TIFFWriteTile(t, buf.data, uint32_t(x), uint32_t(y), 0, 0), 0);
      }
    ASSERT_TRUE(TIFFWriteDirectory(t));
  }
  TIFFClose(t);
}

std::vector<cv::Mat> pages_of(int type, int count, int rows = 13, int cols = 17) {
  std::vector<cv::Mat> pages;
  for (int k = 0; k < count; ++k) pages.push_back(pattern(rows, cols, type, k));
  return pages;
}

}  // namespace

TEST(TiffStack, ReadsEveryPixelTypeExactlyIntoAReusedBuffer) {
  TempDir d;
  // 8-bit, 12 bits in 16, 16-bit, signed 16-bit, 32- and 64-bit float.
  const std::vector<std::pair<int, int>> kinds = {
      {CV_8U, 256}, {CV_16U, 4096}, {CV_16U, 65536}, {CV_16S, 4096}, {CV_32F, 4096}, {CV_64F, 4096}};
  for (const auto& [type, modulus] : kinds) {
    std::vector<cv::Mat> pages;
    for (int k = 0; k < 3; ++k) pages.push_back(pattern(13, 17, type, k, modulus));
    const std::string f = d / ("t" + std::to_string(type) + "_" + std::to_string(modulus) + ".tif");
    write_tiff_pages(f, pages.size(), [&](size_t k) { return pages[k]; });
    TiffStack s(f);
    ASSERT_EQ(s.pages(), 3u) << f;
    EXPECT_TRUE(s.streamable());
    cv::Mat buffer;
    const uchar* first = nullptr;
    for (size_t k : {0, 1, 2, 0}) {  // in order, then back to the start
      s.read(k, buffer);
      EXPECT_TRUE(same(buffer, pages[k])) << f << " page " << k;
      if (!first) first = buffer.data;
      EXPECT_EQ(buffer.data, first) << "the buffer was reallocated";
    }
  }
}

TEST(TiffStack, ReadsTiledCompressedPages) {
  TempDir d;
  const std::vector<cv::Mat> pages = pages_of(CV_16U, 2, 37, 45);  // tiles of 16 overhang both edges
  write_tiled_lzw(d / "tiled.tif", pages, 16);
  TiffStack s(d / "tiled.tif");
  ASSERT_EQ(s.pages(), 2u);
  cv::Mat buffer;
  for (size_t k = 0; k < 2; ++k) {
    s.read(k, buffer);
    EXPECT_TRUE(same(buffer, pages[k])) << k;
  }
}

TEST(TiffStack, BigTiffRoundTripsAndIsBigTiffOnDisk) {
  TempDir d;
  const std::vector<cv::Mat> pages = pages_of(CV_16U, 4);
  write_tiff_pages(d / "big.tif", pages.size(), [&](size_t k) { return pages[k]; }, /*big=*/true);
  const std::string head = iic::test::read_file(d / "big.tif").substr(0, 4);
  EXPECT_EQ(head[2], 43) << "BigTIFF's version number is 43 (classic TIFF: 42)";
  FrameSource src({d / "big.tif"});
  ASSERT_EQ(src.size(), 4u);
  cv::Mat buffer;
  for (size_t k = 0; k < 4; ++k) EXPECT_TRUE(same(src.read_native(k, buffer), pages[k])) << k;
  EXPECT_EQ(src.name(2), (d / "big.tif") + "[2]");
}

TEST(TiffStack, ATruncatedStackIsAnErrorNamingTheFileAndPage) {
  TempDir d;
  const std::vector<cv::Mat> pages = pages_of(CV_16U, 6, 40, 50);
  write_tiff_pages(d / "big.tif", pages.size(), [&](size_t k) { return pages[k]; }, /*big=*/true);
  const std::string whole = iic::test::read_file(d / "big.tif");
  // Cut inside page 3's pixels: pages 0-2 are whole, the rest is gone.
  const size_t page_bytes = 40 * 50 * 2;
  iic::test::write_file(d / "cut.tif", whole.substr(0, 3 * page_bytes + page_bytes / 2 + 16));
  try {
    FrameSource src({d / "cut.tif"});
    FAIL() << "a truncated stack was accepted with " << src.size() << " pages";
  } catch (const InputError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find(d / "cut.tif"), std::string::npos) << m;
    EXPECT_NE(m.find("page 3"), std::string::npos) << m;
  }
  iic::test::write_file(d / "stub.tif", whole.substr(0, 6));
  EXPECT_THROW(FrameSource({d / "stub.tif"}), InputError);
}

TEST(TiffStack, CorruptPixelDataIsAnErrorNamingTheFileAndPage) {
  TempDir d;
  const std::vector<cv::Mat> pages = pages_of(CV_16U, 3, 64, 64);
  write_tiled_lzw(d / "lzw.tif", pages, 64);
  std::string bytes = iic::test::read_file(d / "lzw.tif");
  // Find page 1's compressed tile by decoding the directories, then overwrite it.
  TIFF* t = TIFFOpen((d / "lzw.tif").c_str(), "r");
  ASSERT_TRUE(TIFFSetDirectory(t, 1));
  uint64_t* offsets = nullptr;
  ASSERT_TRUE(TIFFGetField(t, TIFFTAG_TILEOFFSETS, &offsets));
  const uint64_t at = offsets[0];
  TIFFClose(t);
  for (size_t i = at; i < at + 64 && i < bytes.size(); ++i) bytes[i] = char(0xff);
  iic::test::write_file(d / "bad.tif", bytes);
  TiffStack s(d / "bad.tif");
  ASSERT_EQ(s.pages(), 3u);
  cv::Mat buffer;
  s.read(0, buffer);
  EXPECT_TRUE(same(buffer, pages[0]));
  try {
    s.read(1, buffer);
    FAIL() << "corrupt pixel data were accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find((d / "bad.tif") + " page 1"), std::string::npos) << e.what();
  }
}

TEST(FrameSource, AFolderIsReadInNaturalOrder) {
  TempDir d;
  std::filesystem::create_directories(d / "frames");
  for (int k : {10, 2, 1}) {
    const cv::Mat p(4, 4, CV_16U, cv::Scalar(k));
    write_tiff_pages(d / ("frames/frame" + std::to_string(k) + ".tif"), 1, [&](size_t) { return p; });
  }
  FrameSource src({d / "frames"});
  ASSERT_EQ(src.size(), 3u);
  EXPECT_EQ(src.read(0).at<double>(0, 0), 1.0);
  EXPECT_EQ(src.read(1).at<double>(0, 0), 2.0);
  EXPECT_EQ(src.read(2).at<double>(0, 0), 10.0);
}

TEST(FrameSource, ADarkStackIsAveragedOverTheRoi) {
  TempDir d;
  std::vector<cv::Mat> dark;
  for (int k = 0; k < 3; ++k) dark.push_back(cv::Mat(10, 12, CV_16U, cv::Scalar(10 * (k + 1))));
  dark[1].at<uint16_t>(3, 4) = 80;  // inside the ROI
  write_tiff_pages(d / "dark.tif", dark.size(), [&](size_t k) { return dark[k]; });
  const cv::Mat mean = mean_frame(FrameSource({d / "dark.tif"}, cv::Rect(2, 1, 6, 5)));
  ASSERT_EQ(mean.size(), cv::Size(6, 5));
  EXPECT_EQ(mean.type(), CV_64FC1);
  EXPECT_DOUBLE_EQ(mean.at<double>(0, 0), 20.0);
  EXPECT_DOUBLE_EQ(mean.at<double>(2, 2), (10.0 + 80.0 + 30.0) / 3);
}

// The streamed estimate (16-bit pages handed over band by band: read
// straight from an uncompressed BigTIFF, or decoded whole from a tiled LZW
// stack and from a folder of PNGs; read ahead on another thread, an ROI,
// converted tile by tile, a dark stack subtracted there) is the in-memory
// estimate of the same frames, bit for bit: both convert the same integers
// to the same doubles and subtract in the same order.
TEST(FrontEnd, FromFilesOnDiskEqualsTheSameFramesInMemory) {
  TempDir d;
  std::vector<cv::Mat> frames;
  for (int k = 0; k < 5; ++k) {
    cv::Mat f;
    iic::test::random_image(70, 90, 30 + k, 0, 4095).convertTo(f, CV_16U);
    frames.push_back(f);
  }
  const cv::Mat dark_page(70, 90, CV_16U, cv::Scalar(17));
  write_tiff_pages(d / "stack.tif", frames.size(), [&](size_t k) { return frames[k]; }, /*big=*/true);
  write_tiled_lzw(d / "lzw.tif", frames, 16);
  std::filesystem::create_directories(d / "png");
  for (size_t k = 0; k < frames.size(); ++k)
    ASSERT_TRUE(cv::imwrite(d / ("png/frame" + std::to_string(k) + ".png"), frames[k]));
  write_tiff_pages(d / "dark.tif", 2, [&](size_t) { return dark_page; });
  const cv::Rect roi(3, 5, 80, 60);
  FrontEndOptions fo;
  fo.fft_plan = "estimate";
  fo.subimage = 25;
  fo.threads = 2;
  fo.dark = mean_frame(FrameSource({d / "dark.tif"}, roi));
  FrontEnd in_memory(fo);
  for (const cv::Mat& f : frames) {
    cv::Mat f64;
    f(roi).convertTo(f64, CV_64F);
    in_memory.add_frame(f64);
  }
  const FrontEndResult a = in_memory.finish();
  for (const std::string& path : {d / "stack.tif", d / "lzw.tif", d / "png"}) {
    FrontEnd from_disk(fo);
    FrameSource src({path}, roi);
    from_disk.add_frames(src.size(), frame_rows(src));
    const FrontEndResult b = from_disk.finish();
    EXPECT_EQ(b.frames, 5) << path;
    EXPECT_EQ(b.subimages, a.subimages) << path;
    EXPECT_EQ(cv::norm(a.autocorr, b.autocorr, cv::NORM_INF), 0.0) << path;
    EXPECT_EQ(cv::norm(a.power_spectrum, b.power_spectrum, cv::NORM_INF), 0.0) << path;
  }
}

namespace {
// A TIFF written by hand the way many camera and ImageJ writers lay it out:
// the directory first, then the pixels in strips of `rows_per_strip` rows,
// 16-bit, uncompressed, in either byte order ("II" little-, "MM" big-endian).
std::string ifd_first_tiff(const cv::Mat& page, int rows_per_strip, bool big_endian) {
  std::string out;
  auto put = [&](uint64_t v, int bytes) {
    for (int i = 0; i < bytes; ++i) out.push_back(char(big_endian ? v >> (8 * (bytes - 1 - i)) : v >> (8 * i)));
  };
  const int strips = (page.rows + rows_per_strip - 1) / rows_per_strip, entries = 9;
  const uint32_t ifd = 8, arrays = ifd + 2 + 12 * entries + 4, data = arrays + (strips > 1 ? 8 * uint32_t(strips) : 0);
  out += big_endian ? "MM" : "II";
  put(42, 2), put(ifd, 4);
  put(entries, 2);
  auto entry = [&](int tag, int type, uint32_t count, uint32_t value) {
    put(uint64_t(tag), 2), put(uint64_t(type), 2), put(count, 4);
    if (type == 3 && count == 1) put(value, 2), put(0, 2);  // a SHORT sits in the first two bytes
    else put(value, 4);
  };
  const uint32_t row_bytes = uint32_t(page.cols) * 2;
  entry(256, 4, 1, uint32_t(page.cols));    // ImageWidth
  entry(257, 4, 1, uint32_t(page.rows));    // ImageLength
  entry(258, 3, 1, 16);                     // BitsPerSample
  entry(259, 3, 1, 1);                      // Compression: none
  entry(262, 3, 1, 1);                      // Photometric: black is zero
  entry(273, 4, uint32_t(strips), strips == 1 ? data : arrays);  // StripOffsets
  entry(277, 3, 1, 1);                      // SamplesPerPixel
  entry(278, 4, 1, uint32_t(rows_per_strip));  // RowsPerStrip
  entry(279, 4, uint32_t(strips), strips == 1 ? row_bytes * uint32_t(page.rows) : arrays + 4 * uint32_t(strips));
  put(0, 4);  // no next directory
  if (strips > 1) {
    for (int s = 0; s < strips; ++s) put(data + uint32_t(s * rows_per_strip) * row_bytes, 4);
    for (int s = 0; s < strips; ++s) put(uint64_t(std::min(rows_per_strip, page.rows - s * rows_per_strip)) * row_bytes, 4);
  }
  for (int r = 0; r < page.rows; ++r)
    for (int c = 0; c < page.cols; ++c) put(page.at<uint16_t>(r, c), 2);
  return out;
}
}  // namespace

// Rows read straight from the file: from the strips they touch, in either
// byte order, the same as libtiff's own decode; a file cut inside its pixel
// data (its directory intact) is an error naming the file, the page and the
// rows, for exactly the rows that are missing.
TEST(TiffStack, RowsAreReadStraightFromUncompressedStripsInEitherByteOrder) {
  TempDir d;
  const cv::Mat page = pattern(23, 11, CV_16U, 3, 65536);
  for (const bool big_endian : {false, true})
    for (const int rows_per_strip : {23, 4}) {
      const std::string f = d / ("p" + std::to_string(big_endian) + "_" + std::to_string(rows_per_strip) + ".tif");
      iic::test::write_file(f, ifd_first_tiff(page, rows_per_strip, big_endian));
      TiffStack s(f);
      ASSERT_EQ(s.pages(), 1u) << f;
      EXPECT_EQ(s.page_size(0), page.size());
      cv::Mat whole, rows;
      s.read(0, whole);
      EXPECT_TRUE(same(whole, page)) << f;
      for (const auto& [row0, n] : {std::pair{0, 23}, std::pair{3, 6}, std::pair{20, 3}, std::pair{7, 1}}) {
        s.read_rows(0, row0, n, rows);
        EXPECT_TRUE(same(rows, page.rowRange(row0, row0 + n))) << f << " rows " << row0 << "+" << n;
      }
      EXPECT_THROW(s.read_rows(0, 20, 4, rows), InputError);
    }
  // Cut in the middle of row 13: rows 0-12 are whole, the rest is gone.
  const std::string whole = ifd_first_tiff(page, 4, false);
  const size_t data = whole.size() - size_t(page.total()) * 2;
  iic::test::write_file(d / "cut.tif", whole.substr(0, data + 13 * 22 + 5));
  TiffStack s(d / "cut.tif");
  cv::Mat rows;
  s.read_rows(0, 0, 13, rows);
  EXPECT_TRUE(same(rows, page.rowRange(0, 13)));
  for (const auto& [row0, n] : {std::pair{10, 4}, std::pair{13, 1}, std::pair{20, 3}}) {
    try {
      s.read_rows(0, row0, n, rows);
      FAIL() << "rows " << row0 << "+" << n << " of a cut file were read";
    } catch (const InputError& e) {
      const std::string m = e.what();
      EXPECT_NE(m.find((d / "cut.tif") + " page 0: cannot read rows"), std::string::npos) << m;
    }
  }
}

TEST(FrontEnd, ANonFiniteFloatFrameIsAnErrorNamingThePage) {
  TempDir d;
  std::vector<cv::Mat> pages = pages_of(CV_32F, 3);
  pages[2].at<float>(4, 5) = std::numeric_limits<float>::quiet_NaN();
  write_tiff_pages(d / "f.tif", pages.size(), [&](size_t k) { return pages[k]; });
  FrameSource src({d / "f.tif"});
  cv::Mat buffer;
  EXPECT_NO_THROW(read_finite_frame(src, 1, buffer));
  try {
    read_finite_frame(src, 2, buffer);
    FAIL() << "a NaN pixel was accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("f.tif[2]: pixel (x=5, y=4) is NaN"), std::string::npos) << e.what();
  }
  // Band by band, the pixel is named in the frame's rows, not the band's.
  pages[2].at<float>(4, 5) = 0;
  pages[2].at<float>(8, 5) = std::numeric_limits<float>::infinity();
  write_tiff_pages(d / "g.tif", pages.size(), [&](size_t k) { return pages[k]; });
  FrontEndOptions fo;
  fo.fft_plan = "estimate";
  fo.subimage = 6;
  FrontEnd fe(fo);
  const FrameSource g({d / "g.tif"});
  try {
    fe.add_frames(g.size(), frame_rows(g));
    FAIL() << "an Inf pixel was accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("g.tif[2]: pixel (x=5, y=8) is Inf"), std::string::npos) << e.what();
  }
}
