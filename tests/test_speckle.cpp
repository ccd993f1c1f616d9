// Autocorrelation, the speckle front end and the simulator.
#include <gtest/gtest.h>

#include <array>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <thread>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "io/error.h"
#include "io/image_io.h"
#include "io/interrupt.h"
#include "physics/autocorr.h"
#include "physics/frontend.h"
#include "physics/glyphs.h"
#include "physics/simulator.h"
#include "test_util.h"

using namespace iic;

namespace {
// The front end's options in these tests: FFTW's estimate planner (no
// wisdom file from the tests), sub-image S, `threads` workers (0: all cores).
FrontEndOptions test_options(int subimage, int threads = 0) {
  FrontEndOptions fo;
  fo.fft_plan = "estimate";
  fo.subimage = subimage;
  fo.threads = threads;
  return fo;
}

// `count` random frames of `size`, seeds seed, seed + 1, ...
std::vector<cv::Mat> random_frames(int count, cv::Size size, int seed) {
  std::vector<cv::Mat> frames;
  for (int k = 0; k < count; ++k) frames.push_back(iic::test::random_image(size.height, size.width, seed + k));
  return frames;
}
}  // namespace

namespace {
double correlation(const cv::Mat& a, const cv::Mat& b) {
  cv::Scalar ma, sa, mb, sb;
  cv::meanStdDev(a, ma, sa);
  cv::meanStdDev(b, mb, sb);
  return cv::mean((a - ma[0]).mul(b - mb[0]))[0] / (sa[0] * sb[0]);
}

// Front-end estimate from `realizations` noiseless speckle sub-images,
// cropped to the object's (2N-1) lags. Its zero lag is 0 by construction:
// every realization has the same total intensity (Parseval), so
// mean |F I_k|^2 and |F mean I|^2 agree exactly there.
cv::Mat estimate(const cv::Mat& obj, int realizations, uint64_t seed, int S = 64) {
  SimulatorOptions so;
  so.subimage = S;
  so.tiles_x = so.tiles_y = 1;
  so.frames = realizations;
  so.bit_depth = 0;
  so.seed = seed;
  FrontEndOptions fo = test_options(S);
  FrontEnd fe(fo);
  simulate_frames(obj, so, [&](int, const cv::Mat& f) { fe.add_frame(f); });
  return crop_center(fe.finish().autocorr, 2 * obj.rows - 1, 2 * obj.cols - 1);
}

// min_s ||s est - exact|| / ||exact|| over every lag but zero; `est` is
// returned scaled by that s.
double error_off_zero_lag(cv::Mat& est, cv::Mat exact) {
  cv::Mat w = cv::Mat::ones(est.size(), CV_64F);
  w.at<double>(est.rows / 2, est.cols / 2) = 0;
  exact = exact.mul(w);
  const cv::Mat e = est.mul(w);
  const double s = e.dot(exact) / e.dot(e);
  est = s * e;
  return cv::norm(est - exact) / cv::norm(exact);
}
}  // namespace

TEST(Autocorr, FftEqualsDirectSummation) {
  for (auto [r, c] : {std::pair{1, 1}, {2, 2}, {5, 7}, {8, 8}, {15, 15}, {6, 11}}) {
    const cv::Mat a = iic::test::random_image(r, c, 7 + r * c, -1, 2);
    const cv::Mat f = autocorrelation(a), d = autocorrelation_direct(a);
    ASSERT_EQ(f.size(), cv::Size(2 * c - 1, 2 * r - 1));
    EXPECT_LT(iic::test::max_abs_diff(f, d), 1e-11 * cv::norm(d, cv::NORM_INF)) << r << "x" << c;
  }
}

