// Conditioning a measured autocorrelation, and the glint readout.
#include <gtest/gtest.h>

#include <random>

#include <opencv2/imgproc.hpp>

#include "io/config.h"
#include "io/error.h"
#include "physics/autocorr.h"
#include "physics/condition.h"
#include "physics/drawn_objects.h"
#include "physics/glint.h"
#include "physics/glyphs.h"
#include "recon/metrics.h"
#include "recon/pipeline.h"
#include "test_util.h"

using namespace iic;

namespace {
cv::Mat clean_autocorr(const std::string& glyph, int n) {
  cv::Mat a = autocorrelation(render_glyph(glyph, n));
  double mx;
  cv::minMaxLoc(a, nullptr, &mx);
  return a / mx;
}

}  // namespace

TEST(Condition, RecoversCleanAutocorrelationFromOffsetNoiseHoleAndLine) {
  const int N = 32;
  const cv::Mat clean = clean_autocorr("latin-F", N);
  const int n = clean.rows, c = n / 2;
  const double sigma = 0.002;
  cv::Mat measured = clean + 0.2 + test::gaussian_noise(n, sigma, 1);
  measured.at<double>(c, c) = 0.0;                        // zeroed centre
  measured.row(c) += 0.3;                                 // bright centre row (fixed pattern)
  ConditionOptions opt;
  opt.support = false;
  const Conditioned out = condition_autocorr(measured, opt);
  EXPECT_NEAR(out.report.background, 0.2, 3 * sigma);
  EXPECT_NEAR(out.report.noise_sigma, sigma / std::sqrt(2.0), 0.5 * sigma);  // after symmetrization
  EXPECT_EQ(out.report.zero_lag, "zeroed");
  EXPECT_TRUE(out.report.row_masked);
  EXPECT_FALSE(out.report.col_masked);
  ASSERT_EQ(out.autocorr.size(), clean.size());
  // Outside the masked pixels the result is the clean one within the noise.
  double worst = 0;
  for (int r = 0; r < n; ++r)
    for (int q = 0; q < n; ++q)
      if (out.mask.at<double>(r, q) > 0) worst = std::max(worst, std::abs(out.autocorr.at<double>(r, q) - clean.at<double>(r, q)));
  EXPECT_LT(worst, 6 * sigma);
  EXPECT_EQ(out.mask.at<double>(c, c), 0.0);
  EXPECT_EQ(out.mask.at<double>(c, 3), 0.0);
  EXPECT_EQ(out.mask.at<double>(3, c), 1.0);
}

TEST(Condition, AWideLineIsMaskedWithItsNeighboursAndFilledBetweenTheRowsBeyond) {
  const int N = 32;
  const cv::Mat clean = clean_autocorr("latin-F", N);
  const int n = clean.rows, c = n / 2;
  cv::Mat measured = clean.clone();
  measured.row(c) += 0.3;  // row noise, blurred onto the rows beside it
  measured.row(c - 1) += 0.15;
  measured.row(c + 1) += 0.15;
  ConditionOptions opt;
  opt.support = false;
  opt.line_halfwidth = 1;
  const Conditioned out = condition_autocorr(measured, opt);
  ASSERT_TRUE(out.report.row_masked);
  EXPECT_FALSE(out.report.col_masked);
  EXPECT_NE(out.report.steps.back().find("and 1 on each side"), std::string::npos) << out.report.steps.back();
  for (int q = 0; q < n; ++q) {
    for (int r : {c - 1, c, c + 1}) EXPECT_EQ(out.mask.at<double>(r, q), 0.0) << r << "," << q;
    EXPECT_EQ(out.mask.at<double>(c - 2, q), 1.0);
    EXPECT_EQ(out.mask.at<double>(c + 2, q), 1.0);
    // Linear between the rows beyond the band: the middle is their mean.
    const double lo = out.autocorr.at<double>(c - 2, q), hi = out.autocorr.at<double>(c + 2, q);
    EXPECT_NEAR(out.autocorr.at<double>(c, q), 0.5 * (lo + hi), 1e-12);
    EXPECT_NEAR(out.autocorr.at<double>(c - 1, q), 0.75 * lo + 0.25 * hi, 1e-12);
  }
}

