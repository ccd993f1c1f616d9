// iic rectify: a reconstruction mapped back through the imaging operator to
// the object plane, in millimetres.
#include <cmath>
#include <iostream>
#include <sstream>

#include "cli/commands.h"
#include "cli/common.h"
#include "physics/geometry_json.h"
#include "io/atomic_file.h"
#include "io/error.h"
#include "io/image_io.h"
#include "io/plot.h"
#include "physics/autocorr.h"
#include "physics/rectify.h"
#include "recon/metrics.h"

namespace iic::cli {

namespace {

void print_extent(const Rectified& r, const std::string& dir) {
  const double mm = 1e3;
  for (const auto& n : r.notes) std::cout << "note: " << n << "\n";
  std::cout << "object extent " << mm * r.extent_x_m << " mm (x) x " << mm * r.extent_y_m
            << " mm (y), each +- one resolution cell (dx " << mm * r.dx_m << " mm, dy " << mm * r.dy_m << " mm); pitch "
            << mm * r.pitch_m << " mm; " << 100 * r.outside_fraction << " % of the object plane outside the reconstruction; wrote "
            << dir << "/rectified.tiff\n";
}

// --align: registered onto a prediction (shift and twin fitted), the
// reconstruction has the object's reference point where predict_image puts
// it, the grid's centre, and its twin is resolved: one rectified image.
int rectify_aligned(const cxxopts::ParseResult& r, const Config& cfg, const Scene& scene, const cv::Mat& recon,
                    const std::string& path, RectifyOptions opt, int argc, char** argv) {
  const std::string pred_path = r["align"].as<std::string>();
  const cv::Mat pred = read_image(pred_path);
  require_finite(pred, pred_path);
  const Registration reg = register_to_truth(recon, pred);
  opt.reference_px = {double(pred.cols / 2), double(pred.rows / 2)};
  opt.corner_reference = r.count("odd-albedo") == 0;
  const Rectified out = rectify(scene, reg.aligned, opt);
  RunRecord rec("rectify", argc, argv);
  rec.open(r["out"].as<std::string>());
  write_tiff_f32(rec.path("rectified.tiff"), out.image);
  write_axes_montage(rec.path("rectified.png"), {{"registered onto the prediction", reg.aligned, 1.0, "px", "u", "v"},
                                                 {"rectified", out.image, 1e3 * out.pitch_m, "mm"}});
  rec.summary()["input"] = path;
  rec.summary()["aligned_to"] = pred_path;
  rec.summary()["registration"] = {{"error", reg.error}, {"twin", reg.twin}, {"shift_rows", reg.shift_rows},
                                   {"shift_cols", reg.shift_cols}};
  rec.summary()["map"] = opt.exact ? "exact" : "first-order";
  rec.summary()["rectified"] = rectified_json(out, "rectified.tiff");
  rec.summary()["resolution_mm"] = {{"dx", 1e3 * out.dx_m}, {"dy", 1e3 * out.dy_m}};
  rec.summary()["resolution"] = resolution_json(scene);
  rec.finish(cfg);
  std::cout << "registered onto " << pred_path << " (error " << reg.error << (reg.twin ? ", the 180-degree twin" : "")
            << ")\n";
  print_extent(out, rec.dir());
  return 0;
}

// --glint X,Y: the glint's object-plane position in metres.
cv::Point2d glint_option(const std::string& text) {
  std::istringstream in(text);
  double x = 0, y = 0;
  char comma = 0;
  if (!(in >> x >> comma >> y) || comma != ',' || !(in >> std::ws).eof() || !std::isfinite(x) || !std::isfinite(y))
    throw InputError("--glint '" + text + "': expected X,Y in metres on the object plane (from its reference point)");
  return {x, y};
}

}  // namespace

int cmd_rectify(int argc, char** argv) {
  cxxopts::Options o("iic rectify", "A reconstruction mapped back through the imaging operator to the object plane (mm).");
  add_common_options(o);
  o.add_options()("recon", "reconstruction image (TIFF/PNG), e.g. recon_dip.tiff", cxxopts::value<std::string>())(
      "pitch", "metres per object-plane pixel (default: the finest the reconstruction supports)", cxxopts::value<double>())(
      "first-order", "the first-order map (the Jacobian, Eq. 7) instead of the exact one (Eq. 5)")(
      "align", "a prediction (iic predict's predicted.tiff): the reconstruction registered onto it first (shift and "
               "twin resolved), its reference point the prediction's", cxxopts::value<std::string>())(
      "glint", "X,Y: a glint (point reflector) at this object-plane position (metres from the reference point); "
               "the reconstruction's brightest pixel is its image, which fixes the shift", cxxopts::value<std::string>())(
      "odd-albedo", "with --align: the albedo predicted had an odd pixel count (its centre a pixel centre, not a corner)")(
      "out", "output folder", cxxopts::value<std::string>());
  const auto r = parse(o, argc, argv);
  if (r.count("help")) return std::cout << o.help(), 0;
  apply_runtime_options(r);
  if (!r.count("config") || !r.count("recon") || !r.count("out"))
    throw InputError("--config (a scene), --recon and --out are required");
  const Config cfg = load_config(r);
  const Scene scene = scene_from_config(cfg.section("scene"));
  const std::string path = r["recon"].as<std::string>();
  const cv::Mat recon = read_image(path);
  require_finite(recon, path);
  RectifyOptions opt;
  opt.exact = r.count("first-order") == 0;
  if (r.count("pitch")) {
    opt.pitch_m = r["pitch"].as<double>();
    if (!(opt.pitch_m > 0)) throw InputError("--pitch " + std::to_string(opt.pitch_m) + ": expected metres per pixel > 0");
  }
  if (r.count("align") && r.count("glint")) throw InputError("--align and --glint: give one (each fixes the shift)");
  if (r.count("align")) return rectify_aligned(r, cfg, scene, recon, path, opt, argc, argv);
  if (r.count("glint")) opt.glint_m = glint_option(r["glint"].as<std::string>());
  // A reconstruction is known up to a shift and the 180-degree twin: both
  // are rectified, about the reconstruction's centroid (or its glint).
  const Rectified as_given = rectify(scene, recon, opt);
  const Rectified twin = rectify(scene, rotate180(recon), opt);
  RunRecord rec("rectify", argc, argv);
  rec.open(r["out"].as<std::string>());
  write_tiff_f32(rec.path("rectified.tiff"), as_given.image);
  write_tiff_f32(rec.path("rectified_twin.tiff"), twin.image);
  const double mm = 1e3;
  write_axes_montage(rec.path("rectified.png"),
                     {{"reconstruction (as given)", recon, 1.0, "px", "u", "v"},
                      {"rectified", as_given.image, mm * as_given.pitch_m, "mm"},
                      {"rectified 180-degree twin", twin.image, mm * twin.pitch_m, "mm"}});
  rec.summary()["input"] = path;
  rec.summary()["map"] = opt.exact ? "exact" : "first-order";
  rec.summary()["reference"] = opt.glint_m ? "glint" : "centroid";
  rec.summary()["rectified"] = rectified_json(as_given, "rectified.tiff");
  rec.summary()["twin"] = rectified_json(twin, "rectified_twin.tiff");
  rec.summary()["twin_note"] = "rectified_twin.tiff is the reconstruction turned by 180 degrees, then rectified: phase "
                               "retrieval cannot tell the object from this twin";
  rec.summary()["resolution_mm"] = {{"dx", mm * as_given.dx_m}, {"dy", mm * as_given.dy_m}};
  rec.summary()["resolution"] = resolution_json(scene);
  rec.finish(cfg);
  print_extent(as_given, rec.dir());
  return 0;
}

}  // namespace iic::cli
