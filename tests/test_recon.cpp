// HIO and the error metrics.
#include <gtest/gtest.h>

#include <algorithm>
#include <climits>
#include <random>

#include <opencv2/imgproc.hpp>

#include "io/error.h"
#include "physics/autocorr.h"
#include "physics/glyphs.h"
#include "recon/ensemble_members.h"
#include "recon/ensemble_stop.h"
#include "recon/gaussian_noise.h"
#include "recon/hio.h"
#include "recon/metrics.h"
#include "recon/pipeline.h"
#include "recon/torus.h"
#include "test_util.h"

using namespace iic;

TEST(Metrics, RegisteredErrorIsZeroForShiftedTwinnedScaledCopies) {
  const cv::Mat t = render_glyph("latin-R", 24);
  cv::Mat big = cv::Mat::zeros(32, 32, CV_64F);
  cv::Mat scaled = 3.5 * t;
  scaled.copyTo(big(cv::Rect(5, 2, 24, 24)));
  EXPECT_LT(register_to_truth(big, t).error, 1e-7);
  const Registration tw = register_to_truth(rotate180(big), t);
  EXPECT_LT(tw.error, 1e-7);
  EXPECT_TRUE(tw.twin);
  EXPECT_NEAR(tw.scale, 1 / 3.5, 1e-9);
  EXPECT_LT(iic::test::max_abs_diff(tw.aligned, t), 1e-9);
}

// A trace registers every iterate against one truth with one registrar
// (the truth's transform kept): each call must give what a registration of
// its own gives, bit for bit, whatever came before it, across a change of
// shape too, and the kept transform must give the lags a direct sum gives.
TEST(Metrics, OneRegistrarForATraceGivesEachCallsOwnRegistration) {
  const cv::Mat t = render_glyph("latin-R", 24);
  TruthRegistrar reuse(t);
  for (int k = 0; k < 6; ++k) {
    const int n = k < 4 ? 30 : 27;  // a change of shape after four calls
    const cv::Mat r = iic::test::gaussian_noise(n, 1.0, 40 + k) + 0.5;
    const Registration a = reuse(r), b = TruthRegistrar(t)(r);
    EXPECT_EQ(a.error, b.error) << k;
    EXPECT_EQ(a.twin, b.twin) << k;
    EXPECT_EQ(a.shift_rows, b.shift_rows) << k;
    EXPECT_EQ(a.shift_cols, b.shift_cols) << k;
    EXPECT_EQ(a.scale, b.scale) << k;
    EXPECT_EQ(cv::norm(a.aligned, b.aligned, cv::NORM_INF), 0.0) << k;
  }
  const cv::Mat u = iic::test::gaussian_noise(7, 1.0, 50), v = iic::test::gaussian_noise(7, 1.0, 51);
  CrossCorrelator xc(u, 7, 7);
  xc.correlate(v);  // a first call must leave nothing behind
  const cv::Mat C = xc.correlate(u);
  EXPECT_LT(iic::test::max_abs_diff(C, autocorrelation_direct(u)), 1e-12 * cv::norm(u, cv::NORM_L2SQR));
}

TEST(Metrics, RegisteredErrorIsPositiveOtherwise) {
  const cv::Mat t = render_glyph("latin-R", 24);
  cv::Mat mirrored;
  cv::flip(t, mirrored, 1);  // a mirror image is not an ambiguity of the autocorrelation
  EXPECT_GT(register_to_truth(mirrored, t).error, 0.2);
  EXPECT_GT(register_to_truth(render_glyph("cjk-wang", 24), t).error, 0.2);
  EXPECT_EQ(register_to_truth(cv::Mat::zeros(24, 24, CV_64F), t).error, 1.0);
  EXPECT_THROW(register_to_truth(t, cv::Mat::zeros(24, 24, CV_64F)), InputError);
  // A closed form: a half-energy copy, r = t + u with u orthogonal, gives sqrt(1/2).
  cv::Mat a = cv::Mat::zeros(1, 9, CV_64F), b = cv::Mat::zeros(1, 9, CV_64F);
  a.at<double>(0, 4) = 1;
  b.at<double>(0, 4) = 1, b.at<double>(0, 0) = 1;
  EXPECT_NEAR(register_to_truth(b, a).error, std::sqrt(0.5), 1e-12);
}

TEST(Metrics, DataErrorIsZeroForTheTrueAutocorrelationAndRespectsTheMask) {
  const cv::Mat t = render_glyph("greek-sigma", 20);
  const cv::Mat ac = 7.0 * autocorrelation(t);
  EXPECT_LT(data_error(t, ac), 1e-12);
  cv::Mat corrupt = ac.clone(), mask = cv::Mat::ones(ac.size(), CV_64F);
  corrupt.at<double>(19, 19) = 1e9;
  mask.at<double>(19, 19) = 0;
  EXPECT_GT(data_error(t, corrupt), 0.5);
  EXPECT_LT(data_error(t, corrupt, mask), 1e-12);
}

