#pragma once
// Per-iteration records shared by the solvers, and their CSV form.
#include <cmath>
#include <limits>
#include <string>
#include <vector>

namespace iic {

struct IterationRecord {
  long iter = 0;
  int start = 0;          // HIO: which random start; DIP: which ensemble member (the CSV's run column)
  double seconds = 0;     // wall time since the solver started
  double loss = 0;        // the solver's objective (DIP: the loss; HIO: Fourier error)
  double data_error = 0;  // autocorrelation distance of the current estimate
  double image_error = std::numeric_limits<double>::quiet_NaN();  // registered error, if a truth is known
  double holdout_error = std::numeric_limits<double>::quiet_NaN(); // DIP: error on the held-out lags, if any
};

// Columns iter,seconds,loss,data_error[,image_error][,holdout_error] (the
// last when any record has one); written atomically.
void write_trace_csv(const std::string& path, const std::vector<IterationRecord>& records, bool with_image_error);

// A solver keeps one record per iteration: `records` of them must fit in
// half of the machine's memory, or InputError naming `key` (a run of 2e9
// HIO iterations otherwise failed with bad_alloc, or ran out of memory late).
void require_trace_fits(double records, const std::string& key);

}  // namespace iic