TEST(Autocorr, SpectrumFloorLeavesExactDataAloneAndRemovesNoise) {
  const cv::Mat clean = autocorrelation(render_glyph("latin-F", 32));
  const FlooredSpectrum exact = floor_power_spectrum(clean, 2.0);
  EXPECT_EQ(exact.sigma, 0.0);
  EXPECT_LT(iic::test::max_abs_diff(exact.autocorr, clean), 1e-12 * cv::norm(clean, cv::NORM_INF));
  // Symmetric white noise of std s on M x M lags: each bin of the real
  // transform has standard deviation s * M.
  const double s = 0.01 * cv::norm(clean, cv::NORM_INF);
  const cv::Mat noisy = clean + iic::test::centrosymmetric_noise(clean.rows, s, 11);
  const FlooredSpectrum f = floor_power_spectrum(noisy, 2.0);
  EXPECT_NEAR(f.sigma, s * clean.rows, 0.2 * s * clean.rows);
  EXPECT_DOUBLE_EQ(f.floor, 2.0 * f.sigma);
  EXPECT_GT(f.zeroed_fraction, 0.3);
  const double before = cv::norm(noisy - clean), after = cv::norm(f.autocorr - clean);
  std::printf("error to the clean autocorrelation: %.4g before, %.4g after the floor\n", before, after);
  EXPECT_LT(after, 0.75 * before);  // measured 0.64 (0.4 for a 64 px glyph)
  EXPECT_LT(iic::test::max_abs_diff(f.autocorr, rotate180(f.autocorr)), 1e-12 * cv::norm(clean, cv::NORM_INF));
}

TEST(Autocorr, BandLimitLeavesExactDataAloneAndRemovesWhatTheNoiseHides) {
  // A smooth object (a blurred glyph, in a margin): its band stands well
  // above a 2 % noise floor, the pixel noise added to it does not.
  cv::Mat object = cv::Mat::zeros(32, 32, CV_64F);
  render_glyph("latin-F", 20).copyTo(object(cv::Rect(6, 6, 20, 20)));
  cv::GaussianBlur(object, object, cv::Size(0, 0), 1.5);
  const cv::Mat clean = autocorrelation(object);
  const cv::Mat pixel_noise = iic::test::gaussian_noise(object.rows, 0.1, 5);
  const cv::Mat noisy_image = object + pixel_noise;
  // Exact data carry every frequency: nothing is removed.
  const BandLimited exact = band_limit_to_spectrum(noisy_image, clean, 2.0);
  EXPECT_EQ(exact.sigma, 0.0);
  EXPECT_EQ(iic::test::max_abs_diff(exact.image, noisy_image), 0.0);
  // Noisy data: the image's noise-only frequencies go, so a noisy copy of
  // the object comes closer to it, and the object itself stays in place.
  const cv::Mat measured = iic::test::with_noise_of_peak(clean, 0.02, 9);
  const BandLimited b = band_limit_to_spectrum(noisy_image, measured, 2.0);
  EXPECT_GT(b.sigma, 0.0);
  EXPECT_GT(b.removed_fraction, 0.0);
  const double before = cv::norm(noisy_image - object), after = cv::norm(b.image - object);
  std::printf("distance to the object: %.4g before, %.4g after the band limit\n", before, after);
  EXPECT_LT(after, 0.8 * before);
  double lo;
  cv::minMaxLoc(b.image, &lo);
  EXPECT_GE(lo, 0.0);
  const BandLimited o = band_limit_to_spectrum(object, measured, 2.0);
  const cv::Moments m0 = cv::moments(object), m1 = cv::moments(o.image);
  EXPECT_NEAR(m1.m10 / m1.m00, m0.m10 / m0.m00, 0.1);
  EXPECT_NEAR(m1.m01 / m1.m00, m0.m01 / m0.m00, 0.1);
  // A higher floor removes more; 0 removes only the bins of negative power.
  EXPECT_GT(band_limit_to_spectrum(noisy_image, measured, 6.0).removed_fraction, b.removed_fraction);
  const double at_zero = band_limit_to_spectrum(noisy_image, measured, 0.0).removed_fraction;
  EXPECT_GT(at_zero, 0.0);
  EXPECT_LT(at_zero, b.removed_fraction);
}