TEST(EnsembleMembers, AMemberThatFitsTheHeldOutLagsFarWorseIsLeftOut) {
  using V = std::vector<size_t>;
  EXPECT_EQ(members_to_average({0.02, 0.05}), (V{0}));
  EXPECT_EQ(members_to_average({0.05, 0.02, 0.021}), (V{1, 2}));
  EXPECT_EQ(members_to_average({0.02, 0.02 * kFailedMemberRatio}), (V{0, 1}));  // at the ratio: kept
  EXPECT_EQ(members_to_average({0.02, 0.03, 0.0399}), (V{0, 1, 2}));
  // Without held-out lags (error -1) nothing is compared: every member.
  EXPECT_EQ(members_to_average({-1, -1}), (V{0, 1}));
  EXPECT_EQ(members_to_average({0.02, -1, 0.5}), (V{0, 1, 2}));
  EXPECT_EQ(members_to_average({0.3}), (V{0}));
}

TEST(EnsembleMembers, TheAverageIsOfTheMembersKeptAndTheSpreadOfAll) {
  // Two copies of a glyph at other positions, one of them its 180-degree
  // twin, and a member that found a blob instead.
  const cv::Mat g = render_glyph("latin-R", 16);
  cv::Mat a = cv::Mat::zeros(24, 24, CV_64F), b = a.clone(), blob = a.clone();
  g.copyTo(a(cv::Rect(2, 3, 16, 16)));
  cv::Mat twin = rotate180(g) * 2.0;  // registration fits the scale too
  twin.copyTo(b(cv::Rect(6, 5, 16, 16)));
  cv::GaussianBlur(a, blob, cv::Size(0, 0), 4.0);

  const EnsembleAverage alike = average_members({a, b}, {0.10, 0.15});
  EXPECT_EQ(alike.averaged, (std::vector<size_t>{0, 1}));
  EXPECT_TRUE(alike.left_out.empty());
  EXPECT_LT(register_to_truth(alike.mean, g).error, 1e-6);  // the glyph, whole
  EXPECT_LT(alike.spread, 1e-6);

  const EnsembleAverage failed = average_members({a, blob, b}, {0.10, 0.25, 0.12});
  EXPECT_EQ(failed.averaged, (std::vector<size_t>{0, 2}));
  EXPECT_EQ(failed.left_out, (std::vector<size_t>{1}));
  EXPECT_LT(register_to_truth(failed.mean, g).error, 1e-6);  // the blob is not in it
  // The spread is every member's against the mean: the blob's is the upper median of 0, 0 and its own.
  EXPECT_LT(failed.spread, 1e-6);

  const EnsembleAverage one = average_members({blob, a}, {0.30, 0.10});
  EXPECT_EQ(one.left_out, (std::vector<size_t>{0}));
  EXPECT_EQ(cv::norm(one.mean - a, cv::NORM_INF), 0.0);  // the member itself, where it stands
  const double blob_error = register_to_truth(blob, a).error;
  EXPECT_GT(blob_error, 0.2);
  EXPECT_DOUBLE_EQ(one.spread, blob_error);  // the upper median of two: the disagreement is reported

  EXPECT_THROW(average_members({a, b}, {0.1}), std::invalid_argument);
  EXPECT_THROW(average_members({}, {}), std::invalid_argument);
}

TEST(EnsembleStop, TheLimitIsTheLeastOwnStopInWhateverOrderTheMembersReport) {
  // Three members whose own rules stop them at 700, 420 and 900: the
  // ensemble stops at 420 (member 1), reported in any order.
  const std::vector<long> own = {700, 420, 900};
  std::vector<int> order = {0, 1, 2};
  do {
    EnsembleStop stop(3, 200, 50);
    EXPECT_EQ(stop.limit(), LONG_MAX);
    EXPECT_EQ(stop.limiting_member(), -1);
    for (int m : order) stop.stopped_itself(m, own[size_t(m)]);
    EXPECT_EQ(stop.limit(), 420);
    EXPECT_EQ(stop.limiting_member(), 1);
  } while (std::next_permutation(order.begin(), order.end()));
}

TEST(EnsembleStop, SettledIsWhatNoOwnStopStillToComeCanUndercut) {
  // No member's rule stops it before its patience (200); a member that has
  // passed iteration p can stop no earlier than p + 1; a member that ended
  // for another reason (budget, divergence, the ensemble) stops nothing.
  EnsembleStop stop(2, 200, 50);
  EXPECT_EQ(stop.settled(), 200);  // neither has started
  stop.reached(0, 150);
  EXPECT_EQ(stop.settled(), 200);
  stop.reached(0, 500), stop.reached(1, 320);
  EXPECT_EQ(stop.settled(), 321);
  stop.stopped_itself(0, 510);
  EXPECT_EQ(stop.settled(), 321);  // member 1 may still stop before 510
  stop.reached(1, 600);
  EXPECT_EQ(stop.settled(), 510);  // it cannot any more
  stop.finished(1);
  EXPECT_EQ(stop.settled(), 510);
  EnsembleStop never(2, LONG_MAX, 50);  // patience 0: no member stops itself
  never.reached(0, 1000);
  EXPECT_EQ(never.settled(), LONG_MAX);
}

