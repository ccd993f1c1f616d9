#pragma once
// One self-overwriting progress line on stderr (done/total, loss, rate, ETA),
// shown only when stderr is a terminal and not silenced by --quiet, so CI logs
// and redirected output stay clean.
#include <chrono>
#include <string>

namespace iic {

void set_progress_quiet(bool quiet);

// One line on stderr where progress lines are shown (a terminal, no
// --quiet): what a silent wait of more than a few seconds is doing.
void progress_note(const std::string& line);

class Progress {
 public:
  // `unit` names what is counted in the rate ("it/s", "frames/s"); `shown`
  // false: silent (one of several side-by-side tasks, whose lines would mix).
  Progress(std::string label, long total, std::string unit = "it", bool shown = true);
  ~Progress();
  void update(long done, double loss);
  void update(long done);  // without a loss
  void finish();

 private:
  void show(long done, const double* loss);
  std::string label_, unit_;
  long total_;
  bool enabled_;
  bool open_ = false;
  std::chrono::steady_clock::time_point start_, last_;
};

}  // namespace iic
