// `import iic`: the same libraries as the `iic` executable, with numpy arrays
// in and out. Options are keyword dicts named like the config file's
// sections (dip={...}, hio={...}, condition={...}) and read by the same
// functions as the config files, so names, defaults and error messages are
// one source; an InputError becomes a ValueError naming the key.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cstdio>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <yaml-cpp/yaml.h>

#include "io/config.h"
#include "io/error.h"
#include "io/image_io.h"
#include "io/interrupt.h"
#include "physics/autocorr.h"
#include "physics/condition.h"
#include "physics/frontend.h"
#include "physics/geometry_json.h"
#include "physics/glyphs.h"
#include "physics/imaging_operator.h"
#include "physics/predict.h"
#include "physics/scene.h"
#include "physics/simulator.h"
#include "recon/metrics.h"
#include "recon/pipeline.h"

namespace py = pybind11;
using namespace iic;

namespace {

// ---- arrays ---------------------------------------------------------------

using DoubleArray = py::array_t<double, py::array::c_style | py::array::forcecast>;

// A 2-D float64 array as a CV_64FC1 view of its memory (no copy; the array
// must outlive the view). forcecast converts other dtypes and layouts first.
cv::Mat as_mat(const DoubleArray& a, const char* what) {
  if (a.ndim() != 2) throw InputError(std::string(what) + ": expected a 2-D array, got " + std::to_string(a.ndim()) + "-D");
  return cv::Mat(int(a.shape(0)), int(a.shape(1)), CV_64FC1, const_cast<double*>(a.data()));
}

// A cv::Mat as a numpy array that owns it (no copy: the capsule keeps the
// Mat's buffer alive). One channel, any depth the library produces.
py::array to_numpy(const cv::Mat& m_in) {
  if (m_in.empty()) return py::array_t<double>(std::vector<py::ssize_t>{0, 0});
  cv::Mat* m = new cv::Mat(m_in.isContinuous() ? m_in : m_in.clone());
  py::capsule owner(m, [](void* p) { delete static_cast<cv::Mat*>(p); });
  const std::vector<py::ssize_t> shape{m->rows, m->cols};
  switch (m->depth()) {
    case CV_32F: return py::array_t<float>(shape, {m->step[0], m->step[1]}, m->ptr<float>(), owner);
    case CV_64F: return py::array_t<double>(shape, {m->step[0], m->step[1]}, m->ptr<double>(), owner);
    default: {
      cv::Mat d;
      m->convertTo(d, CV_64F);
      delete m;
      return to_numpy(d);
    }
  }
}

// ---- options --------------------------------------------------------------

YAML::Node to_yaml(const py::handle& v, const std::string& where) {
  if (py::isinstance<py::bool_>(v)) return YAML::Node(v.cast<bool>() ? "true" : "false");
  if (py::isinstance<py::int_>(v)) return YAML::Node(std::to_string(v.cast<long long>()));
  if (py::isinstance<py::float_>(v)) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.17g", v.cast<double>());
    return YAML::Node(std::string(buf));
  }
  if (py::isinstance<py::str>(v)) return YAML::Node(v.cast<std::string>());
  if (py::isinstance<py::dict>(v)) {
    YAML::Node n(YAML::NodeType::Map);
    for (auto kv : v.cast<py::dict>()) {
      const std::string key = py::str(kv.first);
      n[key] = to_yaml(kv.second, where + "." + key);
    }
    return n;
  }
  if (py::isinstance<py::list>(v) || py::isinstance<py::tuple>(v)) {
    YAML::Node n(YAML::NodeType::Sequence);
    for (auto e : v) n.push_back(to_yaml(e, where));
    return n;
  }
  throw InputError(where + ": expected a number, a string, a bool, a list or a dict, got " +
                   std::string(py::str(v.get_type().attr("__name__"))));
}

// Keyword dicts as a config (section name -> dict); None and absent sections are left out.
Config config_of(const std::vector<std::pair<std::string, py::object>>& sections) {
  YAML::Node root(YAML::NodeType::Map);
  for (const auto& [name, value] : sections) {
    if (value.is_none()) continue;
    if (!py::isinstance<py::dict>(value)) throw InputError(name + ": expected a dict of " + name + " options");
    root[name] = to_yaml(value, name);
  }
  return Config::from_node(root, "keyword options");
}

py::object json_to_py(const nlohmann::json& j) { return py::module_::import("json").attr("loads")(j.dump()); }