TEST(KeptIterates, AtAnyLimitNotBelowSettledGiveTheUnprunedListsAnswer) {
  // A member's improvements, pruned as they come against a rising
  // `settled`, against the whole list searched by hand: the same
  // improvement at every limit the ensemble can still reach.
  const std::vector<long> improved = {0, 3, 10, 50, 51, 120, 300, 301, 450, 800};
  const std::vector<long> settled = {-1, 0, 2, 40, 60, 60, 200, 301, 301, 500};
  KeptIterates kept;
  for (size_t i = 0; i < improved.size(); ++i) {
    KeptIterate k;
    k.iter = improved[i];
    k.loss = double(i);
    kept.add(k, settled[i]);
    for (long limit = settled[i]; limit <= 1000; ++limit) {
      long expected = -1;
      for (size_t j = 0; j <= i; ++j)
        if (improved[j] <= limit) expected = improved[j];
      const KeptIterate* got = kept.at(limit);
      ASSERT_EQ(got ? got->iter : -1, expected) << "limit " << limit << " after " << i + 1 << " improvements";
    }
  }
  EXPECT_EQ(kept.size(), 2u);  // 450 (the last at or before 500) and 800
}

TEST(Improvements, AMembersEndIsItsFirstStallFromTheStopAsAScanFindsIt) {
  // Random improvement histories against a scan of every iteration from
  // `from`: the first t whose last improvement (iteration 0 at the
  // latest) is `stall` or more before it; unknown (LONG_MAX) while the
  // history so far does not reach it.
  std::mt19937 rng(7);
  for (int trial = 0; trial < 200; ++trial) {
    const long n = 20 + long(rng() % 200), stall = 1 + long(rng() % 12);
    std::vector<bool> improved(size_t(n), false);
    improved[0] = true;
    Improvements imp;
    for (long t = 0; t < n; ++t) {
      if (t > 0) improved[size_t(t)] = rng() % 4 == 0 || (trial % 3 == 0 && t < n / 2);
      if (improved[size_t(t)]) imp.add(t);
      for (long from = 0; from <= t; ++from) {
        long expected = LONG_MAX, last = 0;
        for (long u = 0; u <= t && expected == LONG_MAX; ++u) {
          if (improved[size_t(u)]) last = u;
          if (u >= from && u - last >= stall) expected = u;
        }
        ASSERT_EQ(imp.stalled_from(from, stall, t), expected)
            << "trial " << trial << ", from " << from << ", now " << t << ", stall " << stall;
      }
    }
  }
  // Through the ensemble's stop: unknown before it has a limit.
  EnsembleStop stop(2, 8, 3);
  Improvements imp;
  for (long t : {0, 2, 9, 11}) imp.add(t);
  EXPECT_EQ(imp.end(stop, 20), LONG_MAX);
  stop.stopped_itself(1, 10);
  EXPECT_EQ(imp.end(stop, 13), LONG_MAX);  // 11 improved: 14 is the first stall, not yet run
  EXPECT_EQ(imp.end(stop, 20), 14);
}

// The torus's shift against an independent reading: the circular shift of
// a block that puts it whole and centred, found by trying every shift.
TEST(Torus, TheShiftPutsABlockAcrossTheEdgeWholeInTheMiddle) {
  const int n = 64;
  for (int width : {5, 20, 54}) {
    for (int start = 0; start < n; start += 7) {
      std::vector<double> p(n, 0.01);  // a background the shift must ignore
      for (int k = 0; k < width; ++k) p[(start + k) % n] = 1.0;
      const int64_t s = recentring_shift(p);
      // Where the block's first element lands after the shift, and its centre.
      const int64_t first = ((start + s) % n + n) % n;
      EXPECT_LE(first + width, n) << "width " << width << " from " << start << ": cut by the edge after shift " << s;
      const double centre = first + (width - 1) / 2.0;
      EXPECT_LE(std::abs(centre - (n - 1) / 2.0), 1.5) << "width " << width << " from " << start;
    }
  }
}

// A sigma's two heavy bars 40 apart on a latent of 52: their circular mean
// lies in the 12-px gap between them the other way round, which would put
// the edge through the object's middle; the shift must keep it whole.
TEST(Torus, AnObjectWithTwoHeavyEndsStaysWhole) {
  const int n = 52;
  for (int start = 0; start < n; start += 5) {
    std::vector<double> p(n, 0.0);
    for (int k = 0; k <= 40; ++k) p[(start + k) % n] = (k < 3 || k > 37) ? 10.0 : 0.5;
    const int64_t s = recentring_shift(p);
    const int64_t first = ((start + s) % n + n) % n;
    EXPECT_LE(first + 41, n) << "from " << start << ": cut by the edge after shift " << s;
  }
}

TEST(Torus, NoShiftForACentredOrUniformOrEmptyProfile) {
  const int n = 33;
  std::vector<double> centred(n, 0.0), uniform(n, 2.0), empty(n, 0.0), off_by_half(n, 0.0);
  for (int k = 10; k <= 22; ++k) centred[k] = 1;    // centre 16 = (n - 1) / 2
  for (int k = 10; k <= 23; ++k) off_by_half[k] = 1;  // centre 16.5: within a pixel
  EXPECT_EQ(recentring_shift(centred), 0);
  EXPECT_EQ(recentring_shift(off_by_half), 0);
  EXPECT_EQ(recentring_shift(uniform), 0);
  EXPECT_EQ(recentring_shift(empty), 0);
  std::vector<double> nan(n, 0.0);
  nan[3] = std::nan("");
  EXPECT_EQ(recentring_shift(nan), 0);
}