TEST(Condition, SpectrumFloorIsReportedAndOffOnExactData) {
  const cv::Mat clean = clean_autocorr("latin-F", 32);
  ConditionOptions opt;
  EXPECT_EQ(opt.spectrum_floor, 0.0);  // off unless asked for
  opt.support = false;
  opt.spectrum_floor = 2;
  const Conditioned exact = condition_autocorr(clean, opt);
  EXPECT_EQ(exact.report.spectrum_sigma, 0.0);
  EXPECT_TRUE(exact.report.exact);  // nothing to floor: the step does not run
  EXPECT_EQ(exact.report.spectrum_floor, 0.0);
  EXPECT_LT(iic::test::max_abs_diff(exact.autocorr, clean), 1e-12);
  const double s = 0.01;
  const cv::Mat noisy = clean + test::centrosymmetric_noise(clean.rows, s, 4);
  const Conditioned out = condition_autocorr(noisy, opt);
  EXPECT_GT(out.report.spectrum_sigma, 0.0);
  EXPECT_DOUBLE_EQ(out.report.spectrum_floor, opt.spectrum_floor * out.report.spectrum_sigma);
  EXPECT_NE(out.report.steps.back().find("power spectrum floored at"), std::string::npos) << out.report.steps.back();
  opt.spectrum_floor = 0;
  const Conditioned unfloored = condition_autocorr(noisy, opt);
  EXPECT_LT(cv::norm(out.autocorr - clean), cv::norm(unfloored.autocorr - clean));
}

TEST(Condition, DetectsASpikeAtZeroLag) {
  cv::Mat a = clean_autocorr("cjk-wang", 24);
  const int c = a.rows / 2;
  a.at<double>(c, c) = 1e6;
  const Conditioned out = condition_autocorr(a);
  EXPECT_EQ(out.report.zero_lag, "spike");
  EXPECT_LE(out.autocorr.at<double>(out.autocorr.rows / 2, out.autocorr.cols / 2), 1.0 + 1e-9);
}

TEST(Condition, KeepsASparseObjectsZeroLagAndFindsItsWholeSupport) {
  // Twelve unit points: the zero lag (12) stands far above its neighbours
  // (0), as every cross term (1) does above its own; the support is
  // isolated peaks, not one region around the centre.
  const int N = 32;
  const cv::Mat obj = render_glyph("points-12", N);
  const cv::Mat a = autocorrelation(obj);
  const int c = a.rows / 2;
  const Conditioned out = condition_autocorr(a);
  EXPECT_TRUE(out.report.exact);  // an exact autocorrelation: its zero lag is kept without a test
  EXPECT_EQ(out.report.zero_lag, "none");
  // Two points of unequal brightness: their spectrum stands on a pedestal
  // ((a - b)^2) as a spike's would, but their peaks are as sharp as the
  // zero lag: exact, kept.
  cv::Mat two = cv::Mat::zeros(16, 16, CV_64F);
  two.at<double>(3, 4) = 1.0, two.at<double>(11, 12) = 0.5;
  const cv::Mat pa = autocorrelation(two);
  const Conditioned pair = condition_autocorr(pa);
  EXPECT_TRUE(pair.report.exact);
  EXPECT_NEAR(pair.autocorr.at<double>(pair.autocorr.rows / 2, pair.autocorr.cols / 2), 1.25, 1e-12);
  EXPECT_EQ(pair.mask.at<double>(pair.mask.rows / 2, pair.mask.cols / 2), 1.0);
  EXPECT_EQ(out.mask.at<double>(out.mask.rows / 2, out.mask.cols / 2), 1.0);
  EXPECT_DOUBLE_EQ(out.report.peak, a.at<double>(c, c));
  cv::Mat nz;
  cv::findNonZero(obj > 0, nz);
  const cv::Rect box = cv::boundingRect(nz);
  EXPECT_GE(out.report.object_extent_cols, box.width);
  EXPECT_GE(out.report.object_extent_rows, box.height);
  // A smooth object's off-centre peaks are not sharp: a spike on its zero
  // lag is still found and replaced.
  cv::Mat wang = clean_autocorr("cjk-wang", 24);
  wang.at<double>(wang.rows / 2, wang.cols / 2) = 100;
  EXPECT_EQ(condition_autocorr(wang).report.zero_lag, "spike");
}

