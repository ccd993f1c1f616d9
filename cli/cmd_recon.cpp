// Subcommands of phase retrieval and its evaluation: reconstruct,
// compare-losses, metrics, ssim, net.
#include <iomanip>
#include <iostream>
#include <sstream>

#include "cli/commands.h"
#include "cli/common.h"
#include "cli/recon_config.h"
#include "io/atomic_file.h"
#include "io/error.h"
#include "io/image_io.h"
#include "losses/loss_names.h"
#include "losses/ssim_options.h"
#include "net/unet_summary.h"
#include "physics/autocorr.h"
#include "recon/metrics.h"
#include "recon/pipeline.h"

namespace iic::cli {

namespace {

void add_recon_options(cxxopts::Options& o) {
  o.add_options("reconstruction")("autocorr", "centred autocorrelation image (TIFF/PNG)", cxxopts::value<std::string>())(
      "roi", "x,y,w,h of the autocorrelation image (the Metzler PNGs: 0,0,127,127)", cxxopts::value<std::string>())(
      "size", "latent size N (default (M+1)/2, or the conditioned support)", cxxopts::value<int>())(
      "iters", "DIP iterations", cxxopts::value<int>())("lr", "DIP Adam learning rate", cxxopts::value<double>())(
      "seed", "random seed (both methods)", cxxopts::value<long>())(
      "truth", "true image, for registered errors", cxxopts::value<std::string>())(
      "no-condition", "use the autocorrelation as given")(
      "condition", "KEY=VALUE for conditioning (repeatable), e.g. support=false", cxxopts::value<std::vector<std::string>>())(
      "out", "output folder", cxxopts::value<std::string>());
}

// Command-line flags become config overrides, so the resolved config that is
// written back says everything that was used.
void flags_to_config(const cxxopts::ParseResult& r, Config& c) {
  if (r.count("size")) {
    c.set("dip.size=" + std::to_string(r["size"].as<int>()));
    c.set("hio.size=" + std::to_string(r["size"].as<int>()));
  }
  if (r.count("iters")) c.set("dip.iterations=" + std::to_string(r["iters"].as<int>()));
  if (r.count("lr")) {
    std::ostringstream s;
    s.precision(17);
    s << "dip.lr=" << r["lr"].as<double>();
    c.set(s.str());
  }
  if (r.count("seed")) {
    c.set("dip.seed=" + std::to_string(r["seed"].as<long>()));
    c.set("hio.seed=" + std::to_string(r["seed"].as<long>()));
  }
  if (r.count("no-condition")) c.set("reconstruct.condition=false");
  condition_options_to_config(r, c);
  threads_to_config(r, c);
}

// Conditioned runs refuse what cannot be an autocorrelation; --no-condition
// takes the input as given.
cv::Mat read_autocorr(const cxxopts::ParseResult& r, const ReconstructSetup& setup) {
  if (!r.count("autocorr")) throw InputError("--autocorr is required");
  const std::string path = r["autocorr"].as<std::string>();
  cv::Mat a = read_image(path, roi_option(r));
  require_finite(a, path);
  if (setup.condition) check_autocorrelation_input(a, path, setup.condition_options);
  return a;
}

cv::Mat read_truth(const cxxopts::ParseResult& r) {
  if (!r.count("truth")) return {};
  const std::string path = r["truth"].as<std::string>();
  cv::Mat t = read_image(path);
  require_finite(t, path);
  return t;
}

// A truth far larger or smaller than the reconstruction is scored all the
// same (the registration works on the truth's grid), but the figure then
// says little about the object: say so.
std::string truth_size_note(const cv::Mat& truth, const ReconstructOutcome& o) {
  if (truth.empty() || o.methods.empty()) return "";
  const cv::Mat& rec = o.methods.front().recon;
  const double ratio = double(std::max(truth.cols, truth.rows)) / std::max(1, std::max(rec.cols, rec.rows));
  if (ratio <= 2 && ratio >= 0.5) return "";
  return "the truth is " + std::to_string(truth.cols) + " x " + std::to_string(truth.rows) + " px, the reconstruction " +
         std::to_string(rec.cols) + " x " + std::to_string(rec.rows) +
         " px: the registered error compares them on the truth's grid, where the sizes differ by more than 2x; give "
         "the truth at the reconstruction's scale (the object's pixels, not the albedo's)";
}

void print_outcome(const ReconstructOutcome& o) {
  if (o.conditioned)
    for (const auto& s : o.condition_report.steps) std::cout << "condition: " << s << "\n";
  for (const auto& m : o.methods) {
    std::cout << m.report << "\n  data error " << m.data_error;
    if (m.has_truth) std::cout << ", registered error " << m.registration.error << ", registered SSIM " << m.registered_ssim;
    std::cout << "\n";
  }
  if (o.interrupted) std::cout << "interrupted: the best result so far was written\n";
}

}  // namespace

int cmd_reconstruct(int argc, char** argv) {
  cxxopts::Options o("iic reconstruct", "Phase retrieval from an autocorrelation with HIO, the self-supervised U-Net (dip), or both.");
  add_common_options(o);
  add_recon_options(o);
  o.add_options("reconstruction")("method", "hio, dip, both, or auto (both, and the better by held-out lags)", cxxopts::value<std::string>()->default_value("both"))(
      "loss", "DIP loss (see iic compare-losses --help)", cxxopts::value<std::string>());
  const auto r = parse(o, argc, argv);
  if (r.count("help")) return std::cout << o.help(), 0;
  apply_runtime_options(r);
  if (!r.count("out")) throw InputError("--out is required");
  Config cfg = load_config(r);
  flags_to_config(r, cfg);
  const std::string method = r["method"].as<std::string>();
  if (method != "hio" && method != "dip" && method != "both" && method != "auto")
    throw InputError("--method '" + method + "': expected hio, dip, both or auto");
  cfg.set("reconstruct.methods=" + std::string(method == "both" ? "[hio, dip]" : "[" + method + "]"));
  if (r.count("loss")) cfg.set("dip.loss=" + r["loss"].as<std::string>());
  ReconstructSetup setup = reconstruct_setup_from_config(cfg);
  setup.autocorr = read_autocorr(r, setup);
  setup.truth = read_truth(r);
  RunRecord rec("reconstruct", argc, argv);
  rec.open(r["out"].as<std::string>());
  const ReconstructOutcome out = run_reconstruction(setup, rec.dir());
  rec.summary() = outcome_json(out);
  rec.summary()["seed"] = setup.dip.seed;
  rec.summary()["input"] = r["autocorr"].as<std::string>();
  const std::string note = truth_size_note(setup.truth, out);
  if (!note.empty()) rec.summary()["truth_note"] = note;
  resolve_solver_options(cfg, setup);
  rec.finish(cfg);
  print_outcome(out);
  if (!note.empty()) std::cout << "note: " << note << "\n";
  return out.interrupted ? 130 : 0;
}

int cmd_compare_losses(int argc, char** argv) {
  cxxopts::Options o("iic compare-losses", "The self-supervised reconstruction once per loss, same seed and input.");
  add_common_options(o);
  add_recon_options(o);
  o.add_options("reconstruction")("losses", "comma-separated loss names", cxxopts::value<std::string>()->default_value("ssim,l1,l2,msssim,sqrt_ssim,ssim_l1"))(
      "list", "list the registered losses and exit");
  const auto r = parse(o, argc, argv);
  if (r.count("help")) return std::cout << o.help(), 0;
  if (r.count("list")) {
    std::cout << loss_descriptions();
    return 0;
  }
  apply_runtime_options(r);
  if (!r.count("out")) throw InputError("--out is required");
  Config cfg = load_config(r);
  flags_to_config(r, cfg);
  cfg.set("reconstruct.methods=[dip]");
  std::vector<std::string> names;
  {
    std::stringstream ss(r["losses"].as<std::string>());
    std::string n;
    while (std::getline(ss, n, ','))
      if (!n.empty()) names.push_back(n);
  }
  if (names.empty()) throw InputError("--losses: no loss named");
  ReconstructSetup base = reconstruct_setup_from_config(cfg);
  for (const auto& n : names) {  // fail on a bad name before any run
    base.dip.loss = n;
    base.dip.validate(1 << 20);
  }
  base.autocorr = read_autocorr(r, base);
  base.truth = read_truth(r);
  RunRecord rec("compare-losses", argc, argv);
  rec.open(r["out"].as<std::string>());
  std::ostringstream csv, md;
  csv.precision(6);
  csv << "loss,kept_loss,kept_iteration,data_error,registered_error,registered_ssim,wall_seconds\n";
  md << "| loss | kept loss | kept at iteration | data error | registered error | registered SSIM | wall (s) |\n"
        "|---|---|---|---|---|---|---|\n";
  auto fixed = [](double v, int digits) {
    std::ostringstream o;
    o << std::fixed << std::setprecision(digits) << v;
    return o.str();
  };
  auto f3 = [&](double v) { return fixed(v, 3); };
  std::vector<std::pair<std::string, cv::Mat>> tiles;
  nlohmann::json per;
  bool interrupted = false;
  for (const auto& n : names) {
    ReconstructSetup s = base;
    s.dip.loss = n;
    const std::string sub = rec.path("loss_" + n);
    ensure_directory(sub);
    const ReconstructOutcome out = run_reconstruction(s, sub);
    const MethodOutcome& m = out.methods.at(0);
    // The iterate the DIP kept (its first averaged member's, with an ensemble), as
    // the console's report says it, not the lowest loss over all records.
    const long kept_it = m.details["kept_iterate"]["iteration"].get<long>();
    const double kept_loss = m.details["kept_iterate"]["loss"].get<double>();
    csv << n << "," << kept_loss << "," << kept_it << "," << m.data_error << ","
        << (m.has_truth ? std::to_string(m.registration.error) : "") << ","
        << (m.has_truth ? std::to_string(m.registered_ssim) : "") << "," << m.seconds << "\n";
    md << "| " << n << " | " << f3(kept_loss) << " | " << kept_it << " | " << f3(m.data_error) << " | "
       << (m.has_truth ? f3(m.registration.error) : "-") << " | " << (m.has_truth ? f3(m.registered_ssim) : "-") << " | "
       << fixed(m.seconds, 1) << " |\n";
    std::ostringstream lab;
    lab.precision(3);
    lab << n;
    if (m.has_truth) lab << " err " << m.registration.error;
    tiles.push_back({lab.str(), to_preview_8u(m.has_truth ? m.registration.aligned : m.recon)});
    per[n] = outcome_json(out)["methods"]["dip"];
    std::cout << n << ": " << m.report << "\n";
    if (out.interrupted) {
      interrupted = true;
      break;
    }
  }
  write_text_atomically(rec.path("losses.csv"), csv.str());
  write_text_atomically(rec.path("losses.md"), md.str());
  write_png_8u(rec.path("montage.png"), labelled_row(tiles));
  rec.summary()["losses"] = per;
  rec.summary()["interrupted"] = interrupted;
  rec.summary()["seed"] = base.dip.seed;
  rec.finish(cfg);
  std::cout << md.str();
  return interrupted ? 130 : 0;
}

int cmd_metrics(int argc, char** argv) {
  cxxopts::Options o("iic metrics", "Registered error (over shifts, the 180-degree twin and scale) and SSIM against a truth.");
  add_common_options(o, false);
  o.add_options()("recon", "reconstruction image", cxxopts::value<std::string>())("truth", "true image",
                                                                                  cxxopts::value<std::string>())(
      "autocorr", "measured autocorrelation: also report the data error (against it as given: reconstruct's is "
                  "against the conditioned input, its masked lags left out, so the two differ)", cxxopts::value<std::string>())("json", "print JSON");
  const auto r = parse(o, argc, argv);
  if (r.count("help")) return std::cout << o.help(), 0;
  apply_runtime_options(r);
  if (!r.count("recon") || !r.count("truth")) throw InputError("--recon and --truth are required");
  const cv::Mat rec = read_image(r["recon"].as<std::string>());
  const cv::Mat tru = read_image(r["truth"].as<std::string>());
  require_finite(rec, r["recon"].as<std::string>());
  require_finite(tru, r["truth"].as<std::string>());
  const Registration reg = register_to_truth(rec, tru);
  nlohmann::json j = {{"registered_error", reg.error},
                      {"registered_ssim", registered_ssim(reg, tru)},
                      {"twin", reg.twin},
                      {"shift", {reg.shift_cols, reg.shift_rows}},
                      {"scale", reg.scale}};
  if (r.count("autocorr")) j["data_error"] = data_error(rec, read_image(r["autocorr"].as<std::string>()));
  if (r.count("json")) std::cout << j.dump() << "\n";
  else
    for (auto it = j.begin(); it != j.end(); ++it) std::cout << it.key() << ": " << it.value().dump() << "\n";
  return 0;
}

int cmd_ssim(int argc, char** argv) {
  cxxopts::Options o("iic ssim", "SSIM of two images (Wang 2004: 11x11 Gaussian window, sigma 1.5, K1 0.01, K2 0.03).");
  add_common_options(o, false);
  o.add_options()("images", "A and B", cxxopts::value<std::vector<std::string>>())(
      "data-range", "L (default: max - min of A and B together)", cxxopts::value<double>())(
      "roi", "x,y,w,h applied to both", cxxopts::value<std::string>())(
      "register", "register A onto B first (integer shift, the 180-degree twin, scale: a reconstruction is known "
                  "only up to these; the registered SSIM of every summary.json)")("json", "print {\"ssim\": value}");
  o.parse_positional({"images"});
  o.positional_help("A.tiff B.tiff");
  const auto r = parse(o, argc, argv);
  if (r.count("help")) return std::cout << o.help(), 0;
  apply_runtime_options(r);
  if (!r.count("images") || r["images"].as<std::vector<std::string>>().size() != 2)
    throw InputError("expected two images: iic ssim A.tiff B.tiff");
  const auto files = r["images"].as<std::vector<std::string>>();
  cv::Mat a = read_image(files[0], roi_option(r));
  const cv::Mat b = read_image(files[1], roi_option(r));
  require_finite(a, files[0]);
  require_finite(b, files[1]);
  if (r.count("register")) a = register_to_truth(a, b).aligned;  // onto B's grid
  if (a.size() != b.size())
    throw InputError(files[0] + " (" + std::to_string(a.cols) + " x " + std::to_string(a.rows) + ") and " + files[1] + " (" +
                     std::to_string(b.cols) + " x " + std::to_string(b.rows) + ") differ in size");
  SsimOptions so;
  if (r.count("data-range")) so.data_range = r["data-range"].as<double>();
  else {
    double a0, a1, b0, b1;
    cv::minMaxLoc(a, &a0, &a1);
    cv::minMaxLoc(b, &b0, &b1);
    so.data_range = std::max(a1, b1) - std::min(a0, b0);
    if (!(so.data_range > 0)) so.data_range = 1.0;
  }
  const double v = ssim_value(a, b, so);
  if (r.count("json"))
    std::cout << nlohmann::json({{"ssim", v}, {"data_range", so.data_range}, {"registered", r.count("register") > 0}}).dump()
              << "\n";
  else std::cout << std::setprecision(10) << v << "\n";
  return 0;
}

int cmd_net(int argc, char** argv) {
  cxxopts::Options o("iic net", "The U-Net's layer table and parameter count.");
  add_common_options(o, false);
  const DipOptions dip;  // the network the reconstruction runs: its input channels and output
  o.add_options()("size", "input size N", cxxopts::value<int>()->default_value("64"))(
      "output", "output non-linearity (dip.output)", cxxopts::value<std::string>()->default_value(dip.output));
  const auto r = parse(o, argc, argv);
  if (r.count("help")) return std::cout << o.help(), 0;
  apply_runtime_options(r);
  std::cout << describe_unet(r["size"].as<int>(), dip.input_channels, r["output"].as<std::string>());
  return 0;
}

}  // namespace iic::cli
