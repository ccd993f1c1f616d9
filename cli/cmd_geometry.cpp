// Subcommands of the imaging operator: resolution, map-points, predict.
#include <cmath>
#include <iomanip>
#include <iostream>
#include <sstream>

#include "cli/commands.h"
#include "cli/common.h"
#include "io/atomic_file.h"
#include "io/error.h"
#include "io/image_io.h"
#include "io/plot.h"
#include "physics/autocorr.h"
#include "physics/geometry_json.h"
#include "physics/glyphs.h"
#include "physics/imaging_operator.h"
#include "physics/predict.h"

namespace iic::cli {

namespace {

Scene scene_of(const Config& c) { return scene_from_config(c.section("scene")); }

// The unit of a swept scene key, for the plot's axis (" (m)", " (deg)", or
// nothing for a ratio).
std::string unit_of_scene_key(const std::string& key) {
  if (key.rfind("scene.pose_deg", 0) == 0) return " (deg)";
  if (key.rfind("scene.subimage_px", 0) == 0) return " (px)";
  for (const char* metres : {"scene.t", "scene.wavelength", "scene.sensor_extent", "scene.vd_extent"})
    if (key.rfind(metres, 0) == 0) return " (m)";
  return "";
}

}  // namespace

namespace {

// KEY:FROM:TO:COUNT
struct Sweep {
  std::string key;
  double from, to;
  int count;
};

Sweep parse_sweep(const std::string& s) {
  std::vector<std::string> parts;
  std::stringstream ss(s);
  std::string p;
  while (std::getline(ss, p, ':')) parts.push_back(p);
  if (parts.size() != 4) throw InputError("--sweep '" + s + "': expected KEY:FROM:TO:COUNT, e.g. scene.t.x:-1.0:0.0:41");
  Sweep w;
  w.key = parts[0];
  try {
    w.from = std::stod(parts[1]), w.to = std::stod(parts[2]), w.count = std::stoi(parts[3]);
  } catch (const std::exception&) {
    throw InputError("--sweep '" + s + "': FROM and TO must be numbers, COUNT an integer");
  }
  if (w.count < 2 || w.count > 100000) throw InputError("--sweep '" + s + "': COUNT must be in 2..100000");
  return w;
}

}  // namespace

int cmd_resolution(int argc, char** argv) {
  cxxopts::Options o("iic resolution", "Resolution dx, dy (Eqs. 11-12, Eq. 12 in its t_y form) and cutoff frequencies.");
  add_common_options(o);
  o.add_options()("json", "print exactly one JSON object")(
      "sweep", "KEY:FROM:TO:COUNT, e.g. scene.t.x:-1.0:0.0:41: writes sweep.csv and sweep.png", cxxopts::value<std::string>())(
      "out", "output folder (for --sweep)", cxxopts::value<std::string>()->default_value("."));
  const auto r = parse(o, argc, argv);
  if (r.count("help")) return std::cout << o.help(), 0;
  apply_runtime_options(r);
  const Config cfg = load_config(r);
  if (r.count("sweep")) {
    const Sweep sw = parse_sweep(r["sweep"].as<std::string>());
    RunRecord rec("resolution", argc, argv);
    rec.open(r["out"].as<std::string>());
    std::ostringstream csv;
    csv.precision(10);
    csv << "value,dx_m,dy_m,cutoff_x_lp_per_mm,cutoff_y_lp_per_mm\n";
    PlotSeries sx{"cutoff x (lp/mm)", {}, {}}, sy{"cutoff y (lp/mm)", {}, {}};
    for (int k = 0; k < sw.count; ++k) {
      const double v = sw.from + (sw.to - sw.from) * k / (sw.count - 1);
      Config c = Config::from_string(cfg.dump(), cfg.name());  // a deep copy per value
      std::ostringstream a;
      a.precision(17);
      a << sw.key << "=" << v;
      c.set(a.str());
      Scene s;
      try {
        s = scene_of(c);
      } catch (const InputError& e) {
        throw InputError("--sweep at " + sw.key + " = " + std::to_string(v) + ": " + e.what());
      }
      const Resolution res = resolution(s);
      auto num = [](double x) {
        std::ostringstream o;
        o.precision(10);
        if (std::isfinite(x)) o << x;
        return o.str();  // empty: unresolvable (infinite)
      };
      csv << v << "," << num(res.x.d_m) << "," << num(res.y.d_m) << "," << res.x.cutoff_lp_per_m / 1000 << ","
          << res.y.cutoff_lp_per_m / 1000 << "\n";
      sx.x.push_back(v), sx.y.push_back(res.x.cutoff_lp_per_m / 1000);
      sy.x.push_back(v), sy.y.push_back(res.y.cutoff_lp_per_m / 1000);
    }
    write_text_atomically(rec.path("sweep.csv"), csv.str());
    PlotOptions po;
    po.title = "cutoff frequency against " + sw.key;
    po.xlabel = sw.key + unit_of_scene_key(sw.key);
    po.ylabel = "cutoff (lp/mm)";
    write_line_plot(rec.path("sweep.png"), {sx, sy}, po);
    rec.summary()["sweep"] = {{"key", sw.key}, {"from", sw.from}, {"to", sw.to}, {"count", sw.count}};
    rec.finish(cfg);
    if (!r.count("json")) std::cout << "wrote " << rec.path("sweep.csv") << " and " << rec.path("sweep.png") << "\n";
    else std::cout << nlohmann::json({{"sweep_csv", rec.path("sweep.csv")}, {"sweep_png", rec.path("sweep.png")}}).dump() << "\n";
    return 0;
  }
  const Scene s = scene_of(cfg);
  const nlohmann::json j = resolution_json(s);
  if (r.count("json")) {
    std::cout << j.dump() << "\n";
    return 0;
  }
  auto show = [](const nlohmann::json& v, double scale, const char* unit) {
    std::ostringstream o;
    if (v.is_null()) o << "unresolvable (infinite: edge-on)";
    else o << std::setprecision(5) << v.get<double>() * scale << " " << unit;
    return o.str();
  };
  std::cout << "scene: t = [" << s.t.transpose() << "] m, |t| = " << s.t.norm() << " m, lambda = " << s.wavelength
            << " m, VD " << s.vd_extent().x() * 1e3 << " x " << s.vd_extent().y() * 1e3 << " mm\n";
  std::cout << "dx       = " << show(j["dx_m"], 1e6, "um") << "\n";
  std::cout << "dy       = " << show(j["dy_m"], 1e6, "um") << "\n";
  std::cout << "cutoff x = " << show(j["cutoff_x_lp_per_mm"], 1, "lp/mm") << "\n";
  std::cout << "cutoff y = " << show(j["cutoff_y_lp_per_mm"], 1, "lp/mm") << "\n";
  const auto& J = j["jacobian_px_per_m"];
  std::cout << "Jacobian (px per mm on the object): [[" << J[0][0].get<double>() / 1e3 << ", " << J[0][1].get<double>() / 1e3
            << "], [" << J[1][0].get<double>() / 1e3 << ", " << J[1][1].get<double>() / 1e3 << "]]\n";
  if (j.contains("note")) std::cout << "note: " << j["note"].get<std::string>() << "\n";
  return 0;
}

int cmd_map_points(int argc, char** argv) {
  cxxopts::Options o("iic map-points", "Pixel offsets (u, v) in the reconstruction of object points (metres from the object centre).");
  add_common_options(o);
  o.add_options()("points", "\"x1,y1;x2,y2;...\" in metres on the object plane", cxxopts::value<std::string>())(
      "exact", "use the exact map (Eq. 5) instead of the first-order one (Eq. 7)")("json", "print JSON");
  const auto r = parse(o, argc, argv);
  if (r.count("help")) return std::cout << o.help(), 0;
  apply_runtime_options(r);
  if (!r.count("points")) throw InputError("--points is required, e.g. --points \"0.001,0;0,0.001\"");
  const Scene s = scene_of(load_config(r));
  const bool exact = r.count("exact") > 0;
  nlohmann::json out;
  out["points"] = nlohmann::json::array();
  out["map"] = exact ? "exact" : "first-order";
  std::stringstream ss(r["points"].as<std::string>());
  std::string item;
  while (std::getline(ss, item, ';')) {
    if (item.empty()) continue;
    double x, y;
    char comma;
    std::istringstream is(item);
    if (!(is >> x >> comma >> y) || comma != ',' || !std::isfinite(x) || !std::isfinite(y))
      throw InputError("--points: '" + item + "' is not a pair x,y of numbers (metres)");
    std::string rest;
    if (is >> rest) throw InputError("--points: '" + item + "' has extra text");
    const Eigen::Vector2d uv = exact ? map_point_exact(s, x, y) : map_point_first_order(s, x, y);
    if (!uv.allFinite())
      throw InputError("--points: '" + item + "' has no finite place in the reconstruction (too far from the object centre)");
    out["points"].push_back({{"x", x}, {"y", y}, {"u", uv.x()}, {"v", uv.y()}});
  }
  if (out["points"].empty()) throw InputError("--points: no points given");
  if (r.count("json")) {
    std::cout << out.dump() << "\n";
    return 0;
  }
  std::cout << "x (m)          y (m)          u (px)       v (px)    [" << out["map"].get<std::string>() << "]\n";
  for (const auto& p : out["points"])
    std::cout << std::setw(14) << p["x"].get<double>() << " " << std::setw(14) << p["y"].get<double>() << " " << std::setw(12)
              << p["u"].get<double>() << " " << std::setw(12) << p["v"].get<double>() << "\n";
  return 0;
}

int cmd_predict(int argc, char** argv) {
  cxxopts::Options o("iic predict", "The predicted image of an albedo in the reconstruction, and its autocorrelation.");
  add_common_options(o);
  o.add_options()("albedo", "albedo image (object plane), or glyph:NAME (e.g. glyph:N-glint)", cxxopts::value<std::string>())(
      "albedo-size", "pixels of a glyph albedo", cxxopts::value<int>()->default_value("64"))(
      "pitch", "albedo pixel pitch in metres (DMD: 13.68e-6)", cxxopts::value<double>())(
      "roi", "x,y,w,h of the albedo image to use", cxxopts::value<std::string>())(
      "exact", "exact map (Eq. 5) instead of first-order")("grid", "output grid size (0: automatic)",
                                                            cxxopts::value<int>()->default_value("0"))(
      "out", "output folder", cxxopts::value<std::string>());
  const auto r = parse(o, argc, argv);
  if (r.count("help")) return std::cout << o.help(), 0;
  apply_runtime_options(r);
  if (!r.count("albedo") || !r.count("pitch") || !r.count("out"))
    throw InputError("--albedo, --pitch and --out are required");
  const Config cfg = load_config(r);
  const Scene s = scene_of(cfg);
  const std::string src = r["albedo"].as<std::string>();
  cv::Mat albedo = src.rfind("glyph:", 0) == 0 ? render_glyph(src.substr(6), r["albedo-size"].as<int>())
                                               : read_image(src, roi_option(r));
  require_finite(albedo, src);
  double amin;
  cv::minMaxLoc(albedo, &amin, nullptr);
  if (amin < 0) throw InputError(src + ": albedo must be >= 0");
  PredictOptions po;
  po.exact = r.count("exact") > 0;
  po.grid = r["grid"].as<int>();
  const Prediction p = predict_image(s, albedo, r["pitch"].as<double>(), po);
  for (const auto& w : p.warnings) std::cerr << "iic predict: warning: " << w << "\n";
  RunRecord rec("predict", argc, argv);
  rec.open(r["out"].as<std::string>());
  const cv::Mat ac = autocorrelation(p.image);
  write_tiff_f32(rec.path("predicted.tiff"), p.image);
  write_tiff_f32(rec.path("predicted_autocorr.tiff"), ac);
  write_png_preview(rec.path("predicted.png"), p.image);
  PreviewOptions sq;
  sq.contrast = Contrast::kSqrt;
  write_png_preview(rec.path("predicted_autocorr.png"), ac, sq);
  rec.summary()["extent_px"] = {{"u", p.extent_u_px}, {"v", p.extent_v_px}};
  rec.summary()["grid"] = p.image.cols;
  rec.summary()["map"] = po.exact ? "exact" : "first-order";
  rec.summary()["albedo"] = src;
  rec.summary()["pitch_m"] = r["pitch"].as<double>();
  rec.summary()["warnings"] = p.warnings;
  rec.summary()["resolution"] = resolution_json(s);
  rec.finish(cfg);
  std::cout << "object extent in the reconstruction: " << p.extent_u_px << " px (u) x " << p.extent_v_px << " px (v); wrote "
            << rec.dir() << "/predicted.tiff\n";
  return 0;
}

}  // namespace iic::cli