TEST(Condition, ExactDataAreNeitherSymmetrizedNorOffset) {
  const cv::Mat clean = clean_autocorr("latin-F", 24);
  const Conditioned exact = condition_autocorr(clean);
  EXPECT_FALSE(exact.report.symmetrized);
  EXPECT_LT(exact.report.asymmetry, 1e-12);
  EXPECT_EQ(exact.report.background, 0.0);
  EXPECT_EQ(exact.report.zero_lag, "none");
  EXPECT_NE(exact.report.steps[0].find("already centrosymmetric"), std::string::npos) << exact.report.steps[0];
  EXPECT_NE(exact.report.steps[1].find("exact autocorrelation"), std::string::npos) << exact.report.steps[1];
  // An offset of 20 noise sigmas is found and removed.
  const double sigma = 1e-3;
  const Conditioned offset = condition_autocorr(clean + 20 * sigma + test::gaussian_noise(clean.rows, sigma, 3));
  EXPECT_TRUE(offset.report.symmetrized);
  EXPECT_NEAR(offset.report.background, 20 * sigma, 2 * sigma);
}

TEST(Condition, CentrosymmetrizationIsExactOnSymmetricInputAndHalvesNoiseVariance) {
  const cv::Mat clean = clean_autocorr("greek-lambda", 24);
  ConditionOptions only;
  only.background = only.zero_lag = only.lines = only.support = false;
  EXPECT_LT(iic::test::max_abs_diff(condition_autocorr(clean, only).autocorr, clean), 1e-15);
  const cv::Mat noise = test::gaussian_noise(201, 1.0, 7);
  const cv::Mat sym = condition_autocorr(noise, only).autocorr;
  cv::Scalar m0, s0, m1, s1;
  cv::meanStdDev(noise, m0, s0);
  cv::meanStdDev(sym, m1, s1);
  EXPECT_NEAR(s1[0] * s1[0] / (s0[0] * s0[0]), 0.5, 0.02);
}

TEST(Condition, SupportBracketsTheTrueExtent) {
  for (int N : {20, 32, 40}) {
    cv::Mat big = cv::Mat::zeros(64, 64, CV_64F);
    render_glyph("latin-N", N).copyTo(big(cv::Rect(0, 0, N, N)));
    cv::Mat a = autocorrelation(big);  // 127 x 127, support 2N-1 of it
    double mx;
    cv::minMaxLoc(a, nullptr, &mx);
    a = a / mx + test::gaussian_noise(a.rows, 1e-3, N);
    const Conditioned out = condition_autocorr(a);
    // The estimate brackets the glyph's true extent (its bounding box),
    // from a little under (faint tails) to the 2-pixel margin over.
    cv::Mat nz;
    cv::findNonZero(render_glyph("latin-N", N) > 1e-3, nz);
    const cv::Rect box = cv::boundingRect(nz);
    const int truth = std::max(box.width, box.height);
    const int extent = std::max(out.report.object_extent_rows, out.report.object_extent_cols);
    EXPECT_GE(extent, truth - 2) << N;
    EXPECT_LE(extent, truth + 3) << N;
    EXPECT_EQ(out.report.latent_size, std::min(64, int(std::ceil(1.25 * extent))));
    EXPECT_EQ(out.autocorr.rows, 2 * out.report.latent_size - 1);
  }
}

