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
  s << "iter,seconds,loss,data_error" << (with_image_error ? ",image_error" : "")
    << (with_holdout ? ",holdout_error" : "") << "\n";
  for (const auto& r : records) {
    s << r.iter << "," << r.seconds << "," << r.loss << "," << r.data_error;
    if (with_image_error) s << "," << r.image_error;
    if (with_holdout) s << "," << r.holdout_error;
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