// ---- interruption ---------------------------------------------------------

// Raised on Ctrl-C during a long call; `.result` holds what the call kept
// (the best result so far, as the CLI writes it).
PyObject* g_interrupted_type = nullptr;

[[noreturn]] void raise_interrupted(const py::object& result) {
  py::object type = py::reinterpret_borrow<py::object>(g_interrupted_type);
  py::object err = type("interrupted: the result kept so far is in .result");
  err.attr("result") = result;
  PyErr_SetObject(g_interrupted_type, err.ptr());
  throw py::error_already_set();
}

// ---- the front end --------------------------------------------------------

// The frames of an array (frames, rows, cols) as views of its memory. Read
// with the GIL held; the views are then used with it released.
struct FrameViews {
  char* base = nullptr;
  py::ssize_t count = 0, stride = 0;
  int rows = 0, cols = 0, type = -1;
  size_t row_step = 0;
  cv::Mat frame(py::ssize_t i) const { return cv::Mat(rows, cols, type, base + i * stride, row_step); }
};

FrameViews frame_views(const py::array& a) {
  const py::buffer_info b = a.request();
  const std::string f = py::str(a.dtype());
  FrameViews v;
  if (f == "uint8") v.type = CV_8UC1;
  else if (f == "uint16") v.type = CV_16UC1;
  else if (f == "int16") v.type = CV_16SC1;
  else if (f == "float32") v.type = CV_32FC1;
  else if (f == "float64") v.type = CV_64FC1;
  if (v.type < 0) throw InputError("frames: dtype " + f + " (expected uint8, uint16, int16, float32 or float64)");
  if (b.strides[2] != py::ssize_t(b.itemsize) || b.strides[1] < b.shape[2] * b.itemsize)
    throw InputError("frames: each frame's rows must be contiguous (numpy.ascontiguousarray)");
  v.base = static_cast<char*>(b.ptr), v.count = b.shape[0], v.stride = b.strides[0];
  v.rows = int(b.shape[1]), v.cols = int(b.shape[2]), v.row_step = size_t(b.strides[1]);
  return v;
}

// `crop` > 0: the centred crop x crop lags, as `iic autocorr --crop`.
py::dict estimate_result(FrontEndResult r, int crop) {
  if (crop > 0) {
    r.autocorr = crop_center(r.autocorr, crop, crop);
    r.power_spectrum = crop_center(r.power_spectrum, crop, crop);
  }
  py::dict d;
  d["autocorr"] = to_numpy(r.autocorr);
  d["power_spectrum"] = to_numpy(r.power_spectrum);
  d["frames"] = r.frames;
  d["subimages"] = r.subimages;
  d["tiles"] = py::make_tuple(r.tiles_x, r.tiles_y);
  return d;
}

py::dict py_autocorrelation(const py::object& frames, int subimage, int crop, const py::object& dark, int threads,
                         const std::string& fft_plan) {
  if (crop < 0 || crop > subimage) throw InputError("crop: must be in 0.." + std::to_string(subimage));
  FrontEndOptions fo;
  fo.subimage = subimage, fo.threads = threads, fo.fft_plan = fft_plan;
  if (!dark.is_none()) fo.dark = as_mat(dark.cast<DoubleArray>(), "dark").clone();
  FrontEndResult r;
  if (py::isinstance<py::array>(frames)) {
    py::array a = frames.cast<py::array>();
    if (a.ndim() == 2) a = a.attr("reshape")(py::make_tuple(1, a.shape(0), a.shape(1)));
    if (a.ndim() != 3) throw InputError("frames: expected an array of shape (frames, rows, cols)");
    if (a.shape(0) == 0) throw InputError("frames: no frames");
    require_frame_fits(fo, cv::Size(int(a.shape(2)), int(a.shape(1))), "frames[0]");
    const FrameViews views = frame_views(a);
    ScopedInterruptHandler sigint;
    {
      py::gil_scoped_release unlocked;
      FrontEnd fe(fo);
      for (py::ssize_t i = 0; i < views.count && (i == 0 || !interrupted()); ++i) {
        const std::string what = "frames[" + std::to_string(i) + "]";
        const cv::Mat f = views.frame(i);
        require_finite(f, what);
        fe.add_frame(f, what);
      }
      r = fe.finish();
    }
    if (interrupted()) raise_interrupted(estimate_result(r, crop));
    return estimate_result(r, crop);
  }
  const std::vector<std::string> paths = frames.cast<std::vector<std::string>>();
  if (paths.empty()) throw InputError("frames: no paths given");
  ScopedInterruptHandler sigint;
  {
    py::gil_scoped_release unlocked;
    FrameSource src(paths);
    require_frame_fits(fo, src.frame_size(0), src.name(0));
    FrontEnd fe(fo);
    fe.add_frames(src.size(), frame_rows(src));
    r = fe.finish();
  }
  if (interrupted()) raise_interrupted(estimate_result(r, crop));
  return estimate_result(r, crop);
}