// The true object's Fourier-magnitude error against a measured
// autocorrelation's magnitudes, both on a P x P grid (cv::dft, independent
// of the library's FFTW path).
double truth_fourier_error(const cv::Mat& object, const cv::Mat& measured) {
  const int M = measured.rows, c = M / 2, P = 2 * M;
  cv::Mat wrapped = cv::Mat::zeros(P, P, CV_64F), padded = cv::Mat::zeros(P, P, CV_64F);
  for (int r = 0; r < M; ++r)
    for (int q = 0; q < M; ++q) wrapped.at<double>((r - c + P) % P, (q - c + P) % P) = measured.at<double>(r, q);
  object.copyTo(padded(cv::Rect(0, 0, object.cols, object.rows)));
  cv::Mat S, F;
  cv::dft(wrapped, S, cv::DFT_COMPLEX_OUTPUT);
  cv::dft(padded, F, cv::DFT_COMPLEX_OUTPUT);
  double num = 0, den = 0;
  for (int r = 0; r < P; ++r)
    for (int q = 0; q < P; ++q) {
      const double m = std::sqrt(std::max(0.0, S.at<cv::Vec2d>(r, q)[0]));
      const cv::Vec2d f = F.at<cv::Vec2d>(r, q);
      num += std::pow(m - std::hypot(f[0], f[1]), 2), den += m * m;
    }
  return std::sqrt(num / den);
}

TEST(Autocorr, NoiseFourierErrorIsTheTrueObjectsErrorAgainstTheNoisyMagnitudes) {
  const cv::Mat object = render_glyph("latin-F", 32);
  const cv::Mat clean = autocorrelation(object);
  EXPECT_LT(noise_fourier_error(clean), 1e-6);
  EXPECT_LT(truth_fourier_error(object, clean), 1e-6);
  double previous = 0;
  for (const double level : {0.0005, 0.005, 0.05}) {
    const cv::Mat measured = iic::test::with_noise_of_peak(clean, level, 3);
    const double estimate = noise_fourier_error(measured), direct = truth_fourier_error(object, measured);
    std::printf("noise %.4f of the peak: estimate %.4g, the truth's own error %.4g\n", level, estimate, direct);
    EXPECT_GT(estimate, 0.5 * direct) << level;
    EXPECT_LT(estimate, 2.0 * direct) << level;
    EXPECT_GT(estimate, previous);
    previous = estimate;
  }
}

TEST(Autocorr, CrossCorrelationLagConvention) {
  cv::Mat a = cv::Mat::zeros(5, 5, CV_64F), b = cv::Mat::zeros(3, 3, CV_64F);
  a.at<double>(3, 4) = 1;  // a(x + d) b(x) peaks at d = (3,4) - (1,1)
  b.at<double>(1, 1) = 1;
  const cv::Mat C = cross_correlation(a, b);
  cv::Point at;
  cv::minMaxLoc(C, nullptr, nullptr, nullptr, &at);
  EXPECT_EQ(at.y - (b.rows - 1), 2);
  EXPECT_EQ(at.x - (b.cols - 1), 3);
}

TEST(Autocorr, TwoPointObjectGivesThreePeaksAtTheRightLags) {
  // Sec. 2: two points give a zero-lag peak and two peaks at +-(separation).
  cv::Mat obj = cv::Mat::zeros(16, 16, CV_64F);
  obj.at<double>(3, 2) = 1.0;
  obj.at<double>(10, 12) = 1.0;
  cv::Mat ac = estimate(obj, 400, 11);
  const int c = 15;
  EXPECT_NEAR(ac.at<double>(c, c), 0.0, 1e-6 * cv::norm(ac, cv::NORM_INF));  // see estimate()
  double mx;
  cv::minMaxLoc(ac, nullptr, &mx);
  ac /= mx;
  EXPECT_NEAR(ac.at<double>(c + 7, c + 10), 1.0, 1e-9);
  EXPECT_NEAR(ac.at<double>(c - 7, c - 10), 1.0, 1e-9);
  // Nothing else stands out.
  cv::Mat rest = ac.clone();
  for (auto [dr, dc] : {std::pair{0, 0}, {7, 10}, {-7, -10}}) rest.at<double>(c + dr, c + dc) = 0;
  cv::minMaxLoc(cv::abs(rest), nullptr, &mx);
  EXPECT_LT(mx, 0.15);
}

