// File I/O and configs: round trips, ROI, errors that name what is wrong.
#include <gtest/gtest.h>

#ifdef __GLIBC__
#include <malloc.h>
#endif

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>

#include <opencv2/imgcodecs.hpp>

#include "io/plot.h"
#include "io/atomic_file.h"
#include "io/config.h"
#include "io/error.h"
#include "io/heap_reuse.h"
#include "io/image_io.h"
#include "io/roi.h"
#include "test_util.h"

using namespace iic;
using iic::test::TempDir;

#ifdef __GLIBC__
TEST(HeapReuse, BlocksOfMegabytesComeFromTheHeapNotMmap) {
#if defined(__SANITIZE_ADDRESS__)
  GTEST_SKIP() << "ASan's allocator replaces glibc's malloc: there is nothing to tune";
#endif
  ASSERT_TRUE(keep_freed_memory_for_reuse());  // every setting accepted (an over-large one is refused)
  EXPECT_TRUE(keep_freed_memory_for_reuse());   // idempotent
  const size_t before = mallinfo2().hblks;      // regions mmap'd for single blocks
  void* p = std::malloc(8 << 20);
  ASSERT_NE(p, nullptr);
  static_cast<volatile char*>(p)[0] = 1;
  EXPECT_EQ(mallinfo2().hblks, before);  // 8 MiB: below the raised threshold, from the heap
  std::free(p);
}
#endif

namespace {
bool huge_pages_on_request() {
  std::ifstream sys("/sys/kernel/mm/transparent_hugepage/enabled");
  std::string mode;
  std::getline(sys, mode);
  return mode.find("[madvise]") != std::string::npos || mode.find("[always]") != std::string::npos;
}
bool aligned_to_huge_page(const void* p) { return reinterpret_cast<uintptr_t>(p) % HugePageBlock::kHugePage == 0; }
}  // namespace

TEST(HeapReuse, AHugePageBlockIsAlignedZeroFilledAndMovable) {
  HugePageBlock block((5 << 20) + 3);  // not a whole number of huge pages: rounded up inside
  ASSERT_NE(block.data(), nullptr);
  EXPECT_TRUE(aligned_to_huge_page(block.data()));
  EXPECT_EQ(block.size(), size_t(5 << 20) + 3);
  auto* bytes = static_cast<unsigned char*>(block.data());
  EXPECT_EQ(std::count(bytes, bytes + block.size(), 0), long(block.size()));
  std::fill(bytes, bytes + block.size(), 0xab);  // all of it writable
  if (huge_pages_on_request()) {
    EXPECT_TRUE(block.huge_pages());
  }
  HugePageBlock moved(std::move(block));
  EXPECT_EQ(block.data(), nullptr);
  EXPECT_EQ(moved.data(), bytes);
  EXPECT_EQ(moved.size(), size_t(5 << 20) + 3);
  EXPECT_EQ(static_cast<unsigned char*>(moved.data())[moved.size() - 1], 0xab);
}

TEST(HeapReuse, MatsFromTheHugePageAllocatorBehaveAsOpenCvsOwn) {
  cv::Mat m;
  m.allocator = huge_page_allocator();
  m.create(300, 401, CV_16U);
  ASSERT_TRUE(m.isContinuous());
  EXPECT_TRUE(aligned_to_huge_page(m.data));
  EXPECT_EQ(m.step[0], 401 * sizeof(uint16_t));
  cv::randu(m, 0, 4096);
  const uchar* data = m.data;
  m.create(300, 401, CV_16U);  // same size and type: the same memory
  EXPECT_EQ(m.data, data);
  cv::Mat shared = m;  // reference counted as any Mat
  const cv::Mat copy = m.clone();
  m.release();
  EXPECT_EQ(cv::norm(shared, copy, cv::NORM_INF), 0.0);
  shared.release();  // the last reference unmaps the block (ASan builds would flag a leak or a double free)
  m.create(20, 30, CV_64F);  // the allocator stays with the Mat
  EXPECT_TRUE(aligned_to_huge_page(m.data));
}