// ---- conditioning and reconstruction --------------------------------------

void check_input(const cv::Mat& a, const ConditionOptions& opt) {
  require_autocorrelation(a, "autocorr", opt, "condition={'check_input': False} uses it anyway");
}

py::tuple py_condition(const DoubleArray& ac, const py::object& options) {
  const cv::Mat a = as_mat(ac, "autocorr");
  require_finite(a, "autocorr");
  const ConditionOptions opt = condition_options_from_config(config_of({{"condition", options}}).section("condition"));
  check_input(a, opt);
  Conditioned c;
  {
    py::gil_scoped_release unlocked;
    c = condition_autocorr(a, opt);
  }
  return py::make_tuple(to_numpy(c.autocorr), to_numpy(c.mask), json_to_py(condition_report_json(c.report)));
}

py::dict trace_of(const std::vector<IterationRecord>& records) {
  const size_t n = records.size();
  py::array_t<long> iter(n), run(n);
  py::array_t<double> seconds(n), loss(n), data_error(n), image_error(n), holdout_error(n);
  for (size_t i = 0; i < n; ++i) {
    const IterationRecord& r = records[i];
    iter.mutable_at(i) = r.iter, run.mutable_at(i) = r.start, seconds.mutable_at(i) = r.seconds;
    loss.mutable_at(i) = r.loss, data_error.mutable_at(i) = r.data_error;
    image_error.mutable_at(i) = r.image_error, holdout_error.mutable_at(i) = r.holdout_error;
  }
  py::dict d;
  d["iter"] = iter, d["run"] = run, d["seconds"] = seconds, d["loss"] = loss, d["data_error"] = data_error;
  d["image_error"] = image_error, d["holdout_error"] = holdout_error;
  return d;
}

py::dict outcome_to_py(const ReconstructOutcome& o) {
  py::dict d, methods;
  d["input"] = to_numpy(o.input);
  d["mask"] = to_numpy(o.mask);
  for (const MethodOutcome& m : o.methods) {
    py::dict md;
    md["image"] = to_numpy(m.recon);
    md["trace"] = trace_of(m.records);
    md["aligned"] = m.has_truth ? py::object(to_numpy(m.registration.aligned)) : py::object(py::none());
    methods[py::str(m.method)] = md;
  }
  d["methods"] = methods;
  d["summary"] = json_to_py(outcome_json(o));
  d["interrupted"] = o.interrupted;
  return d;
}

std::vector<std::string> methods_of(const std::string& method) {
  if (method == "both") return {"hio", "dip"};
  if (method == "hio" || method == "dip" || method == "auto") return {method};
  throw InputError("method: expected hio, dip, both or auto, got '" + method + "'");
}

py::dict py_reconstruct(const DoubleArray& ac, const std::string& method, const py::object& condition,
                     const py::object& dip, const py::object& hio, const py::object& truth, const py::object& seed,
                     const py::object& threads) {
  const cv::Mat a = as_mat(ac, "autocorr");
  require_finite(a, "autocorr");
  const bool conditioned = !(py::isinstance<py::bool_>(condition) && !condition.cast<bool>());
  const py::object condition_options = py::isinstance<py::bool_>(condition) ? py::object(py::none()) : condition;
  Config cfg = config_of({{"condition", condition_options}, {"dip", dip}, {"hio", hio}});
  // As the CLI's --seed and --threads: both methods.
  if (!seed.is_none()) {
    const long s = seed.cast<long>();
    cfg.set("dip.seed=" + std::to_string(s)), cfg.set("hio.seed=" + std::to_string(s));
  }
  if (!threads.is_none()) {
    const int t = threads.cast<int>();
    cfg.set("dip.threads=" + std::to_string(t)), cfg.set("hio.threads=" + std::to_string(t));
  }
  ReconstructSetup setup = solver_setup_from_config(cfg);
  setup.methods = methods_of(method);
  setup.condition = conditioned;
  setup.autocorr = a;
  if (!truth.is_none()) setup.truth = as_mat(truth.cast<DoubleArray>(), "truth").clone();
  if (setup.condition) check_input(a, setup.condition_options);
  ReconstructOutcome out;
  ScopedInterruptHandler sigint;
  {
    py::gil_scoped_release unlocked;
    out = run_reconstruction(setup, "");
  }
  py::dict result = outcome_to_py(out);
  if (out.interrupted) raise_interrupted(result);
  return result;
}

