#pragma once
// Reconstruction as a user runs it: condition the measured autocorrelation,
// run the methods asked for on the same input, score them, and write every
// result file. Shared by `iic reconstruct`, `iic compare-losses` and `iic run`.
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "io/config.h"
#include "physics/condition.h"
#include "recon/dip.h"
#include "recon/hio.h"
#include "recon/metrics.h"

namespace iic {

struct ReconstructSetup {
  cv::Mat autocorr;              // centred, as measured (after any ROI)
  cv::Mat truth;                 // optional true image (for image errors)
  bool condition = true;
  ConditionOptions condition_options;
  std::vector<std::string> methods{"hio", "dip"};
  DipOptions dip;
  HioOptions hio;
};

struct MethodOutcome {
  std::string method;            // "hio" or "dip"
  cv::Mat recon;
  std::vector<IterationRecord> records;
  int best_start = -1;           // HIO: the winning start (error_vs_time plots its records)
  double seconds = 0;
  double data_error = 0;         // against the conditioned input, masked lags excluded
  bool has_truth = false;
  Registration registration;     // against the truth, when given
  double registered_ssim = 0;
  bool interrupted = false;
  std::string report;            // the solver's brief report
  nlohmann::json details;        // method-specific figures for summary.json (DIP: the polish)
};

struct ReconstructOutcome {
  cv::Mat input;                 // the autocorrelation the methods saw (conditioned or as given)
  cv::Mat mask;                  // 1 = used
  bool conditioned = false;
  ConditionReport condition_report;
  // Support box (rows, cols) HIO got from the conditioned support's extent
  // (ceil(support_slack x extent), at most N); 0 x 0 when none was set.
  int support_rows = 0, support_cols = 0;
  std::vector<MethodOutcome> methods;
  bool interrupted = false;
};

// Prepares the input the solvers see: conditioned (and cropped to 2N-1), or
// made odd and square and centred as given.
ReconstructOutcome prepare_input(const ReconstructSetup& setup);

// The condition, dip and hio sections of `c` mapped onto a setup (methods,
// input and truth are the caller's): one reading of the keys for the CLI's
// config files and the Python module's keyword options.
ReconstructSetup solver_setup_from_config(const Config& c);

// Runs setup.methods on the prepared input and writes, into `out_dir`:
// [conditioned.tiff, mask.tiff, condition_preview.png,] recon_M.tiff,
// recon_M.png, trace_M.csv for each method M, montage.png,
// error_vs_time.csv and error_vs_time.png. Returns what it did. An empty
// `out_dir` writes nothing (the Python module: the same results in memory).
ReconstructOutcome run_reconstruction(const ReconstructSetup& setup, const std::string& out_dir);

// The methods run for `asked`: "auto" adds whichever of hio and dip is
// missing and goes last. InputError for an unknown or empty list.
std::vector<std::string> methods_to_run(const std::vector<std::string>& asked);

// `--method auto`: the better of the HIO and DIP results in `done`, by a
// criterion that needs no truth: each one's relative error on the lags DIP
// held out (DipOptions::holdout, the same seed). HIO fits every lag it is
// given, so it is scored by a second run without those lags. The copy of the
// winner is named "auto"; its details name the choice and both errors.
MethodOutcome choose_method(const cv::Mat& input, const cv::Mat& mask, const std::vector<MethodOutcome>& done,
                            const HioOptions& hio, const DipOptions& dip);

// Seconds until the trace first comes within `fraction` of its final
// value: of the image error when `image_error`, else of the loss. With
// best_start >= 0 (HIO) only that start's records, on its own clock. With
// best_start < 0 and records of several starts (a DIP ensemble's members,
// one after another or side by side): each member's time to within
// `fraction` of its own final value on the solve's clock, the latest of
// them (the ensemble's result needs every member).
double seconds_to_within(const std::vector<IterationRecord>& records, int best_start, bool image_error,
                         double fraction);

// JSON for summary.json: conditioning report and each method's errors and times.
nlohmann::json outcome_json(const ReconstructOutcome& o);
nlohmann::json condition_report_json(const ConditionReport& r);

// Montage, a titled column each: measured autocorrelation | the truth (when
// given) | each reconstruction (registered to the truth when given) with its
// registered and data errors | each reconstruction's autocorrelation.
void write_montage(const std::string& path, const cv::Mat& measured, const std::vector<MethodOutcome>& methods,
                   const cv::Mat& truth = cv::Mat());

// error_vs_time.csv (method,seconds,error) and .png (log seconds): image error
// with a truth, data error otherwise.
void write_error_vs_time(const std::string& dir, const std::vector<MethodOutcome>& methods);

// Labelled side-by-side tiles (8-bit, each scaled to `tile` px).
cv::Mat labelled_row(const std::vector<std::pair<std::string, cv::Mat>>& tiles, int tile = 180);

}  // namespace iic