TEST(ImageIo, Float32TiffRoundTripIsBitExact) {
  TempDir d;
  cv::Mat m = iic::test::random_image(37, 53, 1, -1e6, 1e6);
  cv::Mat f32;
  m.convertTo(f32, CV_32F);
  f32.at<float>(3, 4) = 1.17549435e-38f;  // smallest normal
  f32.at<float>(5, 6) = -0.0f;
  cv::Mat expected;
  f32.convertTo(expected, CV_64F);
  write_tiff_f32(d / "a.tiff", expected);
  const cv::Mat back = read_image(d / "a.tiff");
  ASSERT_EQ(back.size(), expected.size());
  for (int r = 0; r < back.rows; ++r)
    for (int c = 0; c < back.cols; ++c) ASSERT_EQ(float(back.at<double>(r, c)), f32.at<float>(r, c)) << r << "," << c;
}

TEST(ImageIo, Reads16BitAnd8BitRawValues) {
  TempDir d;
  cv::Mat u16(10, 12, CV_16U);
  for (int i = 0; i < 120; ++i) u16.at<uint16_t>(i / 12, i % 12) = uint16_t(i * 500);
  ASSERT_TRUE(cv::imwrite(d / "a16.tiff", u16));
  ASSERT_TRUE(cv::imwrite(d / "a16.png", u16));
  cv::Mat u8(4, 5, CV_8U, cv::Scalar(200));
  ASSERT_TRUE(cv::imwrite(d / "a8.png", u8));
  for (const char* f : {"a16.tiff", "a16.png"}) {
    const cv::Mat m = read_image(d / f);
    EXPECT_EQ(m.at<double>(11 / 12, 11 % 12), 11 * 500.0) << f;
    EXPECT_EQ(m.at<double>(9, 11), 119 * 500.0) << f;
  }
  EXPECT_EQ(read_image(d / "a8.png").at<double>(2, 3), 200.0);
}

TEST(ImageIo, MultiPageStackStreamsEveryPage) {
  TempDir d;
  std::vector<cv::Mat> pages;
  for (int k = 0; k < 3; ++k) pages.push_back(cv::Mat(6, 7, CV_64F, cv::Scalar(100 * (k + 1))));
  write_tiff_stack(d / "s.tiff", pages, true);
  write_tiff_stack(d / "f.tiff", pages, false);
  for (const char* f : {"s.tiff", "f.tiff"}) {
    FrameSource src({d / f});
    ASSERT_EQ(src.size(), 3u) << f;
    for (size_t k = 0; k < 3; ++k) EXPECT_EQ(src.read(k).at<double>(2, 2), 100.0 * (k + 1)) << f;
    // Where one image is expected, a stack is an error, not its first page.
    try {
      read_image(d / f);
      ADD_FAILURE() << f << ": a 3-page stack was read as one image";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("holds 3 pages"), std::string::npos) << e.what();
    }
  }
  write_tiff_stack(d / "one.tiff", {pages[1]}, true);
  EXPECT_EQ(read_image(d / "one.tiff").at<double>(2, 2), 200.0);
}

TEST(ImageIo, FolderOfFramesIsSortedAndEmptyFolderIsAnError) {
  TempDir d;
  std::filesystem::create_directories(d / "frames");
  std::filesystem::create_directories(d / "empty");
  for (int k = 2; k >= 0; --k) write_tiff_f32(d / ("frames/f" + std::to_string(k) + ".tiff"), cv::Mat(4, 4, CV_64F, cv::Scalar(k)));
  FrameSource src({d / "frames"});
  ASSERT_EQ(src.size(), 3u);
  EXPECT_EQ(src.read(0).at<double>(0, 0), 0.0);
  EXPECT_EQ(src.read(2).at<double>(0, 0), 2.0);
  EXPECT_THROW(FrameSource({d / "empty"}), InputError);
}

