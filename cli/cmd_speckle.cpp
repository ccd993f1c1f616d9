// Subcommands of the speckle front end: simulate, autocorr, condition.
#include <chrono>
#include <iostream>

#include "cli/commands.h"
#include "cli/common.h"
#include "cli/simulation.h"
#include "io/atomic_file.h"
#include "io/error.h"
#include "io/image_io.h"
#include "io/tiff_stack.h"
#include "physics/autocorr.h"
#include "physics/condition.h"
#include "physics/frontend.h"
#include "recon/pipeline.h"

namespace iic::cli {

int cmd_simulate(int argc, char** argv) {
  cxxopts::Options o("iic simulate", "Speckle camera frames of a known object (the `simulate:` section of the config).");
  add_common_options(o);
  o.add_options()("out", "output folder", cxxopts::value<std::string>());
  const auto r = parse(o, argc, argv);
  if (r.count("help")) return std::cout << o.help(), 0;
  apply_runtime_options(r);
  if (!r.count("out")) throw InputError("--out is required");
  Config cfg = load_config(r);
  const SimulationSetup s = simulation_from_config(cfg);
  const cv::Mat truth = simulated_truth(cfg, s);
  RunRecord rec("simulate", argc, argv);
  rec.open(r["out"].as<std::string>());
  // Each frame goes to the stack as it is made (a 200-frame 4000 x 3000
  // simulation held whole would be 19 GB of doubles).
  const bool as_u16 = s.sim.bit_depth > 0 && s.sim.bit_depth <= 16;
  const cv::Size frame = s.sim.frame_size();
  const double page_bytes = double(frame.width) * frame.height * (as_u16 ? 2 : 4);
  int made = 0;
  write_atomically(rec.path("frames.tiff"), [&](const std::string& tmp) {
    TiffWriter stack(tmp, needs_bigtiff(page_bytes, size_t(s.sim.frames)));
    made = simulate_frames(truth, s.sim, [&](int k, const cv::Mat& f) {
      if (k == 0) write_png_preview(rec.path("frame0.png"), f);
      stack.write(tiff_stack_page(f, as_u16));
    });
    stack.close();
  });
  const bool stopped = made < s.sim.frames;  // Ctrl-C: the frames so far
  write_tiff_f32(rec.path("truth.tiff"), truth);
  write_png_preview(rec.path("truth.png"), truth);
  const cv::Mat ac = autocorrelation(truth);
  write_tiff_f32(rec.path("autocorr_true.tiff"), ac);
  PreviewOptions sq;
  sq.contrast = Contrast::kSqrt;
  write_png_preview(rec.path("autocorr_true.png"), ac, sq);
  rec.summary()["frames"] = made;
  rec.summary()["subimages"] = made * s.sim.tiles_x * s.sim.tiles_y;
  rec.summary()["seed"] = s.sim.seed;
  rec.summary()["truth_size"] = {truth.cols, truth.rows};
  rec.summary()["interrupted"] = stopped;
  resolve_simulation(cfg, s);
  rec.finish(cfg);
  if (stopped) std::cout << "simulate: interrupted after " << made << " of " << s.sim.frames << " frames\n";
  std::cout << "wrote " << made << " frames (" << made * s.sim.tiles_x * s.sim.tiles_y << " speckle realizations) to "
            << rec.path("frames.tiff") << "\n";
  return stopped ? 130 : 0;
}

// What `iic autocorr` ran with, as a run file's input: and frontend:
// sections (config.yaml: `iic run --config` on it runs the same front end).
Config frontend_config(const cxxopts::ParseResult& r, const FrontEndOptions& fo, int crop) {
  YAML::Node root(YAML::NodeType::Map);
  root["input"]["frames"] = r["frames"].as<std::vector<std::string>>();
  if (r.count("roi")) root["input"]["roi"] = r["roi"].as<std::string>();
  if (r.count("dark")) root["input"]["dark"] = r["dark"].as<std::string>();
  root["frontend"]["subimage"] = fo.subimage;
  root["frontend"]["crop"] = crop;
  root["frontend"]["fft_plan"] = fo.fft_plan;
  return Config::from_node(root, "iic autocorr");
}

int cmd_autocorr(int argc, char** argv) {
  cxxopts::Options o("iic autocorr", "Front end: frames -> sub-images -> autocorrelation and power-spectrum estimates.");
  add_common_options(o, false);
  o.add_options()("frames", "images, multi-page TIFF stacks or folders (repeatable)", cxxopts::value<std::vector<std::string>>())(
      "subimage", "sub-image size S", cxxopts::value<int>()->default_value("449"))(
      "dark", "dark frame, or a dark stack or folder (averaged), to subtract", cxxopts::value<std::string>())(
      "crop", "keep the central CROP x CROP lags (e.g. 127 for a 64 x 64 object)", cxxopts::value<int>()->default_value("0"))(
      "roi", "x,y,w,h of each frame to use", cxxopts::value<std::string>())(
      "fft-plan", "patient (measured once per machine, cached) or estimate",
      cxxopts::value<std::string>()->default_value("patient"))("out", "output folder", cxxopts::value<std::string>());
  o.parse_positional({"frames"});
  o.show_positional_help();  // --help lists --frames too
  const auto r = parse(o, argc, argv);
  if (r.count("help")) return std::cout << o.help(), 0;
  apply_runtime_options(r);
  if (!r.count("frames") || !r.count("out")) throw InputError("--frames and --out are required");
  FrontEndOptions fo;
  fo.subimage = r["subimage"].as<int>();
  fo.fft_plan = r["fft-plan"].as<std::string>();
  fo.threads = threads_option(r);
  // A dark stack (or folder) is averaged; one dark frame is its own mean.
  if (r.count("dark")) fo.dark = mean_frame(FrameSource({r["dark"].as<std::string>()}, roi_option(r)));
  const int crop = r["crop"].as<int>();
  if (crop < 0 || crop > fo.subimage) throw InputError("--crop: must be in 0.." + std::to_string(fo.subimage));
  FrameSource src(r["frames"].as<std::vector<std::string>>(), roi_option(r));
  require_frame_fits(fo, src.frame_size(0), src.name(0));  // before the FrontEnd plans the transform
  RunRecord rec("autocorr", argc, argv);
  rec.open(r["out"].as<std::string>());
  FrontEnd fe(fo);  // plans the transform (from the wisdom file once measured)
  const auto t0 = std::chrono::steady_clock::now();
  fe.add_frames(src.size(), frame_rows(src));
  const auto t1 = std::chrono::steady_clock::now();
  FrontEndResult res = fe.finish();
  const double frames_seconds = std::chrono::duration<double>(t1 - t0).count();
  const double finish_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count();
  if (crop > 0) {
    res.autocorr = crop_center(res.autocorr, crop, crop);
    res.power_spectrum = crop_center(res.power_spectrum, crop, crop);
  }
  write_tiff_f32(rec.path("autocorr.tiff"), res.autocorr);
  write_tiff_f32(rec.path("power_spectrum.tiff"), res.power_spectrum);
  PreviewOptions sq;
  sq.contrast = Contrast::kSqrt;
  sq.lo_percentile = 1, sq.hi_percentile = 99.9;
  write_png_preview(rec.path("autocorr.png"), res.autocorr, sq);
  write_png_preview(rec.path("power_spectrum.png"), res.power_spectrum, sq);
  rec.summary()["frames"] = res.frames;
  rec.summary()["subimages"] = res.subimages;
  rec.summary()["subimage"] = fo.subimage;
  rec.summary()["tiles_per_frame"] = {res.tiles_x, res.tiles_y};
  rec.summary()["crop"] = crop;
  // Reading, decoding and transforming the frames (not planning, the final
  // estimates or writing), and the estimates from the sums.
  rec.summary()["frames_seconds"] = frames_seconds;
  rec.summary()["estimate_seconds"] = finish_seconds;
  rec.summary()["frames_per_second"] = frames_seconds > 0 ? double(res.frames) / frames_seconds : 0.0;
  const bool stopped = res.frames < long(src.size());  // Ctrl-C: the estimates are from the frames before it
  rec.summary()["interrupted"] = stopped;
  rec.finish(frontend_config(r, fo, crop));
  if (stopped) std::cout << "front end: interrupted after " << res.frames << " of " << src.size() << " frames\n";
  std::cout << "front end: " << res.frames << " frames, " << res.subimages << " sub-images of " << fo.subimage << " px -> "
            << rec.path("autocorr.tiff") << "\n";
  return stopped ? 130 : 0;
}

int cmd_condition(int argc, char** argv) {
  cxxopts::Options o("iic condition", "Condition a measured autocorrelation: symmetrize, background, zero lag, lines, support.");
  add_common_options(o);
  o.add_options()("autocorr", "centred autocorrelation image", cxxopts::value<std::string>())(
      "roi", "x,y,w,h to read (the Metzler PNGs: 0,0,127,127)", cxxopts::value<std::string>())(
      "condition", "KEY=VALUE for the condition section (repeatable), e.g. lines=false",
      cxxopts::value<std::vector<std::string>>())("out", "output folder", cxxopts::value<std::string>());
  const auto r = parse(o, argc, argv);
  if (r.count("help")) return std::cout << o.help(), 0;
  apply_runtime_options(r);
  if (!r.count("autocorr") || !r.count("out")) throw InputError("--autocorr and --out are required");
  Config cfg = load_config(r);
  condition_options_to_config(r, cfg);
  const ConditionOptions co = condition_options_from_config(cfg.section("condition"));
  const std::string path = r["autocorr"].as<std::string>();
  const cv::Mat a = read_image(path, roi_option(r));
  require_finite(a, path);
  check_autocorrelation_input(a, path, co);
  const Conditioned c = condition_autocorr(a, co);
  RunRecord rec("condition", argc, argv);
  rec.open(r["out"].as<std::string>());
  write_tiff_f32(rec.path("conditioned.tiff"), c.autocorr);
  write_tiff_f32(rec.path("mask.tiff"), c.mask);
  PreviewOptions sq;
  sq.contrast = Contrast::kSqrt;
  write_png_8u(rec.path("preview.png"), labelled_row({{"as measured (sqrt)", to_preview_8u(a, sq)},
                                                      {"conditioned (sqrt)", to_preview_8u(c.autocorr, sq)},
                                                      {"mask\n(white: used)", mask_preview_8u(c.mask)}}));
  rec.summary()["conditioning"] = condition_report_json(c.report);
  rec.summary()["input"] = path;
  rec.finish(cfg);
  for (const auto& s : c.report.steps) std::cout << "- " << s << "\n";
  std::cout << "SNR " << c.report.snr << "; latent size " << c.report.latent_size << "; wrote " << rec.path("conditioned.tiff") << "\n";
  return 0;
}

}  // namespace iic::cli
