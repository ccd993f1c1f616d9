#pragma once
// The members of a DIP ensemble stop together: from T, the first iteration
// at which any member's own stopping rule ends it (its watched error has
// not improved in `patience` iterations), each other member ends as soon as
// it has gone a quarter of the patience without improving (at T itself if it
// already has), and each member's result is its best iterate up to its end.
// The first member to stop has found the point past which the schedule no
// longer improves this estimate; a member still improving there goes on
// briefly, one that has stalled ends (docs/quality.md, "The ensemble stops
// with its first member"): the ensemble's time is its longest member's.
//
// T is the least of the members' own stopping iterations, and a member's end
// depends on T and its own trajectory alone, so the result is the same
// whatever the threads' timing: a member running ahead of the others keeps
// the improvements it may still have to fall back on (KeptIterates,
// Improvements) until the others have passed them.
#include <climits>
#include <mutex>
#include <vector>

#include <opencv2/core.hpp>

namespace iic {

class EnsembleStop {
 public:
  // `earliest_own_stop`: no member's own rule can end it before this
  // iteration (the patience, counted from iteration 0). `stall`: from T on,
  // a member ends once this many iterations have passed without an
  // improvement (at most the patience).
  EnsembleStop(int members, long earliest_own_stop, long stall);

  // Member `m` ran iteration `it` and goes on.
  void reached(int m, long it);
  // Member `m`'s own rule ended it after iteration `it`.
  void stopped_itself(int m, long it);
  // Member `m` ended for any reason (its last call).
  void finished(int m);

  long limit() const;         // T so far: the least own stop (LONG_MAX: none yet)
  int limiting_member() const;  // the member that set it (-1: none)
  // T cannot end up below this: the least own stop so far and, for every
  // member still running or yet to start, the iteration it has passed.
  long settled() const;
  long stall() const { return stall_; }

 private:
  mutable std::mutex m_;
  std::vector<long> passed_;
  std::vector<bool> done_;
  long limit_ = LONG_MAX;
  int limiting_ = -1;
  const long stall_;
};

// The iterations at which one member's watched error improved (by its
// stopping rule's tolerance; iteration 0 always does), enough to say where
// it ends once T is known, even after it has run past that point.
class Improvements {
 public:
  void add(long it) { its_.push_back(it); }  // in increasing order
  long last() const { return its_.empty() ? 0 : its_.back(); }  // 0 before any
  // The first iteration t >= from whose last improvement is at least
  // `stall` iterations before it, if that is at most `now`, the last
  // iteration run (later improvements could still move it): else LONG_MAX.
  long stalled_from(long from, long stall, long now) const;
  // The member's end under `stop` so far (LONG_MAX: not yet known).
  long end(const EnsembleStop& stop, long now) const;

 private:
  std::vector<long> its_;
};

// One member's improvements (its best so far as it went): the result at
// any T is the last one at or before T. Those no T can need (older than the
// last one at or before `settled`) are dropped as it goes.
struct KeptIterate {
  long iter = -1;
  cv::Mat image;  // as the network gave it (float32: no rounding)
  double loss = 0, holdout_error = -1;
};

class KeptIterates {
 public:
  void add(KeptIterate k, long settled);
  // The last improvement at or before `limit` (nullptr: none).
  const KeptIterate* at(long limit) const;
  size_t size() const { return kept_.size(); }

 private:
  std::vector<KeptIterate> kept_;
};

}  // namespace iic