TEST(ImageIo, RoiCropsAndRejectsOutside) {
  TempDir d;
  cv::Mat m(20, 30, CV_64F);
  for (int r = 0; r < 20; ++r)
    for (int c = 0; c < 30; ++c) m.at<double>(r, c) = r * 100 + c;
  write_tiff_f32(d / "m.tiff", m);
  const cv::Mat roi = read_image(d / "m.tiff", parse_roi("5,2,10,3"));
  ASSERT_EQ(roi.size(), cv::Size(10, 3));
  EXPECT_EQ(roi.at<double>(0, 0), 205.0);
  EXPECT_EQ(roi.at<double>(2, 9), 414.0);
  EXPECT_THROW(read_image(d / "m.tiff", parse_roi("25,0,10,3")), InputError);
  EXPECT_THROW(parse_roi("1,2,3"), InputError);
  EXPECT_THROW(parse_roi("a,b,c,d"), InputError);
  EXPECT_THROW(parse_roi("0,0,0,5"), InputError);
}

TEST(ImageIo, CorruptTruncatedAndMissingFilesAreInputErrors) {
  TempDir d;
  write_tiff_f32(d / "good.tiff", iic::test::random_image(64, 64, 3));
  std::string bytes = iic::test::read_file(d / "good.tiff");
  iic::test::write_file(d / "trunc.tiff", bytes.substr(0, bytes.size() / 3));
  iic::test::write_file(d / "garbage.png", "this is not a png at all");
  iic::test::write_file(d / "empty.tiff", "");
  for (const char* f : {"trunc.tiff", "garbage.png", "empty.tiff", "missing.tiff"}) {
    try {
      read_image(d / f);
      // A truncated TIFF may still decode its first strips; then it must be finite.
      if (std::string(f) == "trunc.tiff") continue;
      ADD_FAILURE() << f << " was accepted";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(f), std::string::npos) << "message should name the file: " << e.what();
    }
  }
}

TEST(ImageIo, NonFiniteValuesAreNamed) {
  cv::Mat m = cv::Mat::zeros(4, 4, CV_64F);
  m.at<double>(2, 3) = std::numeric_limits<double>::quiet_NaN();
  try {
    require_finite(m, "x.tiff");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("x=3, y=2"), std::string::npos) << e.what();
  }
}

TEST(ImageIo, AtomicWriteLeavesNoTemporaryAndKeepsOldFileOnFailure) {
  TempDir d;
  write_text_atomically(d / "a.txt", "first");
  EXPECT_THROW(write_atomically(d / "a.txt", [](const std::string& tmp) {
                 iic::test::write_file(tmp, "half");
                 throw RunError("simulated failure");
               }),
               RunError);
  EXPECT_EQ(iic::test::read_file(d / "a.txt"), "first");
  int files = 0;
  for (const auto& e : std::filesystem::directory_iterator(d.str())) ++files, (void)e;
  EXPECT_EQ(files, 1);
}

TEST(ImageIo, PreviewMappings) {
  cv::Mat m(1, 3, CV_64F);
  m.at<double>(0, 0) = 0, m.at<double>(0, 1) = 0.25, m.at<double>(0, 2) = 1;
  PreviewOptions lin, sq;
  sq.contrast = Contrast::kSqrt;
  EXPECT_EQ(to_preview_8u(m, lin).at<uint8_t>(0, 1), 64);
  EXPECT_EQ(to_preview_8u(m, sq).at<uint8_t>(0, 1), 128);
  EXPECT_EQ(to_preview_8u(m, sq).at<uint8_t>(0, 2), 255);
  EXPECT_THROW(parse_contrast("gamma"), InputError);
  // A mask on a fixed scale: all used is all white (not stretched to black).
  EXPECT_EQ(cv::countNonZero(mask_preview_8u(cv::Mat::ones(4, 4, CV_64F)) == 255), 16);
  cv::Mat mask = cv::Mat::ones(4, 4, CV_64F);
  mask.at<double>(1, 2) = 0;
  EXPECT_EQ(mask_preview_8u(mask).at<uint8_t>(1, 2), 0);
  EXPECT_EQ(mask_preview_8u(mask).at<uint8_t>(0, 0), 255);
}

