#include "recon/trace.h"

#include <sstream>

#include "io/atomic_file.h"

namespace iic {

void write_trace_csv(const std::string& path, const std::vector<IterationRecord>& records, bool with_image_error) {
  std::ostringstream s;
  s.precision(9);
  s << "iter,seconds,loss,data_error" << (with_image_error ? ",image_error" : "") << "\n";
  for (const auto& r : records) {
    s << r.iter << "," << r.seconds << "," << r.loss << "," << r.data_error;
    if (with_image_error) s << "," << r.image_error;
    s << "\n";
  }
  write_text_atomically(path, s.str());
}

}  // namespace iic