TEST(FrontEnd, ConvergesToTheExactAutocorrelationAsOneOverSqrtRealizations) {
  const cv::Mat obj = render_glyph("latin-F", 16);
  const cv::Mat exact = autocorrelation(obj);
  std::vector<double> err;
  const std::vector<int> counts = {25, 100, 400, 1600};
  for (int k : counts) {
    double e = 0;
    const int trials = 3;
    for (int t = 0; t < trials; ++t) {
      cv::Mat est = estimate(obj, k, 100 + t);
      e += error_off_zero_lag(est, exact);
    }
    err.push_back(e / trials);
  }
  cv::Mat best = estimate(obj, 1600, 5);
  error_off_zero_lag(best, exact);
  cv::Mat exact_off = exact.clone();
  exact_off.at<double>(exact.rows / 2, exact.cols / 2) = 0;
  EXPECT_GT(correlation(best, exact_off), 0.99);
  for (size_t i = 1; i < err.size(); ++i) {
    const double ratio = err[i - 1] / err[i];  // 4x realizations: ~2x less error
    EXPECT_GT(ratio, 1.5) << counts[i];
    EXPECT_LT(ratio, 2.7) << counts[i];
  }
}

TEST(FrontEnd, SplitsFramesIntoTilesAndDropsLeftovers) {
  FrontEndOptions fo = test_options(10);
  FrontEnd fe(fo);
  fe.add_frame(iic::test::random_image(35, 47, 1));  // 3 x 4 tiles, leftovers dropped
  fe.add_frame(iic::test::random_image(35, 47, 2));
  const FrontEndResult r = fe.finish();
  EXPECT_EQ(r.subimages, 24);
  EXPECT_EQ(r.tiles_x, 4);
  EXPECT_EQ(r.tiles_y, 3);
  EXPECT_EQ(r.frames, 2);
  EXPECT_THROW(fe.add_frame(iic::test::random_image(30, 47, 3)), InputError);  // another size
  FrontEnd small(fo);
  EXPECT_THROW(small.add_frame(iic::test::random_image(9, 40, 3)), InputError);
}

TEST(FrontEnd, MatchesAReferenceComputationAndIsThreadCountIndependent) {
  // Reference: per tile |DFT|^2 via cv::dft, mean minus |DFT(mean)|^2.
  const int S = 12;
  std::vector<cv::Mat> frames = {iic::test::random_image(24, 36, 4), iic::test::random_image(24, 36, 5)};
  std::vector<cv::Mat> tiles;
  for (const auto& f : frames)
    for (int r = 0; r < 2; ++r)
      for (int c = 0; c < 3; ++c) tiles.push_back(f(cv::Rect(c * S, r * S, S, S)).clone());
  cv::Mat meanP = cv::Mat::zeros(S, S, CV_64F), meanI = cv::Mat::zeros(S, S, CV_64F);
  for (const auto& t : tiles) {
    cv::Mat F, mag;
    cv::dft(t, F, cv::DFT_COMPLEX_OUTPUT);
    std::vector<cv::Mat> ch;
    cv::split(F, ch);
    meanP += ch[0].mul(ch[0]) + ch[1].mul(ch[1]);
    meanI += t;
  }
  meanP /= double(tiles.size());
  meanI /= double(tiles.size());
  cv::Mat F;
  cv::dft(meanI, F, cv::DFT_COMPLEX_OUTPUT);
  std::vector<cv::Mat> ch;
  cv::split(F, ch);
  cv::Mat D = (meanP - (ch[0].mul(ch[0]) + ch[1].mul(ch[1]))) / double(S * S);
  for (int threads : {1, 2}) {
    FrontEndOptions fo = test_options(S, threads);
    FrontEnd fe(fo);
    for (const auto& f : frames) fe.add_frame(f);
    const FrontEndResult r = fe.finish();
    for (int i = 0; i < S; ++i)
      for (int j = 0; j < S; ++j)
        ASSERT_NEAR(r.autocorr.at<double>((i + S / 2) % S, (j + S / 2) % S), D.at<double>(i, j), 1e-9) << threads;
  }
}

namespace {
// Frames held in memory, handed over as views of their rows; `asked`, if
// given, records every band asked for (frame, first row, rows).
FrameRows rows_of(const std::vector<cv::Mat>& frames, std::vector<std::array<int, 3>>* asked = nullptr) {
  FrameRows f;
  f.size = [&frames](size_t i) { return frames[i].size(); };
  f.read = [&frames, asked](size_t i, int row0, int rows, cv::Mat&) {
    if (asked) asked->push_back({int(i), row0, rows});
    return frames[i].rowRange(row0, row0 + rows);
  };
  f.name = [](size_t i) { return std::to_string(i); };
  return f;
}
}  // namespace