TEST(Config, ReadsTypedValuesAndOverrides) {
  Config c = Config::from_string("scene:\n  t: [-0.78, 0, 0.86]\n  wavelength: 532e-9\ndip:\n  loss: ssim\n", "s.yaml");
  c.set("scene.t.x=-0.5");
  c.set("dip.iterations=20");
  c.set("new.section.value=[1,2]");
  const auto t = c.section("scene").get_doubles("t", 3, {});
  EXPECT_DOUBLE_EQ(t[0], -0.5);
  EXPECT_DOUBLE_EQ(t[2], 0.86);
  EXPECT_DOUBLE_EQ(c.section("scene").get_double("wavelength", 0), 532e-9);
  EXPECT_EQ(c.section("dip").get_int("iterations", 0), 20);
  EXPECT_EQ(c.section("new.section").get_doubles("value", 2, {}).at(1), 2.0);
  // The resolved dump parses back to the same values.
  const Config back = Config::from_string(c.dump());
  EXPECT_DOUBLE_EQ(back.section("scene").get_doubles("t", 3, {})[0], -0.5);
}

TEST(Config, ErrorsNameFileLineKeyAndExpectation) {
  const Config c = Config::from_string("scene:\n  t: [1, 2]\n  wavelength: green\n", "bad.yaml");
  try {
    c.section("scene").get_doubles("t", 3, {});
    FAIL();
  } catch (const InputError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("bad.yaml:2"), std::string::npos) << m;
    EXPECT_NE(m.find("scene.t"), std::string::npos) << m;
    EXPECT_NE(m.find("list of 3 numbers"), std::string::npos) << m;
  }
  try {
    c.section("scene").get_double("wavelength", 0);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("bad.yaml:3"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("'green'"), std::string::npos) << e.what();
  }
  EXPECT_THROW(c.section("scene").require_double("pupil_magnification"), InputError);
}

TEST(Config, UnknownKeySuggestsClosest) {
  const Config c = Config::from_string("scene:\n  wavelenght: 1e-6\n", "k.yaml");
  try {
    c.section("scene").check_keys({"wavelength", "t", "R"});
    FAIL();
  } catch (const InputError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("unknown key 'scene.wavelenght'"), std::string::npos) << m;
    EXPECT_NE(m.find("did you mean 'wavelength'"), std::string::npos) << m;
    EXPECT_NE(m.find("k.yaml:2"), std::string::npos) << m;
  }
  // A typo given by --set is blamed on --set, not on the file (nor on the
  // defaults when there is no file).
  auto message = [](Config cfg) {
    cfg.set("simulate.photon=10");
    try {
      cfg.section("simulate").check_keys({"photons"});
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  const std::string in_file = message(Config::from_string("simulate:\n  photons: 1\n", "s.yaml"));
  EXPECT_NE(in_file.find("s.yaml (from --set 'simulate.photon=10'): unknown key 'simulate.photon'"), std::string::npos)
      << in_file;
  const std::string no_file = message(Config());
  EXPECT_EQ(no_file.rfind("--set 'simulate.photon=10': unknown key 'simulate.photon'", 0), 0u) << no_file;
}

TEST(Config, ABadValueGivenBySetIsBlamedOnSet) {
  // A --set value is parsed on its own: its line 1 is not the file's line 1.
  Config c = Config::from_string("\n\nsimulate:\n  photons: 1\n", "s.yaml");
  c.set("simulate.photons=abc");
  c.set("simulate.tiles=[4, x]");
  try {
    c.section("simulate").get_double("photons", 0);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.what()).rfind("s.yaml (from --set 'simulate.photons=abc'): key 'simulate.photons': expected a number", 0), 0u)
        << e.what();
  }
  try {
    c.section("simulate").get_doubles("tiles", 2, {});
    FAIL();
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.what()).rfind("s.yaml (from --set 'simulate.tiles=[4, x]'): key 'simulate.tiles'", 0), 0u) << e.what();
  }
  // Values of the file keep their line.
  const Config f = Config::from_string("\n\nsimulate:\n  photons: abc\n", "s.yaml");
  EXPECT_THROW(
      {
        try {
          f.section("simulate").get_double("photons", 0);
        } catch (const InputError& e) {
          EXPECT_NE(std::string(e.what()).find("s.yaml:4"), std::string::npos) << e.what();
          throw;
        }
      },
      InputError);
}