// ---- the imaging operator and metrics -------------------------------------

// A scene as a dict of the scene: keys, or a path to a scene file.
Scene scene_of(const py::object& scene) {
  if (py::isinstance<py::str>(scene)) return scene_from_config(Config::load(scene.cast<std::string>()).section("scene"));
  return scene_from_config(config_of({{"scene", scene}}).section("scene"));
}

py::array py_map_points(const py::object& scene, const DoubleArray& points, bool first_order) {
  if (points.ndim() != 2 || points.shape(1) != 2) throw InputError("points: expected an array of shape (n, 2) (x, y in metres)");
  const Scene s = scene_of(scene);
  py::array_t<double> out(std::vector<py::ssize_t>{points.shape(0), 2});
  for (py::ssize_t i = 0; i < points.shape(0); ++i) {
    const double x = points.at(i, 0), y = points.at(i, 1);
    const Eigen::Vector2d uv = first_order ? map_point_first_order(s, x, y) : map_point_exact(s, x, y);
    out.mutable_at(i, 0) = uv.x(), out.mutable_at(i, 1) = uv.y();
  }
  return out;
}

py::dict py_predict(const py::object& scene, const DoubleArray& albedo, double pitch, bool exact, int grid) {
  if (!(pitch > 0)) throw InputError("pitch: expected a pitch > 0 (metres per albedo pixel)");
  PredictOptions po;
  po.exact = exact, po.grid = grid;
  const cv::Mat a = as_mat(albedo, "albedo");
  require_finite(a, "albedo");
  const Prediction p = predict_image(scene_of(scene), a, pitch, po);
  py::dict d;
  d["image"] = to_numpy(p.image);
  d["extent_px"] = py::make_tuple(p.extent_u_px, p.extent_v_px);
  d["warnings"] = p.warnings;
  return d;
}

py::dict py_register_images(const DoubleArray& recon, const DoubleArray& truth) {
  const cv::Mat r = as_mat(recon, "recon"), t = as_mat(truth, "truth");
  require_finite(r, "recon"), require_finite(t, "truth");
  const Registration reg = register_to_truth(r, t);
  py::dict d;
  d["error"] = reg.error;
  d["ssim"] = registered_ssim(reg, t);
  d["aligned"] = to_numpy(reg.aligned);
  d["twin"] = reg.twin;
  d["shift"] = py::make_tuple(reg.shift_rows, reg.shift_cols);
  d["scale"] = reg.scale;
  return d;
}

py::array py_simulate(const DoubleArray& object, int subimage, std::pair<int, int> tiles, int frames, double photons,
                   double read_noise, int bit_depth, uint64_t seed) {
  SimulatorOptions o;
  o.subimage = subimage, o.tiles_x = tiles.first, o.tiles_y = tiles.second, o.frames = frames;
  o.photons = photons, o.read_noise = read_noise, o.bit_depth = bit_depth, o.seed = seed;
  o.validate();
  const cv::Mat obj = as_mat(object, "object").clone();
  require_finite(obj, "object");
  const cv::Size fs = o.frame_size();
  py::array_t<double> out(std::vector<py::ssize_t>{frames, fs.height, fs.width});
  double* base = out.mutable_data();
  int made = 0;
  {
    ScopedInterruptHandler sigint;
    py::gil_scoped_release unlocked;
    made = simulate_frames(obj, o, [&](int i, const cv::Mat& f) {
      f.copyTo(cv::Mat(fs.height, fs.width, CV_64FC1, base + size_t(i) * size_t(fs.area())));
    });
  }
  if (made < frames) return out[py::slice(0, made, 1)];
  return out;
}

}  // namespace

