#include "recon/ensemble_members.h"

#include <algorithm>
#include <stdexcept>

#include "recon/metrics.h"

namespace iic {

namespace {

// The members' images registered onto `reference` (shift, twin, scale) and averaged.
cv::Mat registered_mean(const std::vector<cv::Mat>& members, const cv::Mat& reference) {
  cv::Mat sum = cv::Mat::zeros(reference.size(), CV_64F);
  for (const auto& m : members) sum += register_to_truth(m, reference).aligned;
  return sum / double(members.size());
}

}  // namespace

std::vector<size_t> members_to_average(const std::vector<double>& holdout_errors) {
  std::vector<size_t> kept;
  const bool comparable = !holdout_errors.empty() &&
                          std::all_of(holdout_errors.begin(), holdout_errors.end(), [](double e) { return e > 0; });
  const double lowest = comparable ? *std::min_element(holdout_errors.begin(), holdout_errors.end()) : 0;
  for (size_t k = 0; k < holdout_errors.size(); ++k)
    if (!comparable || holdout_errors[k] <= kFailedMemberRatio * lowest) kept.push_back(k);
  return kept;
}

EnsembleAverage average_members(const std::vector<cv::Mat>& members, const std::vector<double>& holdout_errors) {
  if (members.empty() || members.size() != holdout_errors.size())
    throw std::invalid_argument("average_members: one held-out error per member, at least one member");
  EnsembleAverage a;
  a.averaged = members_to_average(holdout_errors);
  std::vector<cv::Mat> kept;
  for (size_t k = 0; k < members.size(); ++k)
    if (std::find(a.averaged.begin(), a.averaged.end(), k) != a.averaged.end()) kept.push_back(members[k]);
    else a.left_out.push_back(k);
  if (kept.size() == 1) {
    kept.front().convertTo(a.mean, CV_64F);
  } else {
    // Twice: onto the first member, then onto that average, so no member's
    // own position and twin decide.
    a.mean = registered_mean(kept, registered_mean(kept, kept.front()));
  }
  std::vector<double> spread;
  for (const auto& m : members) spread.push_back(register_to_truth(m, a.mean).error);
  std::nth_element(spread.begin(), spread.begin() + spread.size() / 2, spread.end());
  a.spread = spread[spread.size() / 2];
  return a;
}

}  // namespace iic
