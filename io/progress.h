#pragma once
// One self-overwriting progress line on stderr (iteration, loss, it/s, ETA),
// shown only when stderr is a terminal and not silenced by --quiet, so CI logs
// and redirected output stay clean.
#include <chrono>
#include <string>

namespace iic {

void set_progress_quiet(bool quiet);

class Progress {
 public:
  Progress(std::string label, long total);
  ~Progress();
  void update(long done, double loss);
  void finish();

 private:
  std::string label_;
  long total_;
  bool enabled_;
  bool open_ = false;
  std::chrono::steady_clock::time_point start_, last_;
};

}  // namespace iic