TEST(Torus, RowsAndColumnsAreShiftedApart) {
  const int n = 16;
  cv::Mat img = cv::Mat::zeros(n, n, CV_64F);
  img(cv::Rect(14, 1, 2, 3)).setTo(1.0);  // columns 14-15 and 0-1 (below), rows 1-3
  img(cv::Rect(0, 1, 2, 3)).setTo(1.0);
  const auto [dr, dc] = recentring_shifts(img.ptr<double>(), n);
  EXPECT_EQ(dr, 6);             // rows 1-3, centre 2 -> 8 (within a pixel of 7.5)
  EXPECT_EQ((dc + n) % n, 8);   // columns 14..17 (mod 16), centre 15.5 -> 7.5
}

TEST(Hio, RecoversACleanObject) {
  // Judged by the median of five seeds: HIO is chaotic. Seeds 1-12 measured
  // (estimate plans): latin-F below 1e-3 on 11, 0.147 on one; cjk-zhong
  // 0.0004-0.0012 on all.
  for (const char* g : {"latin-F", "cjk-zhong"}) {
    const cv::Mat t = render_glyph(g, 32);
    std::vector<double> errors;
    for (uint64_t seed = 1; seed <= 5; ++seed) {
      HioOptions o;
      o.seed = seed;
      const HioSummary s = solve_hio(autocorrelation(t), o, cv::Mat(), t);
      errors.push_back(register_to_truth(s.best, t).error);
      ASSERT_FALSE(s.records.empty());
      EXPECT_EQ(long(s.records.size()), s.iterations);
      EXPECT_TRUE(std::isfinite(s.records.back().image_error));
      double mn;
      cv::minMaxLoc(s.best, &mn, nullptr);
      EXPECT_GE(mn, 0.0);
    }
    EXPECT_LT(test::median(errors), 0.01) << g;
  }
}

TEST(Hio, StartsFromAGivenImageOnItsSupport) {
  // A blurred, noisy copy of the truth as the start: one start, on the
  // start's bright pixels grown by 2, recovers the truth; nothing outside.
  const cv::Mat t = render_glyph("latin-F", 32);
  cv::Mat start;
  cv::GaussianBlur(t, start, cv::Size(0, 0), 1.0);
  cv::Mat noise(t.size(), CV_64F);
  cv::randu(noise, 0.0, 0.1);
  cv::Mat on;
  cv::Mat(start > 0.05).convertTo(on, CV_64F, 1.0 / 255);
  start += noise.mul(on);
  HioOptions o;
  o.iterations = 300, o.er_iterations = 50, o.starts = 4;
  const HioSummary s = solve_hio(autocorrelation(t), o, cv::Mat(), cv::Mat(), start);
  EXPECT_EQ(s.iterations, 350);  // one start, whatever `starts` says
  EXPECT_LT(register_to_truth(s.best, t).error, 0.01);
  double smax;
  cv::minMaxLoc(start, nullptr, &smax);
  cv::Mat grown = start > 0.05 * smax;
  cv::dilate(grown, grown, cv::getStructuringElement(cv::MORPH_RECT, cv::Size(5, 5)));
  EXPECT_EQ(cv::norm(s.best, cv::NORM_L1, ~grown), 0.0);
  EXPECT_THROW(solve_hio(autocorrelation(t), o, cv::Mat(), cv::Mat(), cv::Mat::ones(31, 32, CV_64F)), InputError);
  EXPECT_THROW(solve_hio(autocorrelation(t), o, cv::Mat(), cv::Mat(), cv::Mat::zeros(32, 32, CV_64F)), InputError);
}

TEST(Hio, TheLocatorSetOfAPointIsItsAutocorrelationsLagsShiftedThere) {
  // Two points a and b: the lags are 0 and +-(b - a); the locator set of a
  // alone is a + those lags, each grown by one: 3 x 3 blocks at a, b and
  // 2a - b (one column of it on the grid).
  const int N = 16;
  cv::Mat obj = cv::Mat::zeros(N, N, CV_64F), a_only = obj.clone();
  obj.at<double>(6, 5) = obj.at<double>(9, 11) = 1;  // a = (6, 5), b = (9, 11); 2a - b = (3, -1): off the grid
  a_only.at<double>(6, 5) = 1;
  const cv::Mat on = locator_support(autocorrelation(obj), a_only);
  cv::Mat expected = cv::Mat::zeros(N, N, CV_8U);
  for (const cv::Point c : {cv::Point(5, 6), cv::Point(11, 9), cv::Point(-1, 3)})
    cv::rectangle(expected, cv::Rect(c.x - 1, c.y - 1, 3, 3), cv::Scalar(255), cv::FILLED);
  EXPECT_EQ(cv::countNonZero(on != expected), 0);
  EXPECT_EQ(cv::countNonZero(on), 9 + 9 + 3);
  EXPECT_THROW(locator_support(autocorrelation(obj), cv::Mat::zeros(N - 1, N - 1, CV_64F)), InputError);
}