TEST(FrontEnd, ReadingAheadByBandsGivesTheSameResultAndPassesErrorsOn) {
  // More bands than the ring's slots, workers that do not wait for each
  // other between frames, pairs of tiles that span bands (three workers,
  // three tiles to a row of tiles) or several (one tile to a row): still
  // add_frame's sums bit for bit, each band read once, in order, and the
  // rows below the last whole row of tiles never.
  for (const cv::Size size : {cv::Size(45, 30), cv::Size(16, 64)}) {
    const std::vector<cv::Mat> frames = random_frames(7, size, 20);
    const int S = 15, tiles = (size.width / S) * (size.height / S);
    for (int threads : {1, 2, 3}) {
      FrontEndOptions fo = test_options(S, threads);
      FrontEnd one_by_one(fo), ahead(fo);
      for (const auto& f : frames) one_by_one.add_frame(f);
      std::vector<std::array<int, 3>> asked;
      ahead.add_frames(frames.size(), rows_of(frames, &asked));
      const FrontEndResult a = one_by_one.finish(), b = ahead.finish();
      EXPECT_EQ(b.frames, 7);
      EXPECT_EQ(b.subimages, 7 * tiles);
      EXPECT_EQ(cv::norm(a.autocorr - b.autocorr, cv::NORM_INF), 0.0) << size << " " << threads;
      EXPECT_EQ(cv::norm(a.power_spectrum - b.power_spectrum, cv::NORM_INF), 0.0) << size << " " << threads;
      const int bands = size.height / S;
      ASSERT_EQ(asked.size(), size_t(7 * bands));
      for (size_t q = 0; q < asked.size(); ++q)
        EXPECT_EQ(asked[q], (std::array<int, 3>{int(q) / bands, int(q) % bands * S, S})) << q;
    }
  }
  // A reader that fails on the first band, mid-frame, or after the ring has
  // wrapped; a frame of another size: the error comes out, nothing hangs.
  const std::vector<cv::Mat> frames = random_frames(7, cv::Size(45, 30), 20);
  for (int threads : {1, 2, 3}) {
    FrontEndOptions fo = test_options(15, threads);
    for (const auto& [bad_frame, bad_row] : {std::pair{0, 0}, std::pair{2, 15}, std::pair{5, 0}}) {
      FrontEnd failing(fo);
      FrameRows f = rows_of(frames);
      const auto read = f.read;
      f.read = [&, read](size_t i, int row0, int rows, cv::Mat& buffer) -> cv::Mat {
        if (int(i) == bad_frame && row0 == bad_row) throw InputError("frame " + std::to_string(i) + ": corrupt");
        return read(i, row0, rows, buffer);
      };
      EXPECT_THROW(failing.add_frames(7, f), InputError) << bad_frame;
    }
    FrontEnd resized(fo);
    const cv::Mat other = iic::test::random_image(30, 30, 9);
    FrameRows f = rows_of(frames);
    f.size = [&](size_t i) { return i == 4 ? other.size() : frames[i].size(); };
    EXPECT_THROW(resized.add_frames(7, f), InputError);
    FrontEnd short_rows(fo);
    f = rows_of(frames);
    f.read = [&](size_t i, int row0, int rows, cv::Mat&) { return frames[i].rowRange(row0, row0 + rows - (i == 3)); };
    EXPECT_THROW(short_rows.add_frames(7, f), InputError);
  }
}