// As the SNR falls the lags above the threshold end further short of a
// stroke's true extent (its ridge falls linearly to the threshold); the
// support is widened by 1 / (1 - threshold / peak) and so keeps the stroke's
// length at every SNR, where the unwidened extent shrinks with it.
TEST(Condition, SupportKeepsAStrokesLengthAsTheSnrFalls) {
  const int length = 40;
  cv::Mat obj = cv::Mat::zeros(64, 64, CV_64F);
  obj(cv::Rect(0, 10, length, 3)).setTo(1.0);
  cv::Mat a = autocorrelation(obj);
  double mx;
  cv::minMaxLoc(a, nullptr, &mx);
  a /= mx;
  int seed = 1;
  for (double sigma : {0.003, 0.02, 0.05, 0.1}) {
    const Conditioned out = condition_autocorr(a + test::gaussian_noise(a.rows, sigma, ++seed));
    const ConditionReport& r = out.report;
    const double ratio = r.support_threshold_ratio;
    EXPECT_GT(ratio, 0) << sigma;
    EXPECT_LT(ratio, 0.8) << sigma;
    // Half-extent above the threshold alone: about (length - 1)(1 - ratio).
    const int unwidened = int(std::lround((length - 1) * (1 - ratio)));
    EXPECT_GE(r.object_extent_cols, length - 2) << sigma << " ratio " << ratio;
    EXPECT_LE(r.object_extent_cols, length + 4) << sigma << " ratio " << ratio;
    if (ratio > 0.1) {
      EXPECT_GT(r.object_extent_cols, unwidened + 3) << sigma;
    }
  }
  // Noise alone: nothing stands above the threshold; the whole input is kept.
  const Conditioned noise = condition_autocorr(test::gaussian_noise(127, 1.0, 99));
  bool said = false;
  for (const auto& step : noise.report.steps) said = said || step.find("cannot be seen") != std::string::npos;
  EXPECT_TRUE(said) << noise.report.steps.back();
  EXPECT_EQ(noise.report.latent_size, 64);
  EXPECT_EQ(noise.autocorr.rows, 127);
}