TEST(Hio, TheLocatorSetOfALetterHoldsTheGlintsItLacksAndLittleElse) {
  const int N = 32;
  const cv::Mat obj = render_glyph("F-glints", N);
  cv::Mat letter = obj.clone();
  letter.at<double>(1, N - 2) = letter.at<double>(N - 2, 1) = 0;  // the glints (physics/glyphs.cpp)
  const cv::Mat on = locator_support(autocorrelation(obj), letter);
  EXPECT_EQ(cv::countNonZero((obj > 0) & ~on), 0);  // the whole object, glints included
  EXPECT_LT(cv::countNonZero(on), N * N / 2);
}

TEST(Pipeline, SecondsToWithinAreTheFirstRecordNearTheFinalValuePerMember) {
  auto rec = [](int start, double seconds, double err) {
    IterationRecord r;
    r.start = start, r.seconds = seconds, r.image_error = err, r.loss = 10 * err;
    return r;
  };
  // One run: 1.0 at 0 s, 0.52 at 1 s, 0.5 at 2 s: within 5 % of 0.5 at 1 s.
  const std::vector<IterationRecord> one = {rec(0, 0, 1.0), rec(0, 1, 0.52), rec(0, 2, 0.5)};
  EXPECT_DOUBLE_EQ(seconds_to_within(one, -1, true, 0.05), 1.0);
  EXPECT_DOUBLE_EQ(seconds_to_within(one, -1, false, 0.05), 1.0);  // the loss: the same shape
  EXPECT_DOUBLE_EQ(seconds_to_within(one, -1, true, 0.01), 2.0);
  // Two members side by side (the same clock): the first settles at 1 s
  // (0.3, final 0.29), the second at 3 s; the first member's 0.3 at 1 s is
  // also within 5 % of the second's final 0.41, which must not count.
  std::vector<IterationRecord> two = {rec(0, 0, 1.0), rec(0, 1, 0.3), rec(0, 2, 0.29)};
  for (const auto& r : {rec(1, 0, 0.9), rec(1, 2, 0.8), rec(1, 3, 0.42), rec(1, 4, 0.41)}) two.push_back(r);
  EXPECT_DOUBLE_EQ(seconds_to_within(two, -1, true, 0.05), 3.0);
  // HIO's best start on its own clock: start 1 from its first record.
  EXPECT_DOUBLE_EQ(seconds_to_within(two, 1, true, 0.05), 3.0);
}

TEST(Hio, SameSeedSameResult) {
  const cv::Mat t = render_glyph("latin-5", 24);
  HioOptions o;
  o.iterations = 50, o.er_iterations = 10, o.starts = 2, o.seed = 9;
  const HioSummary a = solve_hio(autocorrelation(t), o), b = solve_hio(autocorrelation(t), o);
  EXPECT_EQ(cv::norm(a.best - b.best), 0.0);
}

TEST(Hio, ThreadCountDoesNotChangeTheResult) {
  // Starts run side by side, each seeded from (seed, start): one thread and
  // three must pick the same start and give the same image, bit for bit.
  const cv::Mat t = render_glyph("greek-lambda", 24);
  HioOptions o;
  o.iterations = 60, o.er_iterations = 10, o.starts = 5, o.seed = 4;
  o.threads = 1;
  const HioSummary one = solve_hio(autocorrelation(t), o, cv::Mat(), t);
  o.threads = 3;
  const HioSummary three = solve_hio(autocorrelation(t), o, cv::Mat(), t);
  EXPECT_EQ(one.threads, 1);
  EXPECT_EQ(three.threads, 3);
  EXPECT_EQ(one.best_start, three.best_start);
  EXPECT_EQ(cv::norm(one.best - three.best), 0.0);
  ASSERT_EQ(one.records.size(), three.records.size());
  for (size_t i = 0; i < one.records.size(); ++i) {
    EXPECT_EQ(one.records[i].iter, three.records[i].iter);
    EXPECT_EQ(one.records[i].start, three.records[i].start);
    EXPECT_EQ(one.records[i].loss, three.records[i].loss);
  }
  // Different starts really are different draws.
  EXPECT_NE(one.records[0].loss, one.records[size_t(o.iterations + o.er_iterations)].loss);
}

TEST(Hio, ShrinkwrapAndAutocorrSupportRun) {
  const cv::Mat t = render_glyph("latin-F", 24);
  HioOptions o;
  o.support = "autocorr";
  o.shrinkwrap = true;
  const HioSummary s = solve_hio(autocorrelation(t), o, cv::Mat(), t);
  EXPECT_LT(register_to_truth(s.best, t).error, 0.2);  // seeds 0-11 measured: at most 3e-4
}

TEST(Hio, MaskedLagsDoNotConstrain) {
  const cv::Mat t = render_glyph("cjk-zhong", 24);
  cv::Mat ac = autocorrelation(t), mask = cv::Mat::ones(ac.size(), CV_64F);
  ac.row(23) *= 0.0;    // centre row (zero lag included) destroyed ...
  mask.row(23) *= 0.0;  // ... and masked
  // HIO is chaotic: one seed's outcome moves with the last bit of the FFT
  // plan, so compare medians over five seeds. Seeds 1-12 measured (estimate
  // plans): masked 0.32-0.44 (median 0.34), trusted 0.644-0.650.
  std::vector<double> masked, trusted;
  for (uint64_t seed = 1; seed <= 5; ++seed) {
    HioOptions o;
    o.seed = seed;
    o.starts = 8;
    masked.push_back(register_to_truth(solve_hio(ac, o, mask, t).best, t).error);
    trusted.push_back(register_to_truth(solve_hio(ac, o, cv::Mat(), t).best, t).error);
  }
  EXPECT_LT(test::median(masked), 0.45);
  EXPECT_LT(test::median(masked), 0.8 * test::median(trusted)) << "masking must beat trusting the destroyed row";
}