TEST(FrontEnd, TheSumsDoNotDependOnWhichWorkerTookWhichPair) {
  // Workers take the pairs of tiles as they come free; a reader that stalls
  // at random bands changes who takes what and in which order pairs finish.
  // Nine tiles to a frame: pairs that span two bands and a last tile alone.
  const std::vector<cv::Mat> frames = random_frames(10, cv::Size(45, 45), 50);
  for (int threads : {2, 3}) {
    FrontEndOptions fo = test_options(15, threads);
    FrontEnd one_by_one(fo);
    for (const auto& f : frames) one_by_one.add_frame(f);
    const FrontEndResult a = one_by_one.finish();
    for (int trial = 0; trial < 5; ++trial) {
      FrontEnd stalling(fo);
      FrameRows f = rows_of(frames);
      const auto read = f.read;
      cv::RNG rng(uint64_t(100 + trial));
      f.read = [&, read](size_t i, int row0, int rows, cv::Mat& buffer) -> cv::Mat {
        if (rng.uniform(0, 3) == 0) std::this_thread::sleep_for(std::chrono::microseconds(rng.uniform(0, 400)));
        return read(i, row0, rows, buffer);
      };
      stalling.add_frames(frames.size(), f);
      const FrontEndResult b = stalling.finish();
      EXPECT_EQ(b.subimages, 90);
      EXPECT_EQ(cv::norm(a.autocorr - b.autocorr, cv::NORM_INF), 0.0) << threads << " threads, trial " << trial;
      EXPECT_EQ(cv::norm(a.power_spectrum - b.power_spectrum, cv::NORM_INF), 0.0) << threads << " threads, trial " << trial;
    }
  }
}

TEST(FrontEnd, ACtrlCStopsTheReadingAtTheNextFrameAndKeepsTheFramesBefore) {
  // The interrupt comes while frame 2 is being read (its second band): frame
  // 2 is finished, frame 3 is never read, and the sums are add_frame's of
  // frames 0-2 bit for bit, whichever worker was where.
  const std::vector<cv::Mat> frames = random_frames(7, cv::Size(45, 30), 40);
  for (int threads : {1, 2, 3}) {
    FrontEndOptions fo = test_options(15, threads);
    FrontEnd first_three(fo), stopped(fo);
    for (int k = 0; k < 3; ++k) first_three.add_frame(frames[size_t(k)]);
    std::vector<std::array<int, 3>> asked;
    FrameRows f = rows_of(frames, &asked);
    const auto read = f.read;
    f.read = [&, read](size_t i, int row0, int rows, cv::Mat& buffer) -> cv::Mat {
      if (i == 2 && row0 == 15) request_interrupt();
      return read(i, row0, rows, buffer);
    };
    stopped.add_frames(frames.size(), f);
    clear_interrupt();
    const FrontEndResult a = first_three.finish(), b = stopped.finish();
    EXPECT_EQ(b.frames, 3) << threads;
    EXPECT_EQ(asked.size(), 6u) << "frames 0-2, two bands each, and nothing of frame 3";
    EXPECT_EQ(cv::norm(a.autocorr - b.autocorr, cv::NORM_INF), 0.0) << threads;
    EXPECT_EQ(cv::norm(a.power_spectrum - b.power_spectrum, cv::NORM_INF), 0.0) << threads;
  }
  // Already interrupted before the first frame: that one frame is read.
  FrontEndOptions fo = test_options(15);
  FrontEnd early(fo);
  request_interrupt();
  early.add_frames(frames.size(), rows_of(frames));
  clear_interrupt();
  EXPECT_EQ(early.finish().frames, 1);
}

TEST(FrontEnd, PatientPlansAreCachedAndReproducible) {
  iic::test::TempDir d;
  // The suite runs with IIC_FFTW_PLANNER=estimate; this test is about the
  // measured plans and their wisdom file, so it lifts that for itself.
  const char* forced = std::getenv("IIC_FFTW_PLANNER");
  const std::string forced_value = forced ? forced : "";
  unsetenv("IIC_FFTW_PLANNER");
  setenv("IIC_FFTW_WISDOM", (d / "wisdom").c_str(), 1);
  const cv::Mat frame = iic::test::random_image(60, 60, 8);
  cv::Mat first;
  for (int k = 0; k < 2; ++k) {
    FrontEndOptions fo;
    fo.subimage = 30;
    fo.fft_plan = "patient";
    FrontEnd fe(fo);
    fe.add_frame(frame);
    const cv::Mat ac = fe.finish().autocorr;
    if (k == 0) first = ac;
    else EXPECT_EQ(cv::norm(ac - first, cv::NORM_INF), 0.0);
  }
  EXPECT_TRUE(std::filesystem::exists(d / "wisdom"));
  unsetenv("IIC_FFTW_WISDOM");
  if (forced) setenv("IIC_FFTW_PLANNER", forced_value.c_str(), 1);
  FrontEndOptions bad;
  bad.fft_plan = "exhaustive";
  EXPECT_THROW(FrontEnd{bad}, InputError);
}