PYBIND11_MODULE(iic, m) {
  m.doc() = "Indirect imaging correlography: the speckle front end, conditioning, HIO and the self-supervised "
            "reconstruction, the imaging operator (the same libraries as the iic command line tool).";
  m.attr("__version__") = IIC_VERSION;
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const InputError& e) {
      PyErr_SetString(PyExc_ValueError, e.what());
    }
  });
  g_interrupted_type = PyErr_NewExceptionWithDoc(
      "iic.Interrupted", "Ctrl-C during a long call; .result holds what the call kept (its best result so far).",
      PyExc_KeyboardInterrupt, nullptr);
  m.attr("Interrupted") = py::reinterpret_borrow<py::object>(g_interrupted_type);

  m.def(
      "read_image",
      [](const std::string& path, const py::object& roi) {
        std::optional<cv::Rect> r;
        if (!roi.is_none()) {
          const auto v = roi.cast<std::vector<int>>();
          if (v.size() != 4) throw InputError("roi: expected (x, y, width, height)");
          r = cv::Rect(v[0], v[1], v[2], v[3]);
        }
        return to_numpy(read_image(path, r));
      },
      py::arg("path"), py::arg("roi") = py::none(),
      "An image file (TIFF, PNG, ...) as float64, one channel, as `iic reconstruct --autocorr` reads it.");
  m.def(
      "glyph", [](const std::string& name, int size, double fill) { return to_numpy(render_glyph(name, size, fill)); },
      py::arg("name"), py::arg("size") = 64, py::arg("fill") = 0.7,
        "A test object: a glyph of one of iic.glyph_names() drawn with strokes, values 0..1.");
  m.def("glyph_names", &glyph_names);
  m.def("simulate", &py_simulate, py::arg("object"), py::arg("subimage") = SimulatorOptions{}.subimage,
        py::arg("tiles") = std::make_pair(SimulatorOptions{}.tiles_x, SimulatorOptions{}.tiles_y),
        py::arg("frames") = SimulatorOptions{}.frames, py::arg("photons") = SimulatorOptions{}.photons,
        py::arg("read_noise") = SimulatorOptions{}.read_noise, py::arg("bit_depth") = SimulatorOptions{}.bit_depth,
        py::arg("seed") = SimulatorOptions{}.seed,
        "Speckle camera frames of a known object (the simulate: section's keys): an array (frames, rows, cols).");
  m.def("autocorrelation", &py_autocorrelation, py::arg("frames"), py::arg("subimage") = FrontEndOptions{}.subimage,
        py::arg("crop") = 0, py::arg("dark") = py::none(), py::arg("threads") = 0, py::arg("fft_plan") = std::string("estimate"),
        "The front end: frames (an array (frames, rows, cols) or a list of image / stack paths) -> a dict of the "
        "autocorrelation and power-spectrum estimates, centred (crop > 0: the centred crop x crop lags, as "
        "`iic autocorr --crop`).");
  m.def("condition", &py_condition, py::arg("autocorr"), py::arg("options") = py::none(),
        "Conditioning (the condition: keys as a dict) -> (conditioned, mask, report).");
  m.def("reconstruct", &py_reconstruct, py::arg("autocorr"), py::arg("method") = "hio", py::arg("condition") = true,
        py::arg("dip") = py::none(), py::arg("hio") = py::none(), py::arg("truth") = py::none(),
        py::arg("seed") = py::none(), py::arg("threads") = py::none(),
        "Phase retrieval as `iic reconstruct`: method hio, dip, both or auto; condition True, False or a dict of "
        "condition: keys; dip / hio: dicts of their config keys. Returns input, mask, methods {name: {image, "
        "trace, aligned}} and the summary (summary.json's reconstruction part).");
  m.def("resolution", [](const py::object& scene) { return json_to_py(resolution_json(scene_of(scene))); },
        py::arg("scene") = py::dict(), "dx, dy (m), cutoffs and the Jacobian for a scene (the scene: keys as a dict).");
  m.def("map_points", &py_map_points, py::arg("scene"), py::arg("points"), py::arg("first_order") = false,
        "Object-plane points (n, 2) in metres -> reconstruction pixels (u, v) relative to the reference point.");
  m.def("predict", &py_predict, py::arg("scene"), py::arg("albedo"), py::arg("pitch"), py::arg("exact") = false,
        py::arg("grid") = 0, "The predicted (foreshortened) image of an albedo of `pitch` metres per pixel.");
  m.def("register", &py_register_images, py::arg("recon"), py::arg("truth"),
        "Registered error and SSIM (shift, 180-degree twin and scale fitted) and the aligned reconstruction.");
}
