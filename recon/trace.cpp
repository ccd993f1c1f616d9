#include "recon/trace.h"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <sstream>

#include "io/atomic_file.h"
#include "io/heap_reuse.h"

namespace iic {

void write_trace_csv(const std::string& path, const std::vector<IterationRecord>& records, bool with_image_error) {
  std::ostringstream s;
  s.precision(9);
  const bool with_holdout = std::any_of(records.begin(), records.end(),
                                        [](const IterationRecord& r) { return std::isfinite(r.holdout_error); });
  // run: HIO's start, or the DIP ensemble's member (their iterations follow
  // one another in `iter`; members side by side overlap in `seconds`). A
  // value not computed at an iteration (HIO scores its errors every few) is
  // an empty cell, never "nan".
  auto cell = [&](double v) {
    s << ",";
    if (std::isfinite(v)) s << v;
  };
  s << "run,iter,seconds,loss,data_error" << (with_image_error ? ",image_error" : "")
    << (with_holdout ? ",holdout_error" : "") << "\n";
  for (const auto& r : records) {
    s << r.start << "," << r.iter << "," << r.seconds;
    cell(r.loss), cell(r.data_error);
    if (with_image_error) cell(r.image_error);
    if (with_holdout) cell(r.holdout_error);
    s << "\n";
  }
  write_text_atomically(path, s.str());
}

void require_trace_fits(double records, const std::string& key) {
  std::ostringstream what;
  what << std::setprecision(3) << key << ": the trace of " << records << " iterations (a record each)";
  require_fits_in_memory(records * sizeof(IterationRecord), what.str());
}

}  // namespace iic
