#pragma once
// How a DIP ensemble's members become one result. Each member's kept
// iterate is scored on the same held-out lags, which no member was fitted
// to; a member whose error there is more than kFailedMemberRatio times the
// lowest found a worse fit of the data (another basin: on a point cloud a
// smooth blob beside a cloud, on a bar target the bars merged), and an
// average with it is neither solution. Such a member is left out and
// reported. The ratio is set where no real estimate's members were left
// out: on the real exposure series single members, though they fit the
// held-out lags better, agreed less across the exposures (at 1.2, five
// estimates changed and the series became less self-consistent; at 1.5
// SubsampledData's two 50-frame references lost a member and its two-frame
// estimates agreed less with them), while on
// the simulated benchmark every run with a member left out, at 1.5 and at
// 2, came closer to the truth (docs/quality.md, "A member that failed to
// fit is left out"). No LibTorch here: the images are the members' results.
#include <cstddef>
#include <vector>

#include <opencv2/core.hpp>

namespace iic {

constexpr double kFailedMemberRatio = 2;

// The members to average, in order: those whose held-out error is at most
// kFailedMemberRatio x the lowest. Every member where any error is not
// positive (no lags held out: nothing to compare them on).
std::vector<size_t> members_to_average(const std::vector<double>& holdout_errors);

struct EnsembleAverage {
  cv::Mat mean;                 // the averaged members, registered (shift, twin, scale) onto each other
  double spread = 0;            // the median registered error of every member (averaged or not) against `mean`
  std::vector<size_t> averaged, left_out;  // member indices
};

// members[k] with holdout_errors[k] (the same length, at least one member).
EnsembleAverage average_members(const std::vector<cv::Mat>& members, const std::vector<double>& holdout_errors);

}  // namespace iic
