#include "recon/pipeline.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <sstream>

#include <opencv2/imgproc.hpp>

#include "io/atomic_file.h"
#include "io/error.h"
#include "io/image_io.h"
#include "io/plot.h"
#include "physics/autocorr.h"

namespace iic {

nlohmann::json condition_report_json(const ConditionReport& r) {
  return {{"steps", r.steps},
          {"asymmetry", r.asymmetry},
          {"symmetrized", r.symmetrized},
          {"background", r.background},
          {"noise_sigma", r.noise_sigma},
          {"peak", r.peak},
          {"snr", r.snr},
          {"exact", r.exact},
          {"zero_lag", r.zero_lag},
          {"zero_lag_original", r.zero_lag_original},
          {"zero_lag_filled", r.zero_lag_filled},
          {"peak_sharpness", r.peak_sharpness},
          {"row_masked", r.row_masked},
          {"col_masked", r.col_masked},
          {"row_z", r.row_z},
          {"col_z", r.col_z},
          {"support_half_extent_lags", {r.support_half_cols, r.support_half_rows}},
          {"object_extent_px", {r.object_extent_cols, r.object_extent_rows}},
          {"latent_size", r.latent_size},
          {"support_threshold_ratio", r.support_threshold_ratio},
          {"spectrum_sigma", r.spectrum_sigma},
          {"spectrum_floor", r.spectrum_floor},
          {"spectrum_zeroed_fraction", r.spectrum_zeroed},
          {"input_size", {r.input_cols, r.input_rows}}};
}

ReconstructOutcome prepare_input(const ReconstructSetup& setup) {
  require_finite(setup.autocorr, "autocorrelation");
  ReconstructOutcome out;
  if (setup.condition) {
    Conditioned c = condition_autocorr(setup.autocorr, setup.condition_options);
    out.input = c.autocorr;
    out.mask = c.mask;
    out.conditioned = true;
    out.condition_report = c.report;
  } else {
    const cv::Mat& a = setup.autocorr;
    if (a.rows < 3 || a.cols < 3) throw InputError("autocorrelation of " + std::to_string(a.cols) + " x " +
                                                   std::to_string(a.rows) + " px is too small (at least 3 x 3)");
    out.input = centered_odd_square(a);
    out.mask = cv::Mat::ones(out.input.size(), CV_64F);
  }
  return out;
}

namespace {

void score(MethodOutcome& m, const cv::Mat& input, const cv::Mat& mask, const cv::Mat& truth) {
  m.data_error = data_error(m.recon, input, mask);
  if (!truth.empty()) {
    m.has_truth = true;
    m.registration = register_to_truth(m.recon, truth);
    m.registered_ssim = registered_ssim(m.registration, truth);
  }
}

void write_method(const std::string& dir, const MethodOutcome& m) {
  write_tiff_f32(dir + "/recon_" + m.method + ".tiff", m.recon);
  write_png_preview(dir + "/recon_" + m.method + ".png", m.recon);
  if (m.has_truth) write_png_preview(dir + "/aligned_" + m.method + ".png", m.registration.aligned);
  write_trace_csv(dir + "/trace_" + m.method + ".csv", m.records, m.has_truth);
}

// The records of one start (all of them for start < 0): seconds until the
// first comes within `fraction` of the last one's value, from the first
// record's time (`own_clock`) or from the solve's start.
double start_to_within(const std::vector<IterationRecord>& records, int start, bool own_clock, bool image_error,
                       double fraction) {
  auto value = [&](const IterationRecord& r) { return image_error ? r.image_error : r.loss; };
  std::vector<const IterationRecord*> run;
  for (const auto& r : records)
    if ((start < 0 || r.start == start) && std::isfinite(value(r))) run.push_back(&r);
  if (run.empty()) return 0;
  const double final_value = value(*run.back());
  const double t0 = own_clock ? run.front()->seconds : 0.0;
  for (const auto* r : run)
    if (value(*r) <= final_value + fraction * std::abs(final_value)) return r->seconds - t0;
  return run.back()->seconds - t0;
}

}  // namespace

double seconds_to_within(const std::vector<IterationRecord>& records, int best_start, bool image_error,
                         double fraction) {
  if (best_start >= 0) return start_to_within(records, best_start, true, image_error, fraction);
  std::vector<int> starts;
  for (const auto& r : records)
    if (std::find(starts.begin(), starts.end(), r.start) == starts.end()) starts.push_back(r.start);
  if (starts.size() <= 1) return start_to_within(records, -1, false, image_error, fraction);
  double latest = 0;  // an ensemble: its last member to settle
  for (const int s : starts) latest = std::max(latest, start_to_within(records, s, false, image_error, fraction));
  return latest;
}

cv::Mat labelled_row(const std::vector<std::pair<std::string, cv::Mat>>& tiles, int tile) {
  // Every title gets as many lines as the longest: the images stay in a row.
  auto lines_of = [](const std::string& label) {
    std::vector<std::string> lines;
    std::stringstream ss(label);
    for (std::string l; std::getline(ss, l, '\n');) lines.push_back(l);
    return lines;
  };
  size_t rows = 1;
  for (const auto& t : tiles) rows = std::max(rows, lines_of(t.first).size());
  const int head = 10 + 15 * int(rows);
  std::vector<cv::Mat> cols;
  for (const auto& [label, img8] : tiles) {
    cv::Mat colour, scaled;
    if (img8.channels() == 1) cv::cvtColor(img8, colour, cv::COLOR_GRAY2BGR);
    else colour = img8;
    cv::resize(colour, scaled, cv::Size(tile, tile), 0, 0, cv::INTER_NEAREST);
    cv::Mat cell(tile + head, tile + 6, CV_8UC3, cv::Scalar(255, 255, 255));
    scaled.copyTo(cell(cv::Rect(3, head, tile, tile)));
    const auto lines = lines_of(label);
    for (size_t k = 0; k < lines.size(); ++k)
      cv::putText(cell, lines[k], {4, 16 + 15 * int(k)}, cv::FONT_HERSHEY_SIMPLEX, 0.42, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
    cols.push_back(cell);
  }
  cv::Mat row;
  cv::hconcat(cols, row);
  return row;
}

// Titled columns: the measured estimate, the truth (when given), each
// reconstruction (registered onto the truth when given: shift and twin
// fitted, so the columns line up) with its errors named, and each
// reconstruction's autocorrelation. Every tile is drawn at one size; the
// titles give the pixel sizes.
void write_montage(const std::string& path, const cv::Mat& measured, const std::vector<MethodOutcome>& methods,
                   const cv::Mat& truth) {
  PreviewOptions sq;
  sq.contrast = Contrast::kSqrt;
  auto size_of = [](const cv::Mat& m) { return std::to_string(m.cols) + " x " + std::to_string(m.rows) + " px"; };
  std::vector<std::pair<std::string, cv::Mat>> tiles = {
      {"measured autocorr\n(sqrt, " + size_of(measured) + ")", to_preview_8u(measured, sq)}};
  if (!truth.empty()) tiles.push_back({"truth\n(" + size_of(truth) + ")", to_preview_8u(truth)});
  for (const auto& m : methods) {
    const cv::Mat shown = m.has_truth ? m.registration.aligned : m.recon;
    std::ostringstream lab;
    lab.precision(3);
    lab << m.method << " (" << size_of(m.recon) << ")\n";
    if (m.has_truth) lab << "registered error " << m.registration.error << "\n";
    lab << "data error " << m.data_error;
    tiles.push_back({lab.str(), to_preview_8u(shown)});
  }
  for (const auto& m : methods)
    tiles.push_back({m.method + " autocorr\n(sqrt)", to_preview_8u(autocorrelation(m.recon), sq)});
  write_png_8u(path, labelled_row(tiles));
}

void write_error_vs_time(const std::string& dir, const std::vector<MethodOutcome>& methods) {
  std::ostringstream csv;
  csv.precision(9);
  csv << "method,seconds,error,kind\n";
  std::vector<PlotSeries> series;
  bool truth = false;
  for (const auto& m : methods) {
    // HIO's starts run side by side: plot the winning one (the CSV has all).
    // A DIP ensemble's members: one line each (they may overlap in time).
    std::map<int, PlotSeries> by_start;
    for (const auto& r : m.records) {
      const double e = m.has_truth ? r.image_error : r.data_error;
      if (!std::isfinite(e)) continue;
      csv << m.method << "," << r.seconds << "," << e << "," << (m.has_truth ? "image_error" : "data_error") << "\n";
      if (m.best_start >= 0 && r.start != m.best_start) continue;
      PlotSeries& s = by_start[r.start];
      s.x.push_back(std::max(r.seconds, 1e-4));
      s.y.push_back(e);
    }
    for (auto& [start, s] : by_start) {
      s.name = m.best_start >= 0   ? m.method + " (best start)"
               : by_start.size() > 1 ? m.method + " run " + std::to_string(start + 1)
                                     : m.method;
      series.push_back(std::move(s));
    }
    // The result itself, a dot at the method's end: the kept iterate (or a
    // DIP ensemble's average, which lies on neither member's curve, or the
    // polished image), as summary.json scores it.
    const double result = m.has_truth ? m.registration.error : m.data_error;
    if (!m.records.empty() && std::isfinite(result))
      series.push_back({m.method + " result", {std::max(m.seconds, 1e-4)}, {result}});
    truth = truth || m.has_truth;
  }
  write_text_atomically(dir + "/error_vs_time.csv", csv.str());
  PlotOptions po;
  po.title = truth ? "registered image error against run time" : "data error against run time";
  po.xlabel = "seconds";
  po.ylabel = truth ? "image error" : "data error";
  po.log_x = true;
  write_line_plot(dir + "/error_vs_time.png", series, po);
}

std::vector<std::string> methods_to_run(const std::vector<std::string>& asked) {
  if (asked.empty()) throw InputError("no reconstruction method given (expected hio, dip, both or auto)");
  for (const auto& m : asked)
    if (m != "hio" && m != "dip" && m != "auto") throw InputError("method '" + m + "': expected hio, dip, both or auto");
  auto has = [&](const char* m) { return std::find(asked.begin(), asked.end(), m) != asked.end(); };
  if (!has("auto")) return asked;
  // auto chooses between the two: both run first, auto last.
  std::vector<std::string> run;
  for (const auto& m : asked)
    if (m != "auto") run.push_back(m);
  for (const char* m : {"hio", "dip"})
    if (!has(m)) run.push_back(m);
  run.push_back("auto");
  return run;
}

namespace {

const MethodOutcome& find_method(const std::vector<MethodOutcome>& done, const std::string& name) {
  for (const auto& m : done)
    if (m.method == name) return m;
  throw std::logic_error("auto: method " + name + " has not run");
}

}  // namespace

MethodOutcome choose_method(const cv::Mat& input, const cv::Mat& mask, const std::vector<MethodOutcome>& done,
                            const HioOptions& hio, const DipOptions& dip) {
  const auto t0 = std::chrono::steady_clock::now();
  const cv::Mat held = holdout_lags(mask, dip.holdout, dip.seed);  // the very lags DIP left out
  const cv::Mat trained = mask.mul(1.0 - held);
  // HIO fits every lag it is given: score a run without the held-out ones.
  const HioSummary scoring = solve_hio(input, hio, trained);
  const double hio_error = data_error(scoring.best, input, held);
  const MethodOutcome& hio_run = find_method(done, "hio");
  const MethodOutcome& dip_run = find_method(done, "dip");
  const double dip_error = data_error(dip_run.recon, input, held);
  MethodOutcome a = dip_error <= hio_error ? dip_run : hio_run;
  const std::string chosen = a.method;
  a.method = "auto";
  const double scoring_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  a.seconds = hio_run.seconds + dip_run.seconds + scoring_seconds;
  const int held_count = cv::countNonZero(held);
  std::ostringstream rep;
  rep.precision(4);
  rep << "auto: chose " << chosen << " (relative error on " << held_count << " held-out lags: hio " << hio_error
      << ", dip " << dip_error << ")";
  a.report = rep.str();
  a.details = {{"choice", chosen},
               {"criterion", "relative error on the held-out lags, after the best scale (lower wins)"},
               {"held_out_lags", held_count},
               {"held_out_error", {{"hio", hio_error}, {"dip", dip_error}}},
               {"scoring_seconds", scoring_seconds}};
  return a;
}

namespace {

// A conditioned support also bounds the object along each axis: HIO gets
// an elongated box for an elongated object (measured on the shared data:
// lower data error on every file tried), unless the user set a box or
// another latent size. DIP keeps its whole latent (a box measured worse
// there: docs/conditioning.md).
void hio_box_from_support(const ReconstructSetup& setup, int M, HioOptions& hio, ReconstructOutcome& out) {
  const ConditionReport& cr = out.condition_report;
  if (!(out.conditioned && setup.condition_options.support && cr.object_extent_rows > 0)) return;
  const int N = (M + 1) / 2;
  auto side = [&](int extent) { return std::clamp(int(std::ceil(setup.condition_options.support_slack * extent)), 1, N); };
  if ((hio.size == 0 || hio.size == N) && hio.support_rows == 0 && hio.support_cols == 0) {
    hio.support_rows = side(cr.object_extent_rows), hio.support_cols = side(cr.object_extent_cols);
    out.support_rows = hio.support_rows, out.support_cols = hio.support_cols;
  }
}

// Every method's options before any runs, so a bad option fails fast.
void validate_methods(const std::vector<std::string>& methods, int M, const HioOptions& hio, const DipOptions& dip) {
  for (const auto& m : methods) {
    if (m == "hio") hio.validate(M);
    else if (m == "dip") dip.validate(M);
    else if (!(dip.holdout > 0))
      throw InputError("method auto compares the methods on held-out lags: it needs dip.holdout > 0 (got " +
                       std::to_string(dip.holdout) + ")");
  }
}

void write_conditioning(const std::string& dir, const cv::Mat& measured, const ReconstructOutcome& out) {
  write_tiff_f32(dir + "/conditioned.tiff", out.input);
  write_tiff_f32(dir + "/mask.tiff", out.mask);
  PreviewOptions sq;
  sq.contrast = Contrast::kSqrt;
  write_png_8u(dir + "/condition_preview.png",
               labelled_row({{"as measured (sqrt)", to_preview_8u(measured, sq)},
                             {"conditioned (sqrt)", to_preview_8u(out.input, sq)},
                             {"mask\n(white: used)", mask_preview_8u(out.mask)}}));
}

MethodOutcome run_hio_method(const ReconstructOutcome& out, const HioOptions& hio, const cv::Mat& truth) {
  MethodOutcome m;
  m.method = "hio";
  const HioSummary s = solve_hio(out.input, hio, out.mask, truth);
  m.recon = s.best, m.records = s.records, m.seconds = s.seconds, m.interrupted = s.interrupted;
  m.best_start = s.best_start;
  m.report = s.brief_report();
  m.details["fourier_floor"] = {{"noise_floor", hio.noise_floor}, {"spectrum_sigma", s.spectrum_sigma}, {"floor", s.floor}};
  return m;
}

MethodOutcome run_dip_method(const ReconstructOutcome& out, const DipOptions& dip, const cv::Mat& truth,
                             const std::string& dir) {
  MethodOutcome m;
  m.method = "dip";
  DipOptions d = dip;
  if (d.checkpoint_every > 0 && !d.checkpoint && !dir.empty())
    d.checkpoint = [&](const cv::Mat& best, long) { write_tiff_f32(dir + "/recon_dip.tiff", best); };
  const DipSummary s = solve_dip(out.input, d, out.mask, truth);
  m.recon = s.best, m.records = s.records, m.seconds = s.seconds, m.interrupted = s.interrupted;
  m.report = s.brief_report();
  if (s.holdout_lags > 0)
    m.details["holdout"] = {{"lags", s.holdout_lags}, {"best_error", s.best_holdout_error}, {"best_iteration", s.best_iter}};
  m.details["termination"] = s.termination;
  // The iterate kept (of the first member averaged, with an ensemble): what the
  // brief report and iic compare-losses quote.
  m.details["kept_iterate"] = {{"member", s.figures_member}, {"iteration", s.best_iter}, {"loss", s.best_loss}};
  if (d.ensemble > 1)
    m.details["ensemble"] = {{"members", s.ensemble_members}, {"seeds", {d.seed, d.seed + uint64_t(d.ensemble) - 1}},
                             {"spread", s.ensemble_spread}, {"side_by_side", s.ensemble_side_by_side},
                             {"stopped_at", {{"iteration", s.ensemble_stop_iteration}, {"member", s.ensemble_stop_member}}},
                             {"member_ends", s.ensemble_member_ends},
                             {"holdout_errors", s.ensemble_holdout_errors},
                             {"left_out", s.ensemble_left_out}};
  m.details["total_variation"] = {{"weight", s.tv_weight}, {"noise_fourier_error", s.noise_error}};
  if (s.refine_ran)
    m.details["pixel_refinement"] = {{"steps", s.refine_steps},
                                     {"kept", s.refine_kept},
                                     {"best_step", s.refine_best_step},
                                     {"holdout_error_before", s.refine_holdout_before},
                                     {"holdout_error_after", s.refine_holdout_after},
                                     {"seconds", s.refine_seconds}};
  m.details["band_limit"] = {{"sigmas", d.band_limit}, {"applied", s.band_limited}, {"removed_energy_fraction", s.band_removed_fraction}};
  if (d.polish_iterations > 0) {
    nlohmann::json& polish = m.details["polish"];
    polish = {{"ran", s.polish_ran}, {"noise_fourier_error", s.polish_noise_error}, {"tolerance", d.polish_tolerance}};
    if (s.polish_ran)
      polish.update({{"kept", s.polished},
                     {"attempts", s.polish_attempts},
                     {"kept_from", s.polish_start},
                     {"fourier_error_before", s.polish_fourier_before},
                     {"fourier_error_after", s.polish_fourier_after},
                     {"seconds", s.polish_seconds}});
  }
  return m;
}

}  // namespace

ReconstructSetup solver_setup_from_config(const Config& c) {
  ReconstructSetup s;
  s.condition_options = condition_options_from_config(c.section("condition"));
  s.dip = dip_options_from_config(c.section("dip"));
  s.hio = hio_options_from_config(c.section("hio"));
  s.dip.hio = s.hio;  // the DIP's HIO start and polish run with the hio section's options
  return s;
}

ReconstructOutcome run_reconstruction(const ReconstructSetup& setup, const std::string& dir) {
  const std::vector<std::string> methods = methods_to_run(setup.methods);
  if (!setup.truth.empty()) require_finite(setup.truth, "truth");
  ReconstructOutcome out = prepare_input(setup);
  const int M = out.input.rows;
  HioOptions hio = setup.hio;
  hio_box_from_support(setup, M, hio, out);
  DipOptions dip = setup.dip;
  if (dip.hio.support_rows == 0 && dip.hio.support_cols == 0)  // the polish's last attempt: HIO's box
    dip.hio.support_rows = hio.support_rows, dip.hio.support_cols = hio.support_cols;
  validate_methods(methods, M, hio, dip);
  const bool write = !dir.empty();
  if (out.conditioned && write) write_conditioning(dir, setup.autocorr, out);
  for (const auto& name : methods) {
    if (name == "auto") {
      out.methods.push_back(choose_method(out.input, out.mask, out.methods, hio, dip));
      if (write) write_method(dir, out.methods.back());
      continue;
    }
    MethodOutcome m = name == "hio" ? run_hio_method(out, hio, setup.truth) : run_dip_method(out, dip, setup.truth, dir);
    score(m, out.input, out.mask, setup.truth);
    if (write) write_method(dir, m);
    out.interrupted = out.interrupted || m.interrupted;
    out.methods.push_back(std::move(m));
    if (out.interrupted) break;  // keep what finished; do not start another method
  }
  if (write) {
    write_montage(dir + "/montage.png", out.input, out.methods, setup.truth);
    write_error_vs_time(dir, out.methods);
  }
  return out;
}

nlohmann::json outcome_json(const ReconstructOutcome& o) {
  nlohmann::json j;
  j["conditioned"] = o.conditioned;
  if (o.conditioned) j["conditioning"] = condition_report_json(o.condition_report);
  j["input_size"] = {o.input.cols, o.input.rows};
  if (o.support_rows > 0) j["support_box"] = {{"rows", o.support_rows}, {"cols", o.support_cols}};
  j["interrupted"] = o.interrupted;
  for (const auto& m : o.methods) {
    nlohmann::json mj = {{"wall_seconds", m.seconds}, {"data_error", m.data_error}, {"iterations", m.records.size()},
                         {"interrupted", m.interrupted}, {"report", m.report}};
    mj["seconds_to_within_5_percent"] = {
        {"of", m.has_truth ? "image_error" : "loss"},
        {"seconds", seconds_to_within(m.records, m.best_start, m.has_truth, 0.05)}};
    if (m.details.is_object()) mj.update(m.details);
    if (m.has_truth) {
      mj["registered_error"] = m.registration.error;
      mj["registered_ssim"] = m.registered_ssim;
      mj["twin"] = m.registration.twin;
    }
    j["methods"][m.method] = mj;
  }
  return j;
}

}  // namespace iic