TEST(Config, ARangeErrorNamesWhereItsValueWasGiven) {
  Config c = Config::from_string("dip:\n  lr: -1\n", "r.yaml");
  c.set("hio.beta=3");
  EXPECT_EQ(c.locate("dip.lr: must be > 0"), "r.yaml:2: key 'dip.lr': must be > 0");
  EXPECT_EQ(c.locate("hio.beta: must be in (0, 2]"), "r.yaml (from --set 'hio.beta=3'): key 'hio.beta': must be in (0, 2]");
  // A key not given (a default, or a message about no key) is left as it is.
  EXPECT_EQ(c.locate("dip.tv: must be >= 0"), "dip.tv: must be >= 0");
  EXPECT_EQ(c.locate("dip: the autocorrelation has no positive value"), "dip: the autocorrelation has no positive value");
  EXPECT_EQ(c.locate("no colon here"), "no colon here");
}

TEST(Config, SyntaxErrorsAndBadOverrides) {
  EXPECT_THROW(Config::from_string("a: [1, 2\n", "x.yaml"), InputError);
  EXPECT_THROW(Config::from_string("- just\n- a list\n", "x.yaml"), InputError);
  Config c = Config::from_string("scene:\n  t: [1, 2, 3]\n");
  EXPECT_THROW(c.set("noequals"), InputError);
  EXPECT_THROW(c.set("scene.t.w=1"), InputError);
  EXPECT_THROW(Config::load("/nonexistent/config.yaml"), InputError);
}

TEST(Config, AKeyGivenTwiceAndAnIntOutOfRangeAreErrors) {
  // yaml-cpp would answer with the first of two values; a cast to int would
  // wrap 99999999999 to 1215752191.
  for (const std::string yaml : {"scene:\n  t: [0, 0, 1]\n  t: [0, 0, 2]\n", "scene: {t: [0, 0, 1]}\nscene: {t: [0, 0, 2]}\n",
                                 "batch:\n  items:\n    - {a: 1, a: 2}\n"}) {
    try {
      Config::from_string(yaml, "dup.yaml");
      ADD_FAILURE() << yaml;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("is given twice"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("dup.yaml:"), std::string::npos) << e.what();
    }
  }
  EXPECT_NO_THROW(Config::from_string("a: {t: 1}\nb: {t: 1}\n"));  // the same key in two sections is fine
  const Config c = Config::from_string("hio:\n  iterations: 99999999999\n  starts: -4\n", "big.yaml");
  try {
    c.section("hio").get_int32("iterations", 0);
    ADD_FAILURE() << "99999999999 taken as an int";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("big.yaml:2"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("an integer in"), std::string::npos) << e.what();
  }
  EXPECT_EQ(c.section("hio").get_int("iterations", 0), 99999999999L);
  EXPECT_EQ(c.section("hio").get_int32("starts", 0), -4);
  EXPECT_EQ(c.section("hio").get_int32("absent", 7), 7);
  const Config far = Config::from_string("scene:\n  t: [0, 0, 1e999]\n", "far.yaml");
  try {
    far.section("scene").get_doubles("t", 3, {});
    ADD_FAILURE() << "1e999 taken as a number";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("element 3, '1e999', is not a finite number"), std::string::npos) << e.what();
  }
}

// Axis ticks are round numbers: 1, 2 or 5 x 10^k, near the asked count.
TEST(Plot, TickStepsAreRoundNumbers) {
  for (double range : {0.013, 0.7, 3.0, 8.2, 11.0, 64.0, 250.0, 9.9e5}) {
    const double step = round_tick_step(range, 4);
    const double mantissa = step / std::pow(10, std::floor(std::log10(step) + 1e-12));
    EXPECT_TRUE(std::abs(mantissa - 1) < 1e-9 || std::abs(mantissa - 2) < 1e-9 || std::abs(mantissa - 5) < 1e-9)
        << range << " -> " << step;
    EXPECT_GE(range / step, 2.5) << range;
    EXPECT_LE(range / step, 6.4) << range;
  }
  EXPECT_DOUBLE_EQ(round_tick_step(8.0, 4), 2.0);
  EXPECT_DOUBLE_EQ(round_tick_step(0.82, 4), 0.2);  // an error axis from 0.16 to 0.98: 0.2, 0.4, 0.6, 0.8
  EXPECT_DOUBLE_EQ(round_tick_step(0.0, 4), 1.0);  // degenerate: no crash
}
