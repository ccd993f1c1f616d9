// The main job: one scene file in, every stage it needs run, a report out.
#include <cmath>
#include <filesystem>
#include <iostream>
#include <optional>
#include <sstream>

#include <opencv2/imgproc.hpp>

#include "cli/commands.h"
#include "cli/common.h"
#include "physics/geometry_json.h"
#include "cli/recon_config.h"
#include "cli/run_keys.h"
#include "cli/simulation.h"
#include "io/atomic_file.h"
#include "io/error.h"
#include "io/image_io.h"
#include "io/interrupt.h"
#include "io/plot.h"
#include "io/roi.h"
#include "physics/autocorr.h"
#include "physics/frontend.h"
#include "physics/glint.h"
#include "physics/glyphs.h"
#include "physics/rectify.h"
#include "physics/scene.h"

namespace iic::cli {

namespace {

struct Stage {
  std::string name;
  bool ran;
  std::string why;
};

std::string num(double v, int prec = 4) {
  std::ostringstream s;
  s.precision(prec);
  s << v;
  return s.str();
}

}  // namespace

namespace {

// What the stages pass on: the data, and the report's record of each stage.
struct RunState {
  explicit RunState(RunRecord& r) : rec(r) {}
  RunRecord& rec;
  std::vector<Stage> stages;
  cv::Mat truth, autocorr;
  std::optional<cv::Point> glint_pos;
  nlohmann::json& summary() { return rec.summary(); }
};

// Geometry, when given: the predicted resolution belongs in the report.
void resolution_stage(const Config& cfg, RunState& st) {
  if (!cfg.root().has("scene")) {
    st.stages.push_back({"resolution", false, "no scene: section, so no geometry to predict from"});
    return;
  }
  const Scene scene = scene_from_config(cfg.section("scene"));
  st.summary()["resolution"] = resolution_json(scene);
  st.stages.push_back({"resolution", true, "the scene gives the geometry (t, R, optics)"});
}

// Simulated or measured frames through the front end: the autocorrelation.
void frames_stages(const Config& cfg, RunState& st) {
  const ConfigSection in = cfg.section("input"), fe_cfg = cfg.section("frontend");
  const bool sim = has_simulation(cfg);
  const std::optional<SimulationSetup> simulation =
      sim ? std::optional<SimulationSetup>(simulation_from_config(cfg)) : std::nullopt;
  FrontEndOptions fo;
  fo.subimage = fe_cfg.get_int32("subimage", simulation ? simulation->sim.subimage : 449);
  fo.fft_plan = fe_cfg.get_string("fft_plan", fo.fft_plan);
  std::optional<cv::Rect> roi;
  if (in.has("roi")) roi = parse_roi(in.get_string("roi", ""));
  // A dark stack (or folder) is averaged; one dark frame is its own mean.
  if (in.has("dark")) fo.dark = mean_frame(FrameSource({in.get_string("dark", "")}, roi));
  // The first frame's size is checked before the FrontEnd plans its transform.
  std::optional<FrameSource> measured;
  if (sim) {
    require_frame_fits(fo, simulation->sim.frame_size(), "frontend.subimage: the simulated frame");
  } else {
    measured.emplace(in.get_strings("frames", {}), roi);
    require_frame_fits(fo, measured->frame_size(0), measured->name(0));
  }
  FrontEnd fe(fo);
  if (sim) {
    const SimulationSetup& s = *simulation;
    st.truth = simulated_truth(cfg, s, &st.glint_pos);
    write_tiff_f32(st.rec.path("truth.tiff"), st.truth);
    write_png_preview(st.rec.path("truth.png"), st.truth);
    int shown = 0;
    simulate_frames(st.truth, s.sim, [&](int, const cv::Mat& f) {
      if (!shown++) write_png_preview(st.rec.path("frame0.png"), f);
      fe.add_frame(f, "simulated frame");
    });
    st.stages.push_back({"simulate", true, "the scene asks for a simulated object (" + s.object + ", " +
                                               std::to_string(s.sim.frames) + " frames, seed " + std::to_string(s.sim.seed) + ")"});
    st.summary()["seed"] = s.sim.seed;
  } else {
    st.stages.push_back({"simulate", false, "the scene gives measured frames"});
    fe.add_frames(measured->size(), frame_rows(*measured));
  }
  FrontEndResult res = fe.finish();
  const long asked = measured ? long(measured->size()) : long(simulation->sim.frames);
  const std::string of_all = res.frames < asked ? " (interrupted: of " + std::to_string(asked) + ")" : "";
  // No crop by default: conditioning finds the support, and it needs lags
  // beyond the support to tell the background and fixed-pattern lines apart.
  const int crop = fe_cfg.get_int32("crop", 0);
  if (crop < 0 || crop > res.autocorr.rows) fe_cfg.fail("crop", "0 (none) or a size up to the sub-image size");
  st.autocorr = crop > 0 ? crop_center(res.autocorr, crop, crop) : centered_odd_square(res.autocorr);
  write_tiff_f32(st.rec.path("autocorr.tiff"), st.autocorr);
  write_tiff_f32(st.rec.path("power_spectrum.tiff"), res.power_spectrum);
  PreviewOptions sq;
  sq.contrast = Contrast::kSqrt;
  write_png_preview(st.rec.path("autocorr.png"), st.autocorr, sq);
  st.stages.push_back({"front end", true, std::to_string(res.frames) + " frames" + of_all + ", " +
                                              std::to_string(res.subimages) + " sub-images of " +
                                              std::to_string(fo.subimage) + " px"});
  st.summary()["frontend"] = {{"frames", res.frames}, {"subimages", res.subimages}, {"subimage", fo.subimage}};
}

// An autocorrelation given as input: no simulation, no front end.
void given_autocorrelation(const ConfigSection& in, const ReconstructSetup& setup, RunState& st) {
  st.stages.push_back({"simulate", false, "the scene gives an autocorrelation"});
  st.stages.push_back({"front end", false, "the input is already an autocorrelation"});
  std::optional<cv::Rect> roi;
  if (in.has("roi")) roi = parse_roi(in.get_string("roi", ""));
  const std::string path = in.get_string("autocorr", "");
  st.autocorr = read_image(path, roi);
  require_finite(st.autocorr, path);
  if (setup.condition) check_autocorrelation_input(st.autocorr, path, setup.condition_options);
}

// The readout holds the copy of the object the glint makes, not the glint
// itself nor what lies within half a grid of it (the lags it zeroes), so it
// is scored against the truth without that window (the object without its
// glint). The copy is clean only where the object's own autocorrelation
// does not reach: an object (the truth less the glint's pixel) wider than
// that window along an axis overlaps it (holography's separation
// condition), and the readout is said not to be the object.
void score_glint_readout(const GlintReadout& g, const cv::Mat& truth, int N, nlohmann::json& gj, std::string& why) {
  if (truth.rows != N || truth.cols != N) {
    const Registration reg = register_to_truth(g.image, truth);
    gj["registered_error"] = reg.error;
    gj["scored_against"] = "the truth as given (its grid is not the readout's " + std::to_string(N) + " x " +
                           std::to_string(N) + ", so the glint's window cannot be taken out)";
    why += ", registered error " + num(reg.error) + " against the whole truth";
    return;
  }
  const int r0 = std::max(1, N / 2);
  cv::Mat rest = truth.clone();
  rest.at<double>(g.glint) = 0.0;
  cv::Mat ink;
  cv::findNonZero(rest > 0, ink);
  const cv::Rect extent = ink.empty() ? cv::Rect() : cv::boundingRect(ink);
  if (extent.width >= r0 || extent.height >= r0) {
    gj["note"] = "the glint is too close to the object for a readout: the object (" + std::to_string(extent.width) +
                 " x " + std::to_string(extent.height) + " px) is wider than half the grid (" + std::to_string(r0) +
                 " px), so its own autocorrelation overlaps the copy; holography needs the glint at least 1.5 "
                 "object widths away";
    why += "; the glint is too close to the object for a readout (summary.json)";
  }
  cv::Mat object = truth.clone();
  for (int y = 0; y < N; ++y)
    for (int x = 0; x < N; ++x)
      if (std::abs(y - g.glint.y) < r0 && std::abs(x - g.glint.x) < r0) object.at<double>(y, x) = 0.0;
  if (!(cv::sum(object)[0] > 0)) return;  // nothing of the object outside the window: nothing to score
  const Registration reg = register_to_truth(g.image, object);
  gj["registered_error"] = reg.error;
  gj["scored_against"] = "the truth without the glint's window (the lags the readout zeroes)";
  why += ", registered error " + num(reg.error) + " against the object without its glint";
}

// glint.readout: auto, true or false.
std::string glint_readout_setting(const ConfigSection& gl) {
  const std::string readout = gl.get_string("readout", "auto");
  if (readout != "auto" && readout != "true" && readout != "false") gl.fail("readout", "auto, true or false");
  return readout;
}

// Glint readout: no phase retrieval needed when the object carries a point reflector.
void glint_stage(const ConfigSection& gl, RunState& st) {
  const std::string readout = glint_readout_setting(gl);
  if (gl.has("position")) {
    const auto p = gl.get_doubles("position", 2, {});
    st.glint_pos = cv::Point(int(p[0]), int(p[1]));
  }
  const bool do_glint = readout == "true" || (readout == "auto" && st.glint_pos.has_value());
  if (!do_glint) {
    st.stages.push_back({"glint readout", false, readout == "false" ? "switched off (glint.readout: false)"
                                                                     : "no glint known in the scene (glint.position)"});
    return;
  }
  const cv::Mat ac = centered_odd_square(st.autocorr);
  const GlintReadout g = glint_readout(ac, st.glint_pos);
  write_tiff_f32(st.rec.path("glint_readout.tiff"), g.image);
  write_png_preview(st.rec.path("glint_readout.png"), g.image);
  nlohmann::json gj = {{"glint", {g.glint.x, g.glint.y}}, {"detected", g.detected}};
  std::string why = g.detected ? "glint found from the autocorrelation at (" : "glint position given at (";
  why += std::to_string(g.glint.x) + ", " + std::to_string(g.glint.y) + ")";
  if (!st.truth.empty()) score_glint_readout(g, st.truth, (ac.rows + 1) / 2, gj, why);
  st.summary()["glint_readout"] = gj;
  st.stages.push_back({"glint readout", true, why});
}

ReconstructOutcome reconstruct_stage(ReconstructSetup& setup, RunState& st) {
  ReconstructOutcome out;
  if (setup.methods.empty()) {
    st.stages.push_back({"reconstruct", false, "reconstruct.methods is empty"});
  } else {
    setup.autocorr = st.autocorr;
    setup.truth = st.truth;
    out = run_reconstruction(setup, st.rec.dir());
    std::string m;
    for (const auto& s : setup.methods) m += (m.empty() ? "" : " and ") + s;
    const std::string why = !out.conditioned            ? "reconstruct.condition: false"
                            : out.condition_report.exact ? "an exact autocorrelation: checked, kept as it is"
                                                         : "reconstruct.condition: true; each step only where the data show its defect";
    st.stages.push_back({"condition", out.conditioned, why});
    st.stages.push_back({"reconstruct", true, m + (setup.methods.size() > 1 ? ", side by side on the same input" : "")});
    st.summary()["reconstruction"] = outcome_json(out);
  }
  st.stages.push_back({"metrics", !st.truth.empty(), st.truth.empty() ? "no truth known: data errors only" : "the truth is known"});
  return out;
}

// Why the reconstructions cannot be mapped back to the object plane, or ""
// when they can: the scene must give the geometry, and simulated data must
// have passed through it.
std::string rectify_skip_reason(const Config& cfg, const ReconstructOutcome& out) {
  if (!cfg.root().has("scene")) return "no scene: section, so no geometry to map back through";
  if (out.methods.empty()) return "no reconstruction";
  if (has_simulation(cfg) && !(cfg.section("simulate").get_double("pitch", 0) > 0))
    return "the simulated object did not pass through the imaging operator (simulate.pitch: 0)";
  return "";
}

// Each reconstruction through the inverse of the imaging operator: the
// object in mm (docs/physics.md, "Rectified object").
void rectify_stage(const Config& cfg, const ReconstructOutcome& out, RunState& st) {
  const std::string skip = rectify_skip_reason(cfg, out);
  if (!skip.empty()) {
    st.stages.push_back({"rectify", false, skip});
    return;
  }
  const Scene scene = scene_from_config(cfg.section("scene"));
  std::vector<AxesPanel> panels;
  nlohmann::json j;
  std::string sizes;
  for (const auto& m : out.methods) {
    const Rectified r = rectify(scene, m.recon);
    write_tiff_f32(st.rec.path("rectified_" + m.method + ".tiff"), r.image);
    panels.push_back({m.method + " reconstruction", m.recon, 1.0, "px", "u", "v"});
    panels.push_back({m.method + " on the object plane", r.image, 1e3 * r.pitch_m, "mm"});
    j[m.method] = rectified_json(r, "rectified_" + m.method + ".tiff");
    sizes += (sizes.empty() ? "" : "; ") + m.method + " " + num(1e3 * r.extent_x_m) + " x " + num(1e3 * r.extent_y_m) + " mm";
  }
  write_axes_montage(st.rec.path("rectified.png"), panels, 200);
  if (!st.truth.empty()) {  // the truth through the same map: the extent to expect
    const Rectified t = rectify(scene, st.truth);
    j["truth_extent_mm"] = {{"x", 1e3 * t.extent_x_m}, {"y", 1e3 * t.extent_y_m}};
  }
  st.summary()["rectified"] = j;
  st.stages.push_back({"rectify", true, "the scene gives the geometry: each reconstruction mapped back to the object plane (" +
                                            sizes + ", +- dx, dy)"});
}

// report.md: which stages ran and why, the resolution, the results.
std::string report_markdown(const Config& cfg, RunState& st, const ReconstructOutcome& out) {
  std::ostringstream md;
  md << "# iic run\n\nConfig: `" << cfg.name() << "` (resolved copy: `config.yaml`).\n\n## Stages\n\n| stage | ran | why |\n|---|---|---|\n";
  for (const auto& s : st.stages) md << "| " << s.name << " | " << (s.ran ? "yes" : "no") << " | " << s.why << " |\n";
  if (st.summary().contains("resolution")) {
    const auto& j = st.summary()["resolution"];
    auto show = [&](const char* k, double scale, const char* unit) {
      return j[k].is_null() ? std::string("unresolvable") : num(j[k].get<double>() * scale) + " " + unit;
    };
    md << "\n## Predicted resolution\n\ndx = " << show("dx_m", 1e6, "um") << ", dy = " << show("dy_m", 1e6, "um")
       << "; cutoffs " << show("cutoff_x_lp_per_mm", 1, "lp/mm") << " (x), " << show("cutoff_y_lp_per_mm", 1, "lp/mm")
       << " (y).\n";
  }
  if (st.summary().contains("glint_readout")) md << "\n## Glint readout\n\n![glint readout](glint_readout.png)\n";
  if (out.methods.empty() && out.interrupted)
    md << "\n**Interrupted** in the front end: the autocorrelation is from the frames read before it.\n";
  if (out.methods.empty()) return md.str();
  md << "\n## Reconstruction\n\n| method | wall (s) | data error | registered error | registered SSIM |\n|---|---|---|---|---|\n";
  for (const auto& m : out.methods)
    md << "| " << m.method << " | " << num(m.seconds) << " | " << num(m.data_error) << " | "
       << (m.has_truth ? num(m.registration.error) : "-") << " | " << (m.has_truth ? num(m.registered_ssim) : "-") << " |\n";
  md << "\n";
  // The solvers' own one-line reports: iterations, best start, whether DIP's polish was kept.
  for (const auto& m : out.methods) md << "- " << m.report << "\n";
  md << "\n![montage](montage.png)\n\n![error against time](error_vs_time.png)\n";
  if (st.summary().contains("rectified")) {
    const auto& j = st.summary()["rectified"];
    md << "\n## On the object plane\n\nEach reconstruction mapped back through the imaging operator (exact map; a "
          "reconstruction is known up to a shift and the 180-degree twin: `iic rectify` writes both).\n\n"
          "| method | extent x (mm) | extent y (mm) | resolution dx, dy (mm) |\n|---|---|---|---|\n";
    for (const auto& m : out.methods) {
      const auto& r = j[m.method];
      md << "| " << m.method << " | " << num(r["extent_mm"]["x"].get<double>()) << " | "
         << num(r["extent_mm"]["y"].get<double>()) << " | " << num(r["resolution_mm"]["dx"].get<double>()) << ", "
         << num(r["resolution_mm"]["dy"].get<double>()) << " |\n";
    }
    if (j.contains("truth_extent_mm"))
      md << "| truth | " << num(j["truth_extent_mm"]["x"].get<double>()) << " | " << num(j["truth_extent_mm"]["y"].get<double>())
         << " | |\n";
    md << "\n![object plane](rectified.png)\n";
  }
  if (out.conditioned) {
    md << "\n## Conditioning\n\n";
    for (const auto& s : out.condition_report.steps) md << "- " << s << "\n";
    md << "\n![conditioning](condition_preview.png)\n";
  }
  if (out.interrupted) md << "\n**Interrupted**: the results are the best so far.\n";
  return md.str();
}

// Every key of the file is known (its sections: load_config), and exactly one source of data is given.
void check_run_file(const Config& cfg) {
  cfg.section("input").check_keys(key_names(input_section().keys));
  cfg.section("frontend").check_keys(key_names(frontend_section().keys));
  cfg.section("glint").check_keys(key_names(glint_section().keys));
}

// The values the stages read before any data (`iic run --check`): the
// geometry, the simulation, the front end's and the glint's settings.
// (The solvers' options were checked by reconstruct_setup_from_config.)
void check_stage_values(const Config& cfg) {
  if (cfg.root().has("scene")) scene_from_config(cfg.section("scene"));
  if (has_simulation(cfg)) simulation_from_config(cfg);
  const ConfigSection in = cfg.section("input"), fe = cfg.section("frontend"), gl = cfg.section("glint");
  if (in.has("roi")) parse_roi(in.get_string("roi", ""));
  for (const char* key : {"autocorr", "truth", "dark"})
    if (in.has(key) && !std::filesystem::exists(in.get_string(key, "")))
      throw InputError(in.where(key) + ": no such file: " + in.get_string(key, ""));
  if (fe.get_int32("subimage", 1) < 1) fe.fail("subimage", "a positive number of pixels");
  if (fe.get_int32("crop", 0) < 0) fe.fail("crop", "0 (none) or a size up to the sub-image size");
  glint_readout_setting(gl);
  gl.get_doubles("position", 2, {});
}

// The run file's keys, the solvers' sections and exactly one source of data.
ReconstructSetup checked_run_setup(const Config& cfg) {
  check_run_file(cfg);
  const ConfigSection in = cfg.section("input");
  ReconstructSetup setup = reconstruct_setup_from_config(cfg);  // validates those sections up front
  if (int(has_simulation(cfg)) + int(in.has("frames")) + int(in.has("autocorr")) != 1)
    throw InputError(cfg.name() + ": give exactly one source: a simulate: section, input.frames, or input.autocorr");
  return setup;
}

}  // namespace

void check_run_config(const Config& cfg) {
  checked_run_setup(cfg);
  check_stage_values(cfg);
}

int cmd_run(int argc, char** argv) {
  cxxopts::Options o("iic run", "The main job: a scene file describes what is known; only the stages it needs run.");
  add_common_options(o);
  o.add_options()("out", "output folder", cxxopts::value<std::string>()->default_value("runs/default"))(
      "check", "read the run file (every key, and every value that needs no data) and stop: nothing runs or is written");
  const auto r = parse(o, argc, argv);
  if (r.count("help"))
    return std::cout << o.help() << "\nsimulate.object: an image file or one of " << object_names_text() << "\n", 0;
  apply_runtime_options(r);
  // The bundled default scene: the checkout's own, from any folder.
  Config cfg = load_config(r, IIC_DEFAULT_CONFIG);
  if (r.count("check")) {
    check_run_config(cfg);
    std::cout << cfg.name() << ": ok\n";
    return 0;
  }
  threads_to_config(r, cfg);
  ReconstructSetup setup = checked_run_setup(cfg);
  const ConfigSection in = cfg.section("input");
  const bool sim = has_simulation(cfg), frames = in.has("frames");

  RunRecord rec("run", argc, argv);
  rec.open(r["out"].as<std::string>());
  RunState st(rec);
  resolution_stage(cfg, st);
  if (in.has("truth")) st.truth = read_image(in.get_string("truth", ""));
  if (sim || frames) frames_stages(cfg, st);
  else given_autocorrelation(in, setup, st);
  require_finite(st.autocorr, "autocorrelation");
  if (!st.truth.empty()) require_finite(st.truth, "truth");
  ReconstructOutcome out;
  if (interrupted()) {  // Ctrl-C in the front end: what it read so far is written; nothing after it runs
    st.stages.push_back({"reconstruct", false, "interrupted (Ctrl-C) in the front end"});
    out.interrupted = true;
  } else {
    glint_stage(cfg.section("glint"), st);
    out = reconstruct_stage(setup, st);
    rectify_stage(cfg, out, st);
  }

  write_text_atomically(rec.path("report.md"), report_markdown(cfg, st, out));
  nlohmann::json& summary = st.summary();
  summary["stages"] = nlohmann::json::array();
  for (const auto& s : st.stages) summary["stages"].push_back({{"stage", s.name}, {"ran", s.ran}, {"why", s.why}});
  summary["interrupted"] = out.interrupted;
  resolve_solver_options(cfg, setup);
  if (sim) resolve_simulation(cfg, simulation_from_config(cfg));
  rec.finish(cfg);
  for (const auto& s : st.stages) std::cout << (s.ran ? "[ran]  " : "[skip] ") << s.name << ": " << s.why << "\n";
  for (const auto& m : out.methods) std::cout << m.report << "\n";
  // The results in one line each: what a user looks for first (docs/reconstruction.md says what the errors are).
  for (const auto& m : out.methods) {
    std::cout << m.method << ": ";
    if (m.has_truth) std::cout << "registered error " << m.registration.error << " against the truth, ";
    std::cout << "data error " << m.data_error << ", " << m.seconds << " s -> " << rec.path("recon_" + m.method + ".tiff") << "\n";
  }
  std::cout << "report: " << rec.path("report.md") << " (errors: docs/reconstruction.md)\n";
  return out.interrupted ? 130 : 0;
}

}  // namespace iic::cli