// A point cloud's estimate with its zero lag removed (as a front end that
// zeroes it leaves it, near 0 after the background): the zero lag's
// neighbours are near 0 too (few pairs of adjacent points), so it does not
// stand below them; it stands below the cloud's cross terms, which no
// object's zero lag (its sum of squares) does. Found, filled with a lower
// bound and masked, at every seed; with the zero lag intact the cloud's
// zero lag is kept, and a smooth object's zeroed one is still found by its
// neighbours (filled with the largest of them).
TEST(Condition, FindsASparseObjectsRemovedZeroLagThoughItsNeighboursAreNearZero) {
  int below_neighbours = 0;
  for (uint64_t seed = 0; seed < 20; ++seed) {
    const cv::Mat a = autocorrelation(draw_object("points", seed, 32));
    const int c = a.rows / 2;
    const double peak = a.at<double>(c, c), sigma = 1e-3 * peak;
    const cv::Mat noisy = a + 0.05 * peak + test::centrosymmetric_noise(a.rows, sigma, 100 + seed);
    cv::Mat removed = noisy.clone();
    removed.at<double>(c, c) = 0.05 * peak + 2 * sigma;  // zeroed, then the background on it
    const std::string what = "points seed " + std::to_string(seed);
    double nmin = 1e300;
    for (int dr = -1; dr <= 1; ++dr)
      for (int dq = -1; dq <= 1; ++dq)
        if (dr || dq) nmin = std::min(nmin, removed.at<double>(c + dr, c + dq) - 0.05 * peak);
    const bool local = removed.at<double>(c, c) - 0.05 * peak < nmin / ConditionOptions{}.spike_factor;
    below_neighbours += local;
    const Conditioned out = condition_autocorr(removed);
    ASSERT_FALSE(out.report.exact) << what;
    EXPECT_EQ(out.report.zero_lag, "zeroed") << what << ": " << ::testing::PrintToString(out.report.steps);
    const int h = out.autocorr.rows / 2;
    EXPECT_EQ(out.mask.at<double>(h, h), 0.0) << what;
    double top = 0;
    cv::Mat off = a.clone();
    off.at<double>(c, c) = 0;
    cv::minMaxLoc(off, nullptr, &top);
    // Where only the largest lag tells, the fill is at least it (the
    // largest cross term, less the noise); else the largest neighbour.
    if (!local) {
      EXPECT_GT(out.autocorr.at<double>(h, h), 0.9 * top) << what;
    }
    EXPECT_GT(out.report.snr, kLowSnr) << what;
    const Conditioned intact = condition_autocorr(noisy);
    EXPECT_NE(intact.report.zero_lag, "zeroed") << what;
    EXPECT_EQ(intact.mask.at<double>(intact.mask.rows / 2, intact.mask.cols / 2), 1.0) << what;
  }
  EXPECT_LT(below_neighbours, 10) << below_neighbours;  // what the neighbours' test alone would have found
  cv::Mat smooth = clean_autocorr("cjk-wang", 24) + test::centrosymmetric_noise(47, 1e-3, 3);
  const int c = smooth.rows / 2;
  cv::Mat nb = smooth(cv::Rect(c - 1, c - 1, 3, 3)).clone();
  nb.at<double>(1, 1) = 0;
  double nmax = 0;
  cv::minMaxLoc(nb, nullptr, &nmax);
  smooth.at<double>(c, c) = 0;
  const Conditioned out = condition_autocorr(smooth);
  EXPECT_EQ(out.report.zero_lag, "zeroed");
  EXPECT_NEAR(out.report.zero_lag_filled, nmax, 1e-3);
}

// The report says when not even the zero lag stands three noise sigmas
// out of the noise, and only then.
TEST(Condition, SaysWhenNothingStandsOutOfTheNoise) {
  auto warned = [](const ConditionReport& r) {
    for (const auto& step : r.steps)
      if (step.find("stands out of the noise") != std::string::npos) return true;
    return false;
  };
  const Conditioned noise = condition_autocorr(test::gaussian_noise(127, 1.0, 7));
  EXPECT_LT(noise.report.snr, kLowSnr);
  EXPECT_TRUE(warned(noise.report)) << noise.report.steps.back();
  cv::Mat obj = cv::Mat::zeros(64, 64, CV_64F);
  obj(cv::Rect(10, 10, 20, 3)).setTo(1.0);
  cv::Mat a = autocorrelation(obj);
  double mx;
  cv::minMaxLoc(a, nullptr, &mx);
  const Conditioned clear = condition_autocorr(a / mx + test::gaussian_noise(a.rows, 0.01, 8));
  EXPECT_GT(clear.report.snr, kLowSnr);
  EXPECT_FALSE(warned(clear.report));
  EXPECT_FALSE(warned(condition_autocorr(a).report));  // exact: no noise sigma, no warning
}