TEST(Hio, SupportBoxBoundsTheObject) {
  // An elongated object: the rows x cols box recovers it, and nothing
  // outside the box is ever non-zero.
  cv::Mat t = cv::Mat::zeros(24, 24, CV_64F);
  render_glyph("latin-F", 12).copyTo(t(cv::Rect(0, 0, 12, 12)));
  cv::Mat tall = cv::Mat::zeros(24, 24, CV_64F);
  cv::resize(t(cv::Rect(0, 0, 12, 12)), tall(cv::Rect(0, 0, 8, 20)), cv::Size(8, 20));
  // HIO is chaotic (one seed's result depends on the FFT plan's last bits,
  // which depend on what the process planned before): five seeds.
  std::vector<double> boxed, square;
  for (uint64_t seed = 1; seed <= 5; ++seed) {
    HioOptions o;
    o.support_rows = 21, o.support_cols = 9, o.seed = seed;
    const HioSummary s = solve_hio(autocorrelation(tall), o);
    cv::Mat outside = s.best.clone();
    outside(cv::Rect(0, 0, 9, 21)).setTo(0.0);
    EXPECT_EQ(cv::norm(outside), 0.0);
    boxed.push_back(register_to_truth(s.best, tall).error);
    o.support_rows = o.support_cols = 0;  // the whole 24 x 24 latent
    square.push_back(register_to_truth(solve_hio(autocorrelation(tall), o).best, tall).error);
  }
  // What the box buys: most seeds land close, while the square leaves most
  // in a poorer solution. Seeds 1-12 measured (estimate plans): box
  // 0.004-0.150 (median 0.057, 11 of 12 below 0.07), square 0.010-0.198
  // (median 0.155, 10 of 12 above 0.11); so any five seeds' medians are
  // at most 0.059 and at least 0.119.
  for (size_t k = 0; k < boxed.size(); ++k) std::printf("seed %zu: box %.3f, square %.3f\n", k + 1, boxed[k], square[k]);
  EXPECT_LT(test::median(boxed), 0.1);
  EXPECT_LT(test::median(boxed), 0.7 * test::median(square));
  HioOptions o;
  o.support_rows = 25;
  EXPECT_THROW(solve_hio(autocorrelation(tall), o), InputError);
}

TEST(Hio, InvalidOptionsAreErrors) {
  const cv::Mat ac = autocorrelation(render_glyph("latin-F", 16));
  HioOptions o;
  o.size = 40;  // needs a 79 x 79 autocorrelation
  EXPECT_THROW(solve_hio(ac, o), InputError);
  o = HioOptions();
  o.beta = 0;
  EXPECT_THROW(solve_hio(ac, o), InputError);
  o = HioOptions();
  o.support = "circle";
  EXPECT_THROW(solve_hio(ac, o), InputError);
  EXPECT_THROW(solve_hio(cv::Mat::zeros(31, 31, CV_64F), HioOptions()), InputError);  // nothing to retrieve
  EXPECT_THROW(solve_hio(cv::Mat::ones(30, 30, CV_64F), HioOptions()), InputError);   // even size
  // A trace (one record per iteration) that cannot be held is named before
  // the run, for both solvers: 2e9 iterations x 4 starts, x 2 members.
  o = HioOptions();
  o.iterations = 2000000000;
  try {
    o.validate(ac.rows);
    ADD_FAILURE() << "a trace of 8e9 records was accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("hio.iterations"), std::string::npos) << e.what();
  }
  DipOptions d;
  d.iterations = 2000000000;
  EXPECT_THROW(d.validate(ac.rows), InputError);
  d.iterations = 1500;
  EXPECT_NO_THROW(d.validate(ac.rows));
}

TEST(Hio, ZeroIterationsGiveTheStartingGuess) {
  const cv::Mat ac = autocorrelation(render_glyph("latin-F", 16));
  HioOptions o;
  o.iterations = 0, o.er_iterations = 0, o.starts = 1;
  const HioSummary s = solve_hio(ac, o);
  EXPECT_EQ(s.best.rows, 16);
  EXPECT_TRUE(cv::checkRange(s.best));
}

