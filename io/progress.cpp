#include "io/progress.h"

#include <unistd.h>

#include <cstdio>

namespace iic {
namespace {
bool g_quiet = false;
}

void set_progress_quiet(bool quiet) { g_quiet = quiet; }

void progress_note(const std::string& line) {
  if (!g_quiet && ::isatty(2)) std::fprintf(stderr, "%s\n", line.c_str());
}

Progress::Progress(std::string label, long total, std::string unit, bool shown)
    : label_(std::move(label)), unit_(std::move(unit)), total_(total), enabled_(shown && !g_quiet && ::isatty(2)) {
  start_ = last_ = std::chrono::steady_clock::now();
}

Progress::~Progress() { finish(); }

void Progress::update(long done, double loss) { show(done, &loss); }
void Progress::update(long done) { show(done, nullptr); }

void Progress::show(long done, const double* loss) {
  if (!enabled_) return;
  const auto now = std::chrono::steady_clock::now();
  if (done < total_ && now - last_ < std::chrono::milliseconds(200)) return;
  last_ = now;
  const double el = std::chrono::duration<double>(now - start_).count();
  const double rate = el > 0 ? done / el : 0.0;
  const double eta = rate > 0 ? (total_ - done) / rate : 0.0;
  if (loss)
    std::fprintf(stderr, "\r%s %ld/%ld  loss %.5g  %.1f %s/s  ETA %.0f s   ", label_.c_str(), done, total_, *loss, rate,
                 unit_.c_str(), eta);
  else
    std::fprintf(stderr, "\r%s %ld/%ld  %.2f %s/s  ETA %.0f s   ", label_.c_str(), done, total_, rate, unit_.c_str(), eta);
  open_ = true;
}

void Progress::finish() {
  if (open_) std::fprintf(stderr, "\n");
  open_ = false;
}

}  // namespace iic
