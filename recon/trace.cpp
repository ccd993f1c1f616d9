#include "recon/trace.h"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <sstream>

#include "io/atomic_file.h"
#include "io/error.h"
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
  const double bytes = records * sizeof(IterationRecord), memory = physical_memory_bytes();
  if (memory <= 0 || bytes <= memory / 2) return;
  std::ostringstream m;
  m << std::setprecision(3) << key << ": " << records << " iterations' records (one per iteration) need " << bytes / 1e9
    << " GB, more than half of this machine's " << memory / 1e9 << " GB";
  throw InputError(m.str());
}

}  // namespace iic