TEST(Hio, SpectrumNoiseLevelIsZeroOnExactDataAndMatchesAddedNoise) {
  const cv::Mat t = render_glyph("latin-F", 32);
  const cv::Mat ac = autocorrelation(t);
  HioOptions o;
  o.iterations = 10, o.er_iterations = 0, o.starts = 1;
  const HioSummary exact = solve_hio(ac, o);
  EXPECT_EQ(exact.spectrum_sigma, 0.0);
  EXPECT_EQ(exact.floor, 0.0);
  // Symmetric white noise of std s on M x M lags: each bin of the (real)
  // transform has standard deviation s * M.
  double peak;
  cv::minMaxLoc(ac, nullptr, &peak);
  const double s = 0.01 * peak;
  const HioSummary noisy = solve_hio(ac + test::centrosymmetric_noise(ac.rows, s, 3), o);
  const double expected = s * ac.rows;
  std::printf("spectrum sigma %.4g, expected %.4g\n", noisy.spectrum_sigma, expected);
  EXPECT_NEAR(noisy.spectrum_sigma, expected, 0.2 * expected);
  EXPECT_DOUBLE_EQ(noisy.floor, o.noise_floor * noisy.spectrum_sigma);
}

TEST(Hio, NoiseFloorHelpsOnNoisyData) {
  // Without the floor HIO imposes the noise's magnitudes on every
  // noise-only bin (measured on the simulated front-end 'F': 0.80 -> 0.32).
  // Seeds 1-12 on this case (estimate plans): floored 0.27-0.37, plain
  // 0.44-0.55, so any three floored stay below any three plain.
  const cv::Mat t = render_glyph("latin-F", 32);
  const cv::Mat ac = autocorrelation(t);
  const cv::Mat noisy = test::with_noise_of_peak(ac, 0.01, 5);
  std::vector<double> floored, plain;
  for (uint64_t seed : {1, 2, 3}) {
    HioOptions o;
    o.seed = seed;
    floored.push_back(register_to_truth(solve_hio(noisy, o).best, t).error);
    o.noise_floor = 0;
    plain.push_back(register_to_truth(solve_hio(noisy, o).best, t).error);
    std::printf("seed %d: floor %.3f, none %.3f\n", int(seed), floored.back(), plain.back());
  }
  EXPECT_LT(*std::max_element(floored.begin(), floored.end()), *std::min_element(plain.begin(), plain.end()));
  HioOptions bad;
  bad.noise_floor = -1;
  EXPECT_THROW(solve_hio(ac, bad), InputError);
  // Nothing above the floor (a deep negative zero lag lowers every bin):
  // a clear error, not a blank image reported with Fourier error 0.
  cv::Mat hopeless = test::centrosymmetric_noise(31, 1.0, 2);
  hopeless.at<double>(15, 15) = -1000;
  HioOptions o;
  EXPECT_THROW(solve_hio(hopeless, o), InputError);
  o.noise_floor = 0;
  EXPECT_NO_THROW(solve_hio(hopeless, o));
}

TEST(Auto, ChoosesTheMethodThatExplainsTheHeldOutLags) {
  // Clean data; one method clearly right, the other clearly wrong, each way
  // round. HIO is scored by its own run on the lags DIP trained on.
  const cv::Mat t = render_glyph("latin-F", 16);
  const cv::Mat ac = autocorrelation(t), mask = cv::Mat::ones(ac.size(), CV_64F);
  DipOptions dip;  // only its holdout fraction and seed are used
  MethodOutcome hio_run, dip_run;
  hio_run.method = "hio", dip_run.method = "dip";
  HioOptions broken;
  broken.iterations = 0, broken.er_iterations = 0;  // HIO returns its random start
  dip_run.recon = t.clone();
  const MethodOutcome a = choose_method(ac, mask, {hio_run, dip_run}, broken, dip);
  EXPECT_EQ(a.method, "auto");
  EXPECT_EQ(a.details["choice"], "dip");
  EXPECT_EQ(cv::norm(a.recon - t), 0.0);
  EXPECT_LT(a.details["held_out_error"]["dip"].get<double>(), 1e-9);
  EXPECT_GT(a.details["held_out_error"]["hio"].get<double>(), 0.1);

  dip_run.recon = test::random_image(16, 16, 3);  // DIP wrong, HIO left to converge
  hio_run.recon = t.clone();
  const MethodOutcome b = choose_method(ac, mask, {hio_run, dip_run}, HioOptions{}, dip);
  EXPECT_EQ(b.details["choice"], "hio");
  EXPECT_LT(b.details["held_out_error"]["hio"].get<double>(), b.details["held_out_error"]["dip"].get<double>());
  EXPECT_EQ(b.details["held_out_lags"].get<int>(), cv::countNonZero(holdout_lags(mask, dip.holdout, dip.seed)));
}

TEST(Auto, RunsBothMethodsFirstAndRejectsUnknownOnes) {
  EXPECT_EQ(methods_to_run({"auto"}), (std::vector<std::string>{"hio", "dip", "auto"}));
  EXPECT_EQ(methods_to_run({"dip", "auto"}), (std::vector<std::string>{"dip", "hio", "auto"}));
  EXPECT_EQ(methods_to_run({"hio"}), (std::vector<std::string>{"hio"}));
  EXPECT_THROW(methods_to_run({"magic"}), InputError);
  EXPECT_THROW(methods_to_run({}), InputError);
}

namespace {

// n standard normal values of one key (sigma 1 on a zero input).
std::vector<float> noise_values(int64_t n, uint64_t key) {
  const std::vector<float> zero(size_t(n), 0.0f);
  std::vector<float> g(static_cast<size_t>(n));
  add_gaussian_noise(zero.data(), g.data(), 0, n, 1.0f, key);
  return g;
}

}  // namespace