TEST(Condition, ElongatedSupportGivesHioAnElongatedBox) {
  // A tall object (10 wide, 30 high) in a 64 x 64 frame: the pipeline
  // passes a box of ceil(1.25 x extent) per axis to HIO, which stays in it.
  cv::Mat obj = cv::Mat::zeros(64, 64, CV_64F);
  cv::resize(render_glyph("latin-N", 30), obj(cv::Rect(0, 0, 10, 30)), cv::Size(10, 30), 0, 0, cv::INTER_AREA);
  cv::Mat a = autocorrelation(obj);
  double mx;
  cv::minMaxLoc(a, nullptr, &mx);
  ReconstructSetup setup;
  setup.autocorr = a / mx + test::gaussian_noise(a.rows, 1e-3, 5);
  setup.methods = {"hio"};
  setup.hio.iterations = 50, setup.hio.er_iterations = 10, setup.hio.starts = 1;
  test::TempDir dir;
  const ReconstructOutcome out = run_reconstruction(setup, dir.str());
  const ConditionReport& r = out.condition_report;
  EXPECT_EQ(out.support_rows, std::min(r.latent_size, int(std::ceil(1.25 * r.object_extent_rows))));
  EXPECT_EQ(out.support_cols, std::min(r.latent_size, int(std::ceil(1.25 * r.object_extent_cols))));
  EXPECT_LT(out.support_cols, out.support_rows);
  EXPECT_GE(out.support_cols, 10);
  EXPECT_LE(out.support_cols, 17);
  ASSERT_EQ(out.methods.size(), 1u);
  cv::Mat outside = out.methods[0].recon.clone();
  outside(cv::Rect(0, 0, out.support_cols, out.support_rows)).setTo(0.0);
  EXPECT_EQ(cv::norm(outside), 0.0);
  // A box the user set wins.
  setup.hio.support_rows = setup.hio.support_cols = 5;
  EXPECT_EQ(run_reconstruction(setup, dir.str()).support_rows, 0);
}

TEST(Condition, OptionsFromConfigAreValidated) {
  const Config good = Config::from_string("condition:\n  lines: false\n  support_margin: 4\n");
  const ConditionOptions o = condition_options_from_config(good.section("condition"));
  EXPECT_FALSE(o.lines);
  EXPECT_EQ(o.support_margin, 4);
  const Config bad = Config::from_string("condition:\n  line: false\n");
  EXPECT_THROW(condition_options_from_config(bad.section("condition")), InputError);
  EXPECT_THROW(condition_autocorr(cv::Mat::zeros(2, 2, CV_64F)), InputError);
  const Config neg = Config::from_string("condition:\n  spectrum_floor: -1\n");
  EXPECT_THROW(condition_options_from_config(neg.section("condition")), InputError);
}

TEST(Condition, HandlesEvenAndNonSquareInput) {
  const cv::Mat a = clean_autocorr("latin-F", 16);  // 31 x 31
  cv::Mat padded = cv::Mat::zeros(40, 36, CV_64F);
  a.copyTo(padded(cv::Rect(18 - 15, 20 - 15, 31, 31)));  // centre at (rows/2, cols/2)
  const Conditioned out = condition_autocorr(padded);
  EXPECT_EQ(out.autocorr.rows % 2, 1);
  EXPECT_EQ(out.autocorr.rows, out.autocorr.cols);
  EXPECT_NEAR(out.autocorr.at<double>(out.autocorr.rows / 2, out.autocorr.cols / 2), 1.0, 0.05);
}

TEST(Glint, ReadsTheObjectOutWithoutPhaseRetrieval) {
  const int N = 64;
  const cv::Mat obj = render_glyph("N-glint", N);
  const cv::Point g = glint_position(N);
  cv::Mat letter = obj.clone();
  letter.at<double>(g.y, g.x) = 0;
  const cv::Mat ac = autocorrelation(obj);
  for (bool given : {true, false}) {
    const GlintReadout r = given ? glint_readout(ac, g) : glint_readout(ac);
    // The copy (or, detected, possibly its twin) matches the letter up to
    // the overlap with the letter's own autocorrelation at short lags.
    EXPECT_LT(register_to_truth(r.image, letter).error, 0.3) << (given ? "given" : "detected");
  }
  EXPECT_THROW(glint_readout(ac, cv::Point(N, 0)), InputError);
}

