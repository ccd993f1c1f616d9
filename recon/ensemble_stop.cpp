#include "recon/ensemble_stop.h"

#include <algorithm>

namespace iic {

EnsembleStop::EnsembleStop(int members, long earliest_own_stop, long stall)
    : passed_(static_cast<size_t>(std::max(members, 1)), std::max(earliest_own_stop, 0L) - 1),
      done_(passed_.size(), false),
      stall_(std::max(stall, 1L)) {}

void EnsembleStop::reached(int m, long it) {
  std::lock_guard<std::mutex> lock(m_);
  passed_[size_t(m)] = std::max(passed_[size_t(m)], it);
}

void EnsembleStop::stopped_itself(int m, long it) {
  std::lock_guard<std::mutex> lock(m_);
  if (it < limit_) limit_ = it, limiting_ = m;
  done_[size_t(m)] = true;
}

void EnsembleStop::finished(int m) {
  std::lock_guard<std::mutex> lock(m_);
  done_[size_t(m)] = true;
}

long EnsembleStop::limit() const {
  std::lock_guard<std::mutex> lock(m_);
  return limit_;
}

int EnsembleStop::limiting_member() const {
  std::lock_guard<std::mutex> lock(m_);
  return limiting_;
}

long EnsembleStop::settled() const {
  std::lock_guard<std::mutex> lock(m_);
  long s = limit_;
  // A member still to stop by its own rule will do so after the last
  // iteration it has passed (or, not yet started, no earlier than its patience).
  for (size_t m = 0; m < passed_.size(); ++m)
    if (!done_[m]) s = std::min(s, passed_[m] + 1);
  return s;
}

long Improvements::stalled_from(long from, long stall, long now) const {
  auto next = std::upper_bound(its_.begin(), its_.end(), from);
  const long last = next == its_.begin() ? 0 : *(next - 1);  // at or before `from`
  long t = std::max(from, last + stall);
  // An improvement at or before t restarts the count from it.
  for (; next != its_.end() && *next <= t; ++next) t = *next + stall;
  return t <= now ? t : LONG_MAX;
}

long Improvements::end(const EnsembleStop& stop, long now) const {
  const long T = stop.limit();
  return T == LONG_MAX ? LONG_MAX : stalled_from(T, stop.stall(), now);
}

void KeptIterates::add(KeptIterate k, long settled) {
  kept_.push_back(std::move(k));
  // Keep the last improvement at or before `settled` and all after it.
  size_t first = 0;
  for (size_t i = 0; i < kept_.size(); ++i)
    if (kept_[i].iter <= settled) first = i;
  kept_.erase(kept_.begin(), kept_.begin() + long(first));
}

const KeptIterate* KeptIterates::at(long limit) const {
  const KeptIterate* found = nullptr;
  for (const auto& k : kept_)
    if (k.iter <= limit) found = &k;
  return found;
}

}  // namespace iic