TEST(GaussianNoise, IsStandardNormalByItsMomentsAndItsDistribution) {
  // 2^21 values: the standard errors of the mean, the variance, the
  // skewness and the excess kurtosis are 0.0007, 0.001, 0.0017 and 0.0034.
  const int64_t n = int64_t(1) << 21;
  std::vector<float> g = noise_values(n, noise_key(3, 1));
  double m1 = 0, m2 = 0, m3 = 0, m4 = 0;
  for (float v : g) m1 += v, m2 += double(v) * v, m3 += double(v) * v * v, m4 += double(v) * v * v * v;
  m1 /= n, m2 /= n, m3 /= n, m4 /= n;
  EXPECT_NEAR(m1, 0.0, 0.004);
  EXPECT_NEAR(m2, 1.0, 0.006);
  EXPECT_NEAR(m3, 0.0, 0.01);
  EXPECT_NEAR(m4 - 3.0, 0.0, 0.02);
  // Kolmogorov-Smirnov against Phi: at 2^21 values, D above 0.0011 (1.63 /
  // sqrt(n), 1 %) would reject; an error of the polynomials' size (1e-6)
  // or a wrong quadrant would push it far above.
  std::sort(g.begin(), g.end());
  double d = 0;
  for (int64_t i = 0; i < n; i += 7) {
    const double phi = 0.5 * std::erfc(-double(g[size_t(i)]) / std::sqrt(2.0));
    d = std::max({d, std::abs(phi - double(i) / n), std::abs(phi - double(i + 1) / n)});
  }
  EXPECT_LT(d, 0.0011);
  // Tails: P(|g| > 3) = 0.0027; the largest |g| is bounded by the 24-bit
  // radius, sqrt(2 ln 2^24) = 5.77.
  const double beyond3 = double(std::lower_bound(g.begin(), g.end(), -3.0f) - g.begin() + (g.end() - std::upper_bound(g.begin(), g.end(), 3.0f))) / n;
  EXPECT_NEAR(beyond3, 0.0027, 0.0003);
  EXPECT_LE(std::max(-g.front(), g.back()), 5.78f);
}

TEST(GaussianNoise, NeighboursKeysAndPairsAreUncorrelated) {
  const int64_t n = int64_t(1) << 20;
  const std::vector<float> a = noise_values(n, noise_key(3, 1)), b = noise_values(n, noise_key(3, 2)),
                           c = noise_values(n, noise_key(4, 1));
  auto corr = [&](const std::vector<float>& x, const std::vector<float>& y, int64_t lag, bool squares) {
    double s = 0;
    for (int64_t i = 0; i + lag < n; ++i) {
      const double u = x[size_t(i)], v = y[size_t(i + lag)];
      s += squares ? (u * u - 1) * (v * v - 1) / 2 : u * v;  // each term's variance 1
    }
    return s / double(n - lag);
  };
  // Standard error 1 / sqrt(n) = 0.001: bounds at 5 of them.
  for (int64_t lag : {1, 2, 3, 16})
    for (bool squares : {false, true}) EXPECT_NEAR(corr(a, a, lag, squares), 0.0, 0.005) << "lag " << lag << (squares ? " squares" : "");
  EXPECT_NEAR(corr(a, b, 0, false), 0.0, 0.005);  // another draw
  EXPECT_NEAR(corr(a, c, 0, false), 0.0, 0.005);  // another seed
  EXPECT_NEAR(corr(a, b, 0, true), 0.0, 0.005);
}

TEST(GaussianNoise, AnySplitOfTheRangeAndTheVectorLoopGiveTheSameBits) {
  // A range cut anywhere (odd ends split a pair) gives the same values; an
  // index computed alone runs the plain build's scalar code, the bulk of a
  // range the CPU's widest vector clone, so they also agree bit for bit
  // (the file is built without contraction into fused multiply-adds).
  const int64_t n = 1001;
  std::vector<float> z(static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i) z[size_t(i)] = 0.001f * float(i);
  std::vector<float> whole(static_cast<size_t>(n)), split(whole), single(whole);
  const uint64_t key = noise_key(11, 7);
  add_gaussian_noise(z.data(), whole.data(), 0, n, 0.03f, key);
  const std::vector<int64_t> cuts = {0, 3, 4, 333, 334, 700, n};  // ranges of 3, 1, 329, 1, 366 and 301
  for (size_t c = 0; c + 1 < cuts.size(); ++c) add_gaussian_noise(z.data(), split.data(), cuts[c], cuts[c + 1], 0.03f, key);
  for (int64_t i = 0; i < n; ++i) add_gaussian_noise(z.data(), single.data(), i, i + 1, 0.03f, key);
  int64_t differ_split = 0, differ_single = 0;
  for (int64_t i = 0; i < n; ++i) {
    differ_split += split[size_t(i)] != whole[size_t(i)];
    differ_single += single[size_t(i)] != whole[size_t(i)];
  }
  EXPECT_EQ(differ_split, 0);
  EXPECT_EQ(differ_single, 0);
  EXPECT_THROW(add_gaussian_noise(z.data(), whole.data(), 5, 4, 1.0f, key), std::invalid_argument);
}