// Conditioning never damages an exact autocorrelation: over hundreds of
// objects drawn by family and seed (sparse, bright, textured, with faint far
// glints, in pieces), the conditioned estimate keeps every lag above
// round-off, equal to the input, unmasked; stored as float32 (as iic's
// TIFFs are) too.
TEST(Condition, NeverDamagesAnExactAutocorrelationOfAnyDrawnObject) {
  int objects = 0;
  for (const std::string& family : drawn_families())
    for (uint64_t seed = 0; seed < 50; ++seed) {
      const int n = 16 + int(seed % 5) * 8;  // 16..48 px
      const cv::Mat obj = draw_object(family, seed, n);
      cv::Mat a = autocorrelation(obj);
      const int pad = int(seed % 3) * 8;  // an estimate may hold more lags than the object needs
      cv::copyMakeBorder(a, a, pad, pad, pad, pad, cv::BORDER_CONSTANT, 0);
      const bool as_float = seed % 2 == 1;
      if (as_float) a.convertTo(a, CV_32F), a.convertTo(a, CV_64F);
      const Conditioned out = condition_autocorr(a);
      const std::string what = family + " seed " + std::to_string(seed) + (as_float ? " (float32)" : "");
      ASSERT_TRUE(out.report.exact) << what << ": " << out.report.steps.back();
      const int c = a.rows / 2, h = out.autocorr.rows / 2;
      const double peak = a.at<double>(c, c), tol = (as_float ? 1e-6 : 1e-12) * peak;
      double worst = 0;
      for (int r = 0; r < a.rows; ++r)
        for (int q = 0; q < a.cols; ++q) {
          const double v = a.at<double>(r, q);
          const int rr = r - c + h, qq = q - c + h;
          const bool inside = rr >= 0 && qq >= 0 && rr < out.autocorr.rows && qq < out.autocorr.cols;
          if (!inside) {
            ASSERT_LE(std::abs(v), tol) << what << ": lag (" << r - c << ", " << q - c << ") = " << v << " cropped";
            continue;
          }
          worst = std::max(worst, std::abs(out.autocorr.at<double>(rr, qq) - v));
          ASSERT_EQ(out.mask.at<double>(rr, qq), 1.0) << what << ": lag (" << r - c << ", " << q - c << ") masked";
        }
      EXPECT_LE(worst, tol) << what;
      ++objects;
    }
  EXPECT_EQ(objects, 300);
}

// The same objects, measured (noise on every lag, or a zeroed zero lag):
// not exact, so conditioning's defect tests run.
TEST(Condition, ANoisyOrZeroedEstimateOfADrawnObjectIsNotExact) {
  for (const std::string& family : drawn_families()) {
    const cv::Mat a = autocorrelation(draw_object(family, 3, 32));
    const double peak = a.at<double>(a.rows / 2, a.cols / 2);
    EXPECT_FALSE(is_exact_autocorrelation(a + test::centrosymmetric_noise(a.rows, 1e-3 * peak, 5))) << family;
    cv::Mat zeroed = a.clone();
    zeroed.at<double>(a.rows / 2, a.cols / 2) = 0;
    EXPECT_FALSE(is_exact_autocorrelation(zeroed)) << family;
    EXPECT_FALSE(is_exact_autocorrelation(a + 0.01 * peak)) << family << " with an offset";
  }
}

