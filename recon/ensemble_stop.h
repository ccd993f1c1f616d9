#pragma once
// The members of a DIP ensemble stop together: at T, the first iteration at
// which any member's own stopping rule ends it (its watched error has not
// improved in `patience` iterations), and each member's result is its best
// iterate up to T. The first member to stop has found the point past which
// the schedule no longer improves this estimate; the others' later minima
// changed the members' errors by nothing on the benchmark
// (docs/quality.md, "The ensemble stops with its first member"), and the
// ensemble's time is its longest member's.
//
// T is the least of the members' own stopping iterations, a property of
// their trajectories alone, so the result is the same whatever the threads'
// timing: a member running ahead of the others keeps the improvements it
// may still have to fall back on (KeptIterates) until the others have
// passed them.
#include <climits>
#include <mutex>
#include <vector>

#include <opencv2/core.hpp>

namespace iic {

class EnsembleStop {
 public:
  // `earliest_own_stop`: no member's own rule can end it before this
  // iteration (the patience, counted from iteration 0).
  EnsembleStop(int members, long earliest_own_stop);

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

 private:
  mutable std::mutex m_;
  std::vector<long> passed_;
  std::vector<bool> done_;
  long limit_ = LONG_MAX;
  int limiting_ = -1;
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