TEST(FrontEnd, AcceptsEightSixteenBitAndFloatFrames) {
  iic::test::TempDir d;
  const cv::Mat base = iic::test::random_image(20, 20, 9, 0, 200);
  cv::Mat u8, u16;
  base.convertTo(u8, CV_8U);
  base.convertTo(u16, CV_16U, 100);
  cv::imwrite(d / "a8.png", u8);
  cv::imwrite(d / "a16.tiff", u16);
  write_tiff_f32(d / "af.tiff", base);
  std::vector<cv::Mat> results;
  for (const char* f : {"a8.png", "a16.tiff", "af.tiff"}) {
    FrontEndOptions fo = test_options(10);
    FrontEnd fe(fo);
    FrameSource src({d / f});
    fe.add_frame(src.read(0));
    cv::Mat ac = fe.finish().autocorr;
    results.push_back(ac / cv::norm(ac));
  }
  EXPECT_LT(cv::norm(results[0] - results[2]), 0.05);   // 8-bit rounding only
  EXPECT_LT(cv::norm(results[1] - results[2]), 1e-3);  // 16-bit at 100x
}

TEST(Simulator, IsReproducibleAndValidatesItsInput) {
  const cv::Mat obj = render_glyph("latin-F", 16);
  SimulatorOptions so;
  so.subimage = 32, so.frames = 2, so.photons = 50, so.read_noise = 1, so.bit_depth = 12, so.seed = 3;
  std::vector<cv::Mat> a, b;
  simulate_frames(obj, so, [&](int, const cv::Mat& f) { a.push_back(f.clone()); });
  simulate_frames(obj, so, [&](int, const cv::Mat& f) { b.push_back(f.clone()); });
  ASSERT_EQ(a.size(), 2u);
  EXPECT_EQ(cv::norm(a[1] - b[1]), 0.0);
  double mn, mx;
  cv::minMaxLoc(a[0], &mn, &mx);
  EXPECT_GE(mn, 0.0);
  EXPECT_LE(mx, 4095.0);
  EXPECT_NEAR(cv::mean(a[0])[0], 50.0, 5.0);
  so.subimage = 24;  // < 2N: lags would wrap
  EXPECT_THROW(simulate_frames(obj, so, [](int, const cv::Mat&) {}), InputError);
  so.subimage = 32;
  EXPECT_THROW(simulate_frames(cv::Mat::zeros(8, 8, CV_64F), so, [](int, const cv::Mat&) {}), InputError);
  // A frame that cannot be held (or whose side overflows an int) is named
  // before anything is allocated.
  so.tiles_x = so.tiles_y = 100000000;
  try {
    so.validate();
    ADD_FAILURE() << "a 3.2e9 px wide frame was accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("simulate.subimage x simulate.tiles"), std::string::npos) << e.what();
  }
  so.tiles_x = so.tiles_y = 20000;  // 640000 px square: 3.3 TB of doubles
  EXPECT_THROW(so.validate(), InputError);
  so.tiles_x = so.tiles_y = 4;
  EXPECT_NO_THROW(so.validate());
  // Ctrl-C while frame 1 is handed over: frames 0 and 1 are made, the same
  // as those of an uninterrupted run, and no more.
  so.tiles_x = so.tiles_y = 2;
  so.frames = 5;
  std::vector<cv::Mat> stopped;
  const int made = simulate_frames(obj, so, [&](int k, const cv::Mat& f) {
    stopped.push_back(f.clone());
    if (k == 1) request_interrupt();
  });
  clear_interrupt();
  EXPECT_EQ(made, 2);
  ASSERT_EQ(stopped.size(), 2u);
  std::vector<cv::Mat> all;
  EXPECT_EQ(simulate_frames(obj, so, [&](int, const cv::Mat& f) { all.push_back(f.clone()); }), 5);
  EXPECT_EQ(cv::norm(all[1] - stopped[1], cv::NORM_INF), 0.0);
}