// An autocorrelation estimate of any drawn object passes the input check:
// exact, noisy (centrosymmetric noise, as from a power spectrum, up to 8 %
// of the peak; noise that is not, at 1 %), or with its zero lag zeroed; a
// speckle frame, an object placed off the centre and a two-panel image
// beside an estimate do not.
TEST(Condition, TheInputCheckTellsAnAutocorrelationFromAnImage) {
  int objects = 0;
  for (const std::string family : {"glyph", "points", "texture", "bars", "glints", "parts"})
    for (uint64_t seed = 1; seed <= 8; ++seed) {
      cv::Mat a = autocorrelation(draw_object(family, seed, 32));
      double mx;
      cv::minMaxLoc(a, nullptr, &mx);
      a /= mx;
      const std::string what = family + " seed " + std::to_string(seed);
      EXPECT_EQ(not_an_autocorrelation(a), "") << what << " exact";
      const double sigma = 0.01 * double(seed);
      const cv::Mat noise = test::gaussian_noise(a.rows, sigma, seed);
      EXPECT_EQ(not_an_autocorrelation(a + 0.5 * (noise + rotate180(noise))), "") << what << " noise " << sigma;
      EXPECT_EQ(not_an_autocorrelation(a + 0.01 / sigma * noise), "") << what << " asymmetric noise 0.01";
      cv::Mat zeroed = a.clone();
      zeroed.at<double>(a.rows / 2, a.cols / 2) = 0;
      EXPECT_EQ(not_an_autocorrelation(zeroed), "") << what << " zeroed";
      ++objects;
    }
  EXPECT_EQ(objects, 48);

  std::mt19937_64 rng(3);
  std::exponential_distribution<double> speckle(1.0);
  cv::Mat frame(127, 127, CV_64F);
  for (int i = 0; i < frame.rows * frame.cols; ++i) frame.at<double>(i / 127, i % 127) = speckle(rng);
  cv::GaussianBlur(frame, frame, cv::Size(0, 0), 1.5);  // speckle grains of a few pixels
  EXPECT_NE(not_an_autocorrelation(frame), "");

  cv::Mat off_centre = cv::Mat::zeros(64, 64, CV_64F);
  render_glyph("latin-F", 20).copyTo(off_centre(cv::Rect(4, 6, 20, 20)));
  EXPECT_NE(not_an_autocorrelation(off_centre + test::gaussian_noise(64, 0.01, 4)), "");

  // An estimate and its reconstruction side by side, centre-cropped across
  // both (a Metzler PNG read without its ROI).
  const cv::Mat est = clean_autocorr("latin-F", 32);  // 63 x 63
  cv::Mat panels = cv::Mat::zeros(63, 126, CV_64F);
  est.copyTo(panels(cv::Rect(0, 0, 63, 63)));
  cv::resize(render_glyph("latin-F", 32), panels(cv::Rect(63, 0, 63, 63)), cv::Size(63, 63));
  EXPECT_NE(not_an_autocorrelation(panels), "");
}

// An elongated object's exact autocorrelation (as iic simulate writes it
// for a foreshortened object) is as elongated: accepted, and padded to a
// square with every lag kept, not cropped to its shorter side.
TEST(Condition, AnElongatedObjectsExactAutocorrelationIsKeptWhole) {
  cv::Mat obj = cv::Mat::zeros(12, 30, CV_64F);
  cv::resize(render_glyph("latin-F", 30), obj, obj.size(), 0, 0, cv::INTER_AREA);
  cv::Mat a;
  autocorrelation(obj).convertTo(a, CV_32F);  // float32, as the file holds it
  a.convertTo(a, CV_64F);
  ASSERT_EQ(a.size(), cv::Size(59, 23));
  EXPECT_EQ(not_an_autocorrelation(a), "");
  const cv::Mat sq = centered_odd_square(a);
  ASSERT_EQ(sq.size(), cv::Size(59, 59));
  EXPECT_EQ(cv::norm(sq(cv::Rect(0, 18, 59, 23)), a, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::countNonZero(sq(cv::Rect(0, 0, 59, 18))), 0);
  // Conditioning may crop to the support, but never inside it: every lag
  // of the input is in its result, unchanged.
  const Conditioned c = condition_autocorr(a);
  EXPECT_GE(c.autocorr.cols, 2 * 21 - 1);  // the F's ink is about 21 px wide here
  EXPECT_NEAR(cv::sum(cv::abs(c.autocorr))[0], cv::sum(cv::abs(a))[0], 1e-6 * cv::sum(cv::abs(a))[0]);
}
