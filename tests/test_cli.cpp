// The `iic` executable as a user meets it: exit codes, outputs, stiff and
// extreme cases (each with its expected behaviour), Ctrl-C.
#include <gtest/gtest.h>

#include <algorithm>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <thread>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "io/image_io.h"
#include "physics/autocorr.h"
#include "physics/glyphs.h"
#include "recon/dip.h"
#include "test_util.h"

using namespace iic;
using iic::test::TempDir;
namespace fs = std::filesystem;

namespace {

using Result = iic::test::CommandResult;

// Runs `iic ARGS` with stderr folded into the output.
Result iic_raw(const std::string& args) { return iic::test::run_iic(args); }

// The same with --quiet (every subcommand takes it).
Result iic_cmd(const std::string& args) { return iic_raw(args + " --quiet"); }

nlohmann::json read_json(const std::string& path) { return nlohmann::json::parse(iic::test::read_file(path)); }

std::string scene_file(const TempDir& d, const std::string& body) {
  const std::string p = d / ("scene" + std::to_string(std::hash<std::string>{}(body)) + ".yaml");
  iic::test::write_file(p, body);
  return p;
}

const char* kScene =
    "scene:\n  wavelength: 532e-9\n  pupil_magnification: 0.11588\n  sensor_extent: [8.3065e-4, 8.3065e-4]\n"
    "  t: [-0.78, 0, 0.86]\n  pose_deg: [-27.9, 0, 0]\n";

bool all_finite_tiff(const std::string& path) { return cv::checkRange(read_image(path)); }

}  // namespace

TEST(Cli, UsageErrorsExitTwoWithOneClearLine) {
  EXPECT_EQ(iic_raw("").code, 2);
  const Result u = iic_raw("frobnicate");
  EXPECT_EQ(u.code, 2);
  EXPECT_NE(u.out.find("unknown subcommand 'frobnicate'"), std::string::npos);
  const Result m = iic_cmd("reconstruct --out /tmp/x");
  EXPECT_EQ(m.code, 2);
  EXPECT_NE(m.out.find("--autocorr is required"), std::string::npos) << m.out;
  EXPECT_EQ(iic_cmd("resolution --no-such-flag").code, 2);
  const Result cond = iic_cmd("reconstruct --autocorr x.tiff --condition lines --out /tmp/iic-never-written");
  EXPECT_EQ(cond.code, 2);
  EXPECT_NE(cond.out.find("--condition 'lines': expected KEY=VALUE"), std::string::npos) << cond.out;
  // A value of the wrong type names its option, as "--iters abc" and "--iters=abc".
  for (const char* bad : {"reconstruct --iters abc", "reconstruct --iters=abc"}) {
    const Result t = iic_cmd(bad);
    EXPECT_EQ(t.code, 2) << bad;
    EXPECT_NE(t.out.find("--iters: "), std::string::npos) << bad << ": " << t.out;
  }
}

TEST(Cli, VersionAndHelp) {
  const Result v = iic_raw("--version");
  EXPECT_EQ(v.code, 0);
  EXPECT_NE(v.out.find("LibTorch"), std::string::npos);
  EXPECT_NE(v.out.find("FFTW"), std::string::npos);
  EXPECT_NE(v.out.find("threads"), std::string::npos);
  EXPECT_EQ(iic_raw("--help").code, 0);
  EXPECT_EQ(iic_cmd("reconstruct --help").code, 0);
  // iic net describes the network the reconstruction runs (its output, 1,945,281 parameters at 64).
  const Result net = iic_raw("net --size 64");
  EXPECT_NE(net.out.find("(" + iic::DipOptions{}.output + ")"), std::string::npos) << net.out;
  EXPECT_NE(net.out.find("1945281"), std::string::npos) << net.out;
  // Options given by position are listed too.
  EXPECT_NE(iic_raw("autocorr --help").out.find("--frames"), std::string::npos);
  EXPECT_NE(iic_raw("batch --help").out.find("--inputs"), std::string::npos);
  // The object names configs/default.yaml and docs/config.md send a user to.
  const std::string run_help = iic_raw("run --help").out;
  for (const auto& name : iic::glyph_names()) EXPECT_NE(run_help.find(name), std::string::npos) << name;
  EXPECT_NE(run_help.find("drawn-FAMILY-SEED"), std::string::npos) << run_help;
}

// More threads than cores are capped at the cores (with a note): a pool of
// thousands only slows a run down.
TEST(Cli, ThreadsAreAtLeastOneAndAtMostTheCores) {
  TempDir d;
  write_tiff_f32(d / "ac.tiff", autocorrelation(render_glyph("latin-F", 16)));
  const std::string run = "reconstruct --autocorr " + (d / "ac.tiff") + " --method hio --set hio.iterations=20 --out ";
  EXPECT_EQ(iic_cmd(run + (d / "zero") + " --threads 0").code, 2);
  const Result r = iic_cmd(run + (d / "many") + " --threads 100000");
  ASSERT_EQ(r.code, 0) << r.out;
  const int cores = int(std::thread::hardware_concurrency());
  const auto j = read_json(d / "many/summary.json");
  if (cores > 0) {
    EXPECT_EQ(j["versions"]["threads"].get<int>(), cores);
    EXPECT_NE(r.out.find("--threads 100000 is more than the " + std::to_string(cores) + " cores"), std::string::npos)
        << r.out;
  }
}

TEST(Cli, ResolutionJsonHasTheDocumentedKeys) {
  TempDir d;
  const Result r = iic_cmd("resolution --config " + scene_file(d, kScene) + " --json");
  ASSERT_EQ(r.code, 0) << r.out;
  const auto j = nlohmann::json::parse(r.out);
  for (const char* k : {"dx_m", "dy_m", "cutoff_x_lp_per_mm", "cutoff_y_lp_per_mm", "jacobian_px_per_m"}) EXPECT_TRUE(j.contains(k)) << k;
  EXPECT_NEAR(j["dx_m"].get<double>() / j["dy_m"].get<double>(), 85.0 / 61.0, 1e-3);
  // --set overrides and an edge-on pose: null plus a note, exit 0.
  const Result e = iic_cmd("resolution --config " + scene_file(d, kScene) + " --set scene.t=[0,0,1] --set scene.pose_deg=[90,0,0] --json");
  ASSERT_EQ(e.code, 0) << e.out;
  const auto je = nlohmann::json::parse(e.out);
  EXPECT_TRUE(je["dx_m"].is_null());
  EXPECT_TRUE(je.contains("note"));
  EXPECT_FALSE(je["dy_m"].is_null());
}

TEST(Cli, ResolutionSweepWritesCsvAndPlot) {
  TempDir d;
  const Result r = iic_cmd("resolution --config " + scene_file(d, kScene) + " --sweep scene.t.x:-1.0:0.0:11 --out " + d.str());
  ASSERT_EQ(r.code, 0) << r.out;
  const std::string csv = iic::test::read_file(d / "sweep.csv");
  EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), 12);
  EXPECT_TRUE(fs::exists(d / "sweep.png"));
  EXPECT_TRUE(fs::exists(d / "summary.json"));
}

TEST(Cli, MapPointsJson) {
  TempDir d;
  const Result r = iic_cmd("map-points --config " + scene_file(d, kScene) + " --points \"0,0;0.001,0;0,0.001\" --exact --json");
  ASSERT_EQ(r.code, 0) << r.out;
  const auto j = nlohmann::json::parse(r.out);
  ASSERT_EQ(j["points"].size(), 3u);
  EXPECT_NEAR(j["points"][0]["u"].get<double>(), 0.0, 1e-12);
  EXPECT_NEAR(j["points"][2]["v"].get<double>(), 11.6, 0.1);  // 11.6 px per mm vertically
  EXPECT_EQ(iic_cmd("map-points --config " + scene_file(d, kScene) + " --points \"1;2\"").code, 2);
  // Nothing non-finite comes out: a point or an object position beyond what
  // double arithmetic holds is an error, not an inf or NaN in the output.
  const Result far = iic_cmd("map-points --config " + scene_file(d, kScene) + " --points \"1e308,1e308\" --json");
  EXPECT_EQ(far.code, 2) << far.out;
  EXPECT_NE(far.out.find("no finite place"), std::string::npos) << far.out;
  const Result t = iic_cmd("resolution --config " + scene_file(d, kScene) + " --set scene.t=[1e300,0,1] --json");
  EXPECT_EQ(t.code, 2) << t.out;
  EXPECT_NE(t.out.find("scene.t"), std::string::npos) << t.out;
}

TEST(Cli, PredictWritesImagesAndExtents) {
  TempDir d;
  const Result r = iic_cmd("predict --config " + scene_file(d, kScene) + " --albedo glyph:latin-N --albedo-size 32 --pitch 100e-6 --out " + d.str());
  ASSERT_EQ(r.code, 0) << r.out;
  for (const char* f : {"predicted.tiff", "predicted_autocorr.tiff", "predicted.png", "summary.json", "config.yaml"})
    EXPECT_TRUE(fs::exists(d / f)) << f;
  const auto j = read_json(d / "summary.json");
  EXPECT_GT(j["extent_px"]["v"].get<double>(), j["extent_px"]["u"].get<double>());
}

// iic predict of a tilted glyph, then iic rectify of the prediction: the
// object plane in mm, its twin, a figure; bad pitches and edge-on poses
// exit 2 naming what is wrong.
TEST(Cli, RectifyMapsAPredictionBackToMillimetres) {
  TempDir d;
  const std::string scene = scene_file(d, kScene);
  ASSERT_EQ(iic_cmd("predict --config " + scene + " --albedo glyph:latin-F --albedo-size 32 --pitch 200e-6 --out " + (d / "p")).code, 0);
  const Result r = iic_cmd("rectify --config " + scene + " --recon " + (d / "p/predicted.tiff") + " --pitch 200e-6 --out " + (d / "r"));
  ASSERT_EQ(r.code, 0) << r.out;
  for (const char* f : {"rectified.tiff", "rectified_twin.tiff", "rectified.png", "summary.json", "config.yaml"})
    EXPECT_TRUE(fs::exists(d / ("r/" + std::string(f)))) << f;
  const auto j = read_json(d / "r/summary.json");
  EXPECT_DOUBLE_EQ(j["rectified"]["pitch_m"].get<double>(), 200e-6);
  // The glyph's box is 32 x 200 um = 6.4 mm; its strokes span less.
  const double ex = j["rectified"]["extent_mm"]["x"].get<double>(), ey = j["rectified"]["extent_mm"]["y"].get<double>();
  EXPECT_GT(ex, 2.0);
  EXPECT_LT(ex, 6.4);
  EXPECT_GT(ey, ex);  // an F is taller than wide, once the foreshortening is undone
  EXPECT_GT(j["resolution_mm"]["dx"].get<double>(), 0.0);
  // The round trip: a well-sampled prediction (400 um: 2-3 of its pixels
  // per albedo pixel), its exact autocorrelation, HIO, rectify registered
  // onto the prediction (twin and shift resolved): the albedo itself, its
  // size to within one resolution cell.
  ASSERT_EQ(iic_cmd("predict --config " + scene + " --albedo glyph:latin-F --albedo-size 32 --pitch 400e-6 --out " + (d / "p4")).code, 0);
  ASSERT_EQ(iic_cmd("reconstruct --autocorr " + (d / "p4/predicted_autocorr.tiff") + " --method hio --out " + (d / "h")).code, 0);
  const Result a = iic_cmd("rectify --config " + scene + " --recon " + (d / "h/recon_hio.tiff") + " --align " +
                           (d / "p4/predicted.tiff") + " --pitch 400e-6 --out " + (d / "a"));
  ASSERT_EQ(a.code, 0) << a.out;
  const auto ja = read_json(d / "a/summary.json");
  cv::Mat ink;
  cv::findNonZero(render_glyph("latin-F", 32) >= 0.5, ink);
  const cv::Rect box = cv::boundingRect(ink);
  EXPECT_NEAR(ja["rectified"]["extent_mm"]["x"].get<double>(), 0.4 * box.width, ja["resolution_mm"]["dx"].get<double>());
  EXPECT_NEAR(ja["rectified"]["extent_mm"]["y"].get<double>(), 0.4 * box.height, ja["resolution_mm"]["dy"].get<double>());
  write_tiff_f32(d / "albedo.tiff", render_glyph("latin-F", 32));
  const Result m = iic_raw("metrics --recon " + (d / "a/rectified.tiff") + " --truth " + (d / "albedo.tiff") + " --json");
  ASSERT_EQ(m.code, 0) << m.out;
  EXPECT_LT(nlohmann::json::parse(m.out)["registered_error"].get<double>(), 0.05) << m.out;
  // --glint: the reference point from a glint's known position (the
  // summary says so; Rectify.AGlintFixesTheReferencePoint checks where it
  // lands); a bad --glint is an error naming it.
  const Result g = iic_cmd("rectify --config " + scene + " --recon " + (d / "p/predicted.tiff") +
                           " --glint -0.001,0.002 --out " + (d / "g"));
  ASSERT_EQ(g.code, 0) << g.out;
  EXPECT_EQ(read_json(d / "g/summary.json")["reference"], "glint");
  const Result bad_glint = iic_cmd("rectify --config " + scene + " --recon " + (d / "p/predicted.tiff") +
                                   " --glint 1mm --out " + (d / "bg"));
  EXPECT_EQ(bad_glint.code, 2);
  EXPECT_NE(bad_glint.out.find("--glint"), std::string::npos) << bad_glint.out;
  const Result zero = iic_cmd("rectify --config " + scene + " --recon " + (d / "p/predicted.tiff") + " --pitch 0 --out " + (d / "z"));
  EXPECT_EQ(zero.code, 2);
  EXPECT_NE(zero.out.find("--pitch"), std::string::npos) << zero.out;
  const std::string edge = scene_file(d, "scene:\n  wavelength: 532e-9\n  pupil_magnification: 0.11588\n"
                                          "  sensor_extent: [8.3065e-4, 8.3065e-4]\n  t: [0, 0, 1]\n  pose_deg: [90, 0, 0]\n");
  const Result e = iic_cmd("rectify --config " + edge + " --recon " + (d / "p/predicted.tiff") + " --out " + (d / "e"));
  EXPECT_EQ(e.code, 2) << e.out;
  EXPECT_NE(e.out.find("edge-on"), std::string::npos) << e.out;
}

TEST(Cli, AnOutOfRangeSettingNamesItsLineAndWritesNothing) {
  TempDir d;
  write_tiff_f32(d / "ac.tiff", autocorrelation(render_glyph("latin-F", 16)));
  const std::string cfg = scene_file(d, "reconstruct:\n  methods: [dip]\ndip:\n  iterations: -3\n");
  const Result r = iic_cmd("reconstruct --config " + cfg + " --autocorr " + (d / "ac.tiff") + " --out " + (d / "out"));
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find(cfg + ":4: key 'dip.iterations': must be >= 0"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(d / "out"));
  const Result s = iic_cmd("run --set hio.beta=3 --out " + (d / "run"));
  EXPECT_EQ(s.code, 2) << s.out;
  EXPECT_NE(s.out.find("(from --set 'hio.beta=3'): key 'hio.beta': must be in (0, 2]"), std::string::npos) << s.out;
  EXPECT_FALSE(fs::exists(d / "run"));
}

TEST(Cli, SimulateThenAutocorr) {
  TempDir d;
  const std::string cfg = scene_file(d, "simulate:\n  object: latin-F\n  size: 16\n  subimage: 40\n  tiles: [2, 2]\n  frames: 6\n  photons: 200\n  seed: 4\n");
  ASSERT_EQ(iic_cmd("simulate --config " + cfg + " --out " + (d / "sim")).code, 0);
  for (const char* f : {"frames.tiff", "truth.tiff", "autocorr_true.tiff"}) EXPECT_TRUE(fs::exists(d / ("sim/" + std::string(f)))) << f;
  // Its config.yaml is the resolved one: every simulate: key with the value
  // used (defaults too), and it simulates the same frames again.
  const std::string resolved = iic::test::read_file(d / "sim/config.yaml");
  for (const char* key : {"object: latin-F", "size: 16", "pitch: 0", "tiles: [2, 2]", "frames: 6", "photons: 200",
                          "read_noise:", "bit_depth:", "seed: 4"})
    EXPECT_NE(resolved.find(key), std::string::npos) << key << "\n" << resolved;
  ASSERT_EQ(iic_cmd("simulate --config " + (d / "sim/config.yaml") + " --out " + (d / "sim2")).code, 0);
  EXPECT_EQ(iic::test::read_file(d / "sim/frames.tiff"), iic::test::read_file(d / "sim2/frames.tiff"));
  const Result glyph = iic_cmd("simulate --config " + cfg + " --set simulate.object=latin-Q --out " + (d / "sim3"));
  EXPECT_EQ(glyph.code, 2);
  EXPECT_NE(glyph.out.find("(from --set 'simulate.object=latin-Q'): key 'simulate.object': unknown glyph 'latin-Q'"),
            std::string::npos) << glyph.out;
  const Result r = iic_cmd("autocorr --frames " + (d / "sim/frames.tiff") + " --subimage 40 --crop 31 --out " + (d / "fe"));
  ASSERT_EQ(r.code, 0) << r.out;
  const auto j = read_json(d / "fe/summary.json");
  EXPECT_EQ(j["frames"].get<int>(), 6);
  EXPECT_EQ(j["subimages"].get<int>(), 24);
  EXPECT_EQ(read_image(d / "fe/autocorr.tiff").rows, 31);
  EXPECT_TRUE(all_finite_tiff(d / "fe/power_spectrum.tiff"));
  // config.yaml is what it ran with, as a run file: `iic run` on it runs the
  // same front end, to the same estimate bit for bit.
  const Result again = iic_cmd("run --config " + (d / "fe/config.yaml") + " --set 'reconstruct.methods=[]' --out " + (d / "run"));
  ASSERT_EQ(again.code, 0) << again.out;
  const cv::Mat a = read_image(d / "fe/autocorr.tiff"), b = read_image(d / "run/autocorr.tiff");
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(cv::norm(a, b, cv::NORM_INF), 0.0);
}

TEST(Cli, ReconstructBothWritesEveryFile) {
  TempDir d;
  const cv::Mat t = render_glyph("latin-F", 16);
  write_tiff_f32(d / "truth.tiff", t);
  write_tiff_f32(d / "ac.tiff", autocorrelation(t));
  const Result r = iic_cmd("reconstruct --autocorr " + (d / "ac.tiff") + " --truth " + (d / "truth.tiff") +
                           " --method both --iters 30 --set hio.starts=1 --out " + (d / "out"));
  ASSERT_EQ(r.code, 0) << r.out;
  for (const char* f : {"recon_hio.tiff", "recon_dip.tiff", "recon_hio.png", "recon_dip.png", "trace_hio.csv", "trace_dip.csv",
                        "montage.png", "error_vs_time.csv", "error_vs_time.png", "summary.json", "config.yaml",
                        "conditioned.tiff", "mask.tiff"})
    EXPECT_TRUE(fs::exists(d / ("out/" + std::string(f)))) << f;
  // The montage's columns: measured, truth, two reconstructions, their two autocorrelations.
  const cv::Mat montage = cv::imread(d / "out/montage.png");
  EXPECT_EQ(montage.cols, 6 * (180 + 6));
  const std::string trace = iic::test::read_file(d / "out/trace_dip.csv");
  EXPECT_EQ(trace.substr(0, trace.find('\n')), "run,iter,seconds,loss,data_error,image_error,holdout_error");
  // No "nan" cell: a value not computed at an iteration is left empty.
  EXPECT_EQ(iic::test::read_file(d / "out/trace_hio.csv").find("nan"), std::string::npos);
  const auto j = read_json(d / "out/summary.json");
  EXPECT_TRUE(j["methods"]["hio"].contains("registered_error"));
  EXPECT_TRUE(j["methods"]["dip"].contains("wall_seconds"));
  EXPECT_TRUE(j.contains("versions"));
  // The resolved config says what ran.
  const std::string cfg = iic::test::read_file(d / "out/config.yaml");
  EXPECT_NE(cfg.find("iterations: 30"), std::string::npos) << cfg;
  // Resolved: the defaults that were not given are written too, and the
  // file read back runs the same reconstruction.
  EXPECT_NE(cfg.find("beta: 0.9"), std::string::npos) << cfg;
  EXPECT_NE(cfg.find("support_slack: 1.25"), std::string::npos) << cfg;
  const Result again = iic_cmd("reconstruct --config " + (d / "out/config.yaml") + " --autocorr " + (d / "ac.tiff") +
                               " --truth " + (d / "truth.tiff") + " --method both --out " + (d / "again"));
  ASSERT_EQ(again.code, 0) << again.out;
  EXPECT_EQ(iic::test::read_file(d / "again/recon_dip.tiff"), iic::test::read_file(d / "out/recon_dip.tiff"));
  EXPECT_EQ(iic::test::read_file(d / "again/recon_hio.tiff"), iic::test::read_file(d / "out/recon_hio.tiff"));
  // And the metrics command agrees with the summary.
  const Result m = iic_cmd("metrics --recon " + (d / "out/recon_hio.tiff") + " --truth " + (d / "truth.tiff") + " --json");
  ASSERT_EQ(m.code, 0) << m.out;
  EXPECT_NEAR(nlohmann::json::parse(m.out)["registered_error"].get<double>(), j["methods"]["hio"]["registered_error"].get<double>(), 1e-6);
}

// A truth at another scale than the reconstruction (a 512 px albedo
// against a 16 px latent) is scored, with a note saying why the figure
// says little.
TEST(Cli, ATruthFarLargerThanTheReconstructionIsNoted) {
  TempDir d;
  const cv::Mat t = render_glyph("latin-F", 16);
  write_tiff_f32(d / "ac.tiff", autocorrelation(t));
  cv::Mat big;
  cv::resize(t, big, cv::Size(512, 512), 0, 0, cv::INTER_NEAREST);
  write_tiff_f32(d / "big.tiff", big);
  const Result r = iic_cmd("reconstruct --autocorr " + (d / "ac.tiff") + " --truth " + (d / "big.tiff") +
                           " --method hio --set hio.starts=1 --out " + (d / "o"));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("note: the truth is 512 x 512 px"), std::string::npos) << r.out;
  EXPECT_TRUE(read_json(d / "o/summary.json").contains("truth_note"));
  write_tiff_f32(d / "t.tiff", t);  // the same scale: no note
  const Result same = iic_cmd("reconstruct --autocorr " + (d / "ac.tiff") + " --truth " + (d / "t.tiff") +
                              " --method hio --set hio.starts=1 --out " + (d / "o2"));
  EXPECT_EQ(same.out.find("note: the truth"), std::string::npos) << same.out;
}

TEST(Cli, ReconstructAutoWritesItsChoiceAndTheCriterion) {
  TempDir d;
  const cv::Mat t = render_glyph("latin-F", 16);
  write_tiff_f32(d / "ac.tiff", autocorrelation(t));
  const Result r = iic_cmd("reconstruct --autocorr " + (d / "ac.tiff") + " --method auto --iters 30 --set hio.starts=1 --out " +
                           (d / "out"));
  ASSERT_EQ(r.code, 0) << r.out;
  for (const char* f : {"recon_auto.tiff", "recon_auto.png", "recon_hio.tiff", "recon_dip.tiff"})
    EXPECT_TRUE(fs::exists(d / ("out/" + std::string(f)))) << f;
  const auto j = read_json(d / "out/summary.json");
  const auto& a = j["methods"]["auto"];
  const std::string choice = a["choice"].get<std::string>();
  ASSERT_TRUE(choice == "hio" || choice == "dip") << choice;
  const double chosen = a["held_out_error"][choice].get<double>();
  EXPECT_LE(chosen, a["held_out_error"][choice == "hio" ? "dip" : "hio"].get<double>());
  EXPECT_GT(a["held_out_lags"].get<int>(), 0);
  // The chosen method's own image, bit for bit.
  EXPECT_EQ(cv::norm(read_image(d / "out/recon_auto.tiff") - read_image(d / ("out/recon_" + choice + ".tiff"))), 0.0);
  EXPECT_EQ(iic_cmd("reconstruct --autocorr " + (d / "ac.tiff") + " --method auto --set dip.holdout=0 --out " + (d / "o2")).code, 2);
}

TEST(Cli, SsimCommand) {
  TempDir d;
  const cv::Mat a = iic::test::random_image(30, 30, 1), b = a + 0.1 * iic::test::random_image(30, 30, 2);
  write_tiff_f32(d / "a.tiff", a);
  write_tiff_f32(d / "b.tiff", b);
  const Result r = iic_cmd("ssim " + (d / "a.tiff") + " " + (d / "a.tiff") + " --data-range 1 --json");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NEAR(nlohmann::json::parse(r.out)["ssim"].get<double>(), 1.0, 1e-9);
  EXPECT_EQ(iic_cmd("ssim " + (d / "a.tiff")).code, 2);
  // --register: a reconstruction turned by 180 degrees and moved (as phase
  // retrieval may return it) scores low as it is and 1 registered.
  const cv::Mat glyph = render_glyph("latin-F", 24);
  cv::Mat moved = cv::Mat::zeros(30, 30, CV_64F);
  cv::Mat turned;
  cv::flip(glyph, turned, -1);
  turned.copyTo(moved(cv::Rect(4, 2, 24, 24)));
  write_tiff_f32(d / "glyph.tiff", glyph);
  write_tiff_f32(d / "moved.tiff", moved);
  const Result reg = iic_cmd("ssim " + (d / "moved.tiff") + " " + (d / "glyph.tiff") + " --register --data-range 1 --json");
  ASSERT_EQ(reg.code, 0) << reg.out;
  EXPECT_GT(nlohmann::json::parse(reg.out)["ssim"].get<double>(), 0.999) << reg.out;
  EXPECT_TRUE(nlohmann::json::parse(reg.out)["registered"].get<bool>());
}

// A colour image is read as grey, and the terminal says so (once per file).
TEST(Cli, AColourInputIsNotedAsReadInGrey) {
  TempDir d;
  cv::Mat ac = autocorrelation(render_glyph("latin-F", 16)), ac8, rgb;
  ac.convertTo(ac8, CV_8U, 255.0 / cv::norm(ac, cv::NORM_INF));
  cv::cvtColor(ac8, rgb, cv::COLOR_GRAY2BGR);
  cv::imwrite(d / "rgb.png", rgb);
  const Result r = iic_cmd("condition --autocorr " + (d / "rgb.png") + " --out " + (d / "o"));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("3 channels (colour) read as grey"), std::string::npos) << r.out;
}

TEST(Cli, CompareLossesWritesTable) {
  TempDir d;
  const cv::Mat t = render_glyph("latin-F", 12);
  write_tiff_f32(d / "ac.tiff", autocorrelation(t));
  const Result r = iic_cmd("compare-losses --autocorr " + (d / "ac.tiff") + " --losses ssim,l1 --iters 5 --no-condition --out " + (d / "o"));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_TRUE(fs::exists(d / "o/losses.csv"));
  EXPECT_TRUE(fs::exists(d / "o/losses.md"));
  // The table quotes the iterate the DIP kept, as the console's report does.
  const auto j = read_json(d / "o/summary.json");
  const long kept = j["losses"]["ssim"]["kept_iterate"]["iteration"].get<long>();
  EXPECT_NE(r.out.find("at its iteration " + std::to_string(kept)), std::string::npos) << r.out;
  const std::string csv = iic::test::read_file(d / "o/losses.csv");
  EXPECT_NE(csv.find("loss,kept_loss,kept_iteration,"), std::string::npos) << csv;
  EXPECT_NE(csv.find("," + std::to_string(kept) + ","), std::string::npos) << csv;
  EXPECT_TRUE(fs::exists(d / "o/montage.png"));
  EXPECT_EQ(iic_cmd("compare-losses --autocorr " + (d / "ac.tiff") + " --losses ssim,bogus --out " + (d / "o2")).code, 2);
}

TEST(Cli, SigintKeepsTheBestSoFar) {
  TempDir d;
  const cv::Mat t = render_glyph("latin-F", 32);
  write_tiff_f32(d / "ac.tiff", autocorrelation(t));
  const pid_t pid = fork();
  if (pid == 0) {
    const std::string ac = d / "ac.tiff", out = d / "o";
    execl(IIC_BINARY, IIC_BINARY, "reconstruct", "--autocorr", ac.c_str(), "--method", "dip", "--iters", "100000", "--set",
          "dip.patience=0", "--out", out.c_str(), "--no-condition", "--quiet", (char*)nullptr);
    _exit(127);
  }
  sleep(5);
  kill(pid, SIGINT);
  int st = 0;
  waitpid(pid, &st, 0);
  ASSERT_TRUE(WIFEXITED(st)) << "status " << st;
  EXPECT_EQ(WEXITSTATUS(st), 130) << "status " << st;
  const auto j = read_json(d / "o/summary.json");
  EXPECT_TRUE(j["interrupted"].get<bool>());
  EXPECT_TRUE(all_finite_tiff(d / "o/recon_dip.tiff"));
  EXPECT_EQ(read_image(d / "o/recon_dip.tiff").rows, 32);
}

// ---- Stiff and extreme cases: each line says what must happen. ----

TEST(StiffInputs, NanOrInfPixelsAreAClearError) {
  TempDir d;
  cv::Mat a = autocorrelation(render_glyph("latin-F", 8));
  a.at<double>(3, 4) = std::numeric_limits<double>::infinity();
  write_tiff_f32(d / "a.tiff", a);
  const Result r = iic_cmd("reconstruct --autocorr " + (d / "a.tiff") + " --out " + (d / "o"));
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("Inf"), std::string::npos) << r.out;
}

TEST(StiffInputs, AllZeroAndConstantAutocorrelationsAreClearErrorsOrFinite) {
  TempDir d;
  write_tiff_f32(d / "zero.tiff", cv::Mat::zeros(31, 31, CV_64F));
  write_tiff_f32(d / "const.tiff", cv::Mat(31, 31, CV_64F, cv::Scalar(3.0)));
  // All zero or constant: nothing to retrieve -> exit 2 naming the file and
  // the reason; unconditioned, the solvers' own check says so.
  for (const std::string f : {"zero.tiff", "const.tiff"}) {
    const Result z = iic_cmd("reconstruct --autocorr " + (d / f) + " --out " + (d / "oz"));
    EXPECT_EQ(z.code, 2) << z.out;
    EXPECT_NE(z.out.find((d / f) + ": not an autocorrelation: nothing in it stands above its background"), std::string::npos)
        << z.out;
    EXPECT_FALSE(fs::exists(d / "oz"));
  }
  const Result zu = iic_cmd("reconstruct --autocorr " + (d / "zero.tiff") + " --no-condition --out " + (d / "oz"));
  EXPECT_EQ(zu.code, 2) << zu.out;
  EXPECT_NE(zu.out.find("no positive value"), std::string::npos) << zu.out;
  // Constant, unconditioned: a finite (meaningless) result.
  const Result c = iic_cmd("reconstruct --autocorr " + (d / "const.tiff") + " --no-condition --iters 5 --set hio.starts=1 --out " + (d / "oc"));
  EXPECT_EQ(c.code, 0) << c.out;
  EXPECT_TRUE(all_finite_tiff(d / "oc/recon_dip.tiff"));
  EXPECT_TRUE(all_finite_tiff(d / "oc/recon_hio.tiff"));
}

TEST(StiffInputs, NegativeValuesSpikeAndHugeDynamicRangeStayFinite) {
  TempDir d;
  cv::Mat a = autocorrelation(render_glyph("latin-F", 12));
  a -= 0.3 * cv::mean(a)[0];                            // negative values
  a.at<double>(11, 11) = 1e6 * cv::norm(a, cv::NORM_INF);  // zero-lag spike
  write_tiff_f32(d / "spike.tiff", a);
  cv::Mat range(23, 23, CV_64F);
  for (int i = 0; i < 23 * 23; ++i) range.at<double>(i / 23, i % 23) = std::pow(10.0, -12 + 24.0 * i / (23 * 23 - 1));
  range = 0.5 * (range + rotate180(range));
  write_tiff_f32(d / "range.tiff", range);
  // The ramp has no background to subtract (its corners hold 1e12): as given.
  for (const char* f : {"spike.tiff", "range.tiff"}) {
    const std::string extra = std::string(f) == "range.tiff" ? " --no-condition" : "";
    const Result r = iic_cmd("reconstruct --autocorr " + (d / f) + extra + " --iters 10 --set hio.starts=1 --out " + (d / ("o_" + std::string(f))));
    EXPECT_EQ(r.code, 0) << f << r.out;
    EXPECT_TRUE(all_finite_tiff(d / ("o_" + std::string(f) + "/recon_dip.tiff"))) << f;
    EXPECT_EQ(iic::test::read_file(d / ("o_" + std::string(f) + "/summary.json")).find("NaN"), std::string::npos);
  }
}

TEST(StiffInputs, TinyOddEvenAndNonSquareSizes) {
  TempDir d;
  // 1 x 1 and 2 x 2: too small to hold an autocorrelation -> exit 2.
  for (int n : {1, 2}) {
    write_tiff_f32(d / "t.tiff", cv::Mat::ones(n, n, CV_64F));
    const Result r = iic_cmd("reconstruct --autocorr " + (d / "t.tiff") + " --out " + (d / "o"));
    EXPECT_EQ(r.code, 2) << n << r.out;
    EXPECT_NE(r.out.find("too small"), std::string::npos) << r.out;
  }
  // 15 x 15, 16 x 16 (even) and 15 x 21 (non-square): centred crop, finite result.
  for (auto [rows, cols] : {std::pair{15, 15}, {16, 16}, {15, 21}}) {
    cv::Mat a = cv::Mat::zeros(rows, cols, CV_64F);
    const cv::Mat ac = autocorrelation(render_glyph("latin-F", 7));  // 13 x 13
    ac.copyTo(a(cv::Rect(cols / 2 - 6, rows / 2 - 6, 13, 13)));
    write_tiff_f32(d / "s.tiff", a);
    const Result r = iic_cmd("reconstruct --autocorr " + (d / "s.tiff") + " --iters 5 --set hio.starts=1 --out " + (d / "os"));
    EXPECT_EQ(r.code, 0) << rows << "x" << cols << r.out;
    EXPECT_TRUE(all_finite_tiff(d / "os/recon_hio.tiff"));
  }
}

TEST(StiffInputs, LargeAutocorrelationStaysWithinMemory) {
  TempDir d;
  cv::Mat obj = cv::Mat::zeros(512, 512, CV_64F);
  render_glyph("latin-F", 200).copyTo(obj(cv::Rect(0, 0, 200, 200)));
  write_tiff_f32(d / "big.tiff", autocorrelation(obj));  // 1023 x 1023
  const Result r = iic_cmd("reconstruct --autocorr " + (d / "big.tiff") +
                           " --method hio --set hio.iterations=5 --set hio.er_iterations=2 --set hio.starts=1 --out " + (d / "o"));
  EXPECT_EQ(r.code, 0) << r.out;
  const auto j = read_json(d / "o/summary.json");
  EXPECT_LE(j["conditioning"]["latent_size"].get<int>(), 512);
}

TEST(StiffInputs, CorruptFilesEmptyFolderMixedSizesWrongDepth) {
  TempDir d;
  iic::test::write_file(d / "bad.png", "\x89PNG\r\n\x1a\n garbage");
  EXPECT_EQ(iic_cmd("reconstruct --autocorr " + (d / "bad.png") + " --out " + (d / "o")).code, 2);
  fs::create_directories(d / "empty");
  const Result e = iic_cmd("autocorr --frames " + (d / "empty") + " --out " + (d / "o"));
  EXPECT_EQ(e.code, 2);
  EXPECT_NE(e.out.find("no image files"), std::string::npos) << e.out;
  fs::create_directories(d / "mixed");
  write_tiff_f32(d / "mixed/a.tiff", iic::test::random_image(40, 40, 1));
  write_tiff_f32(d / "mixed/b.tiff", iic::test::random_image(40, 44, 2));
  const Result m = iic_cmd("autocorr --frames " + (d / "mixed") + " --subimage 20 --out " + (d / "o"));
  EXPECT_EQ(m.code, 2);
  EXPECT_NE(m.out.find("differs from the first frame"), std::string::npos) << m.out;
  cv::Mat s32(10, 10, CV_32S, cv::Scalar(5));
  ASSERT_TRUE(cv::imwrite(d / "s32.tiff", s32));
  const Result w = iic_cmd("reconstruct --autocorr " + (d / "s32.tiff") + " --out " + (d / "o"));
  EXPECT_EQ(w.code, 2);
  EXPECT_NE(w.out.find("unsupported pixel type"), std::string::npos) << w.out;
  const Result s = iic_cmd("autocorr --frames " + (d / "mixed/a.tiff") + " --subimage 64 --out " + (d / "o"));
  EXPECT_EQ(s.code, 2);
  EXPECT_NE(s.out.find("smaller than one"), std::string::npos) << s.out;
}

// A sub-image larger than the frames, or a dark frame of another size, is
// found from the first frame's size before the front end plans its S x S
// transform: a patient plan of a 3001 x 3001 transform would take the
// better part of an hour, so a regression shows as this test's timeout.
TEST(StiffInputs, ASubImageOrDarkThatDoesNotFitFailsBeforeThePlanAndWritesNothing) {
  TempDir d;
  write_tiff_f32(d / "frame.tiff", iic::test::random_image(40, 40, 1));
  write_tiff_f32(d / "dark.tiff", iic::test::random_image(30, 40, 2));
  const Result big = iic_cmd("autocorr --frames " + (d / "frame.tiff") + " --subimage 3001 --out " + (d / "o"));
  EXPECT_EQ(big.code, 2) << big.out;
  EXPECT_NE(big.out.find(d / "frame.tiff"), std::string::npos) << big.out;
  EXPECT_NE(big.out.find("40 x 40 px is smaller than one 3001 x 3001 sub-image"), std::string::npos) << big.out;
  const Result dark = iic_cmd("autocorr --frames " + (d / "frame.tiff") + " --dark " + (d / "dark.tiff") +
                              " --subimage 3001 --out " + (d / "o"));
  EXPECT_EQ(dark.code, 2) << dark.out;
  const Result dark20 = iic_cmd("autocorr --frames " + (d / "frame.tiff") + " --dark " + (d / "dark.tiff") +
                                " --subimage 20 --out " + (d / "o"));
  EXPECT_EQ(dark20.code, 2) << dark20.out;
  EXPECT_NE(dark20.out.find("dark frame: 40 x 30 px does not match"), std::string::npos) << dark20.out;
  const std::string cfg = scene_file(d, "input:\n  frames: [" + (d / "frame.tiff") + "]\nfrontend:\n  subimage: 3001\n");
  const Result run = iic_cmd("run --config " + cfg + " --out " + (d / "r"));
  EXPECT_EQ(run.code, 2) << run.out;
  EXPECT_NE(run.out.find("smaller than one 3001 x 3001 sub-image"), std::string::npos) << run.out;
  const std::string sim = scene_file(d, "simulate: {object: latin-F, size: 16, subimage: 64, tiles: [2, 2], frames: 2}\n"
                                        "frontend: {subimage: 3001}\nreconstruct: {methods: [hio]}\n");
  const Result s = iic_cmd("run --config " + sim + " --out " + (d / "r"));
  EXPECT_EQ(s.code, 2) << s.out;
  EXPECT_NE(s.out.find("frontend.subimage: the simulated frame: 128 x 128 px is smaller"), std::string::npos) << s.out;
  EXPECT_FALSE(fs::exists(d / "o")) << "nothing may be written";
  EXPECT_FALSE(fs::exists(d / "r")) << "nothing may be written";
}

TEST(StiffInputs, ATruncatedStackExitsTwoNamingThePageAndWritesNothing) {
  TempDir d;
  std::vector<cv::Mat> pages;
  for (int k = 0; k < 4; ++k) pages.push_back(iic::test::random_image(40, 40, 10 + k, 0, 4000));
  write_tiff_stack(d / "stack.tif", pages, true);
  const std::string whole = iic::test::read_file(d / "stack.tif");
  iic::test::write_file(d / "cut.tif", whole.substr(0, whole.size() * 5 / 8));  // inside page 2
  const Result r = iic_cmd("autocorr --frames " + (d / "cut.tif") + " --subimage 20 --out " + (d / "o"));
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find(d / "cut.tif"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("page 2"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(d / "o")) << "nothing may be written for a stack that cannot be read";
}

TEST(StiffPhysics, InvalidScenesExitTwoNamingTheField) {
  TempDir d;
  const std::string cfg = scene_file(d, kScene);
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"scene.t=[0,0,0]", "t = 0"},           {"scene.t=[0.1,0,-0.5]", "t_z must be > 0"},
      {"scene.wavelength=0", "wavelength"},  {"scene.pupil_magnification=-1", "pupil_magnification"},
  };
  for (const auto& [set, expect] : cases) {
    const Result r = iic_cmd("resolution --config " + cfg + " --set " + set);
    EXPECT_EQ(r.code, 2) << set;
    EXPECT_NE(r.out.find(expect), std::string::npos) << set << ": " << r.out;
  }
  const std::string rcfg = scene_file(d, "scene:\n  t: [0, 0, 1]\n  R: [1, 0, 0, 0, 1, 0.2, 0, 0, 1]\n");
  const Result r = iic_cmd("resolution --config " + rcfg);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("orthonormal"), std::string::npos) << r.out;
  // An object larger than |t|: the first-order operator breaks down -> a warning, exit 0.
  const Result big = iic_cmd("predict --config " + cfg + " --albedo glyph:latin-N --albedo-size 16 --pitch 0.1 --exact --grid 64 --out " + (d / "big"));
  EXPECT_EQ(big.code, 0) << big.out;
  EXPECT_NE(big.out.find("warning"), std::string::npos) << big.out;
}

TEST(StiffSolvers, ZeroIterationsBadRatesUnknownLossTooLargeLatent) {
  TempDir d;
  write_tiff_f32(d / "ac.tiff", autocorrelation(render_glyph("latin-F", 12)));
  const std::string ac = d / "ac.tiff";
  const Result z = iic_cmd("reconstruct --autocorr " + ac + " --method dip --iters 0 --out " + (d / "z"));
  EXPECT_EQ(z.code, 0) << z.out;
  EXPECT_TRUE(all_finite_tiff(d / "z/recon_dip.tiff"));
  EXPECT_EQ(iic_cmd("reconstruct --autocorr " + ac + " --method dip --lr 0 --out " + (d / "o")).code, 2);
  EXPECT_EQ(iic_cmd("reconstruct --autocorr " + ac + " --method dip --lr -1 --out " + (d / "o")).code, 2);
  const Result huge = iic_cmd("reconstruct --autocorr " + ac + " --method dip --lr 1e3 --iters 100 --out " + (d / "h"));
  EXPECT_EQ(huge.code, 0) << huge.out;
  EXPECT_TRUE(all_finite_tiff(d / "h/recon_dip.tiff"));
  const Result l = iic_cmd("reconstruct --autocorr " + ac + " --method dip --loss ssmi --out " + (d / "o"));
  EXPECT_EQ(l.code, 2);
  EXPECT_NE(l.out.find("did you mean 'ssim'"), std::string::npos) << l.out;
  const Result big = iic_cmd("reconstruct --autocorr " + ac + " --no-condition --size 40 --out " + (d / "o"));
  EXPECT_EQ(big.code, 2);
  EXPECT_NE(big.out.find("needs a 79 x 79"), std::string::npos) << big.out;
  const Result box = iic_cmd("reconstruct --autocorr " + ac + " --method hio --set hio.support_rows=99 --out " + (d / "o"));
  EXPECT_EQ(box.code, 2);
  EXPECT_NE(box.out.find("hio.support_rows: must be in [0,"), std::string::npos) << box.out;
  // Empty support: an autocorrelation with no positive value after conditioning.
  write_tiff_f32(d / "neg.tiff", cv::Mat(21, 21, CV_64F, cv::Scalar(-1.0)));
  const Result e = iic_cmd("reconstruct --autocorr " + (d / "neg.tiff") + " --method hio --no-condition --out " + (d / "o"));
  EXPECT_EQ(e.code, 2) << e.out;
}

TEST(StiffConfigs, UnknownKeysWrongTypesMissingKeys) {
  TempDir d;
  const Result u = iic_cmd("resolution --config " + scene_file(d, "scene:\n  t: [0, 0, 1]\n  wavelenght: 5e-7\n"));
  EXPECT_EQ(u.code, 2);
  EXPECT_NE(u.out.find("did you mean 'wavelength'"), std::string::npos) << u.out;
  // A typo in a section's name, in a file or in --set: an error naming it, never ignored.
  const Result sec = iic_cmd("resolution --config " + scene_file(d, "scnee:\n  t: [0, 0, 1]\n"));
  EXPECT_EQ(sec.code, 2) << sec.out;
  EXPECT_NE(sec.out.find("did you mean 'scene'"), std::string::npos) << sec.out;
  for (const std::string& set : {std::string("scnee.t.x=-0.5"), std::string("hoi.iterations=10"), std::string("dipp.lr=1")}) {
    const Result st = iic_cmd("resolution --config " + scene_file(d, "scene:\n  t: [0, 0, 1]\n") + " --set " + set);
    EXPECT_EQ(st.code, 2) << set << ": " << st.out;
    EXPECT_NE(st.out.find("--set '" + set + "': unknown section"), std::string::npos) << st.out;
  }
  const Result t = iic_cmd("resolution --config " + scene_file(d, "scene:\n  t: fast\n"));
  EXPECT_EQ(t.code, 2);
  EXPECT_NE(t.out.find("expected a list of 3 numbers"), std::string::npos) << t.out;
  const Result m = iic_cmd("run --config " + scene_file(d, "reconstruct:\n  methods: [hio]\n") + " --out " + (d / "o"));
  EXPECT_EQ(m.code, 2);
  EXPECT_NE(m.out.find("give exactly one source"), std::string::npos) << m.out;
  const Result s = iic_cmd("run --config " + scene_file(d, "simulate:\n  object: latin-F\n  size: many\n") + " --out " + (d / "o"));
  EXPECT_EQ(s.code, 2);
  EXPECT_NE(s.out.find("simulate.size"), std::string::npos) << s.out;
  const Result f = iic_cmd("run --config /nonexistent.yaml --out " + (d / "o"));
  EXPECT_EQ(f.code, 2);
}

TEST(Run, DefaultConfigProducesItsReport) {
  TempDir d;
  const Result r = iic_cmd("run --config " + std::string(IIC_SOURCE_DIR) + "/configs/default.yaml --out " + (d / "run"));
  ASSERT_EQ(r.code, 0) << r.out;
  for (const char* f : {"report.md", "summary.json", "config.yaml", "montage.png", "error_vs_time.png", "recon_hio.tiff",
                        "recon_dip.tiff", "truth.tiff", "autocorr.tiff"})
    EXPECT_TRUE(fs::exists(d / ("run/" + std::string(f)))) << f;
  const auto j = read_json(d / "run/summary.json");
  EXPECT_TRUE(j["reconstruction"]["methods"]["dip"].contains("registered_error"));
  const std::string report = iic::test::read_file(d / "run/report.md");
  EXPECT_NE(report.find("| front end | yes |"), std::string::npos) << report;
  // The solvers' reports: on these noisy data, why DIP's polish did not run.
  EXPECT_NE(report.find("no HIO polish (the data's noise alone"), std::string::npos) << report;
  EXPECT_FALSE(j["reconstruction"]["methods"]["dip"]["polish"]["ran"].get<bool>());
  EXPECT_GT(j["reconstruction"]["methods"]["dip"]["polish"]["noise_fourier_error"].get<double>(),
            j["reconstruction"]["methods"]["dip"]["polish"]["tolerance"].get<double>());
  // The prior's weight used, for the noise the report names.
  const auto& tv = j["reconstruction"]["methods"]["dip"]["total_variation"];
  EXPECT_NEAR(tv["weight"].get<double>(),
              0.025 * std::min(1.0, std::pow(tv["noise_fourier_error"].get<double>() / 0.35, 2)), 1e-12);
  EXPECT_NE(report.find("total-variation weight"), std::string::npos) << report;
  // The pixel refinement's figures, consistent with its keeping rule.
  const auto& refine = j["reconstruction"]["methods"]["dip"]["pixel_refinement"];
  EXPECT_EQ(refine["kept"].get<bool>(),
            refine["holdout_error_after"].get<double>() <= 0.9 * refine["holdout_error_before"].get<double>());
  EXPECT_LE(refine["steps"].get<int>(), 1000);
  EXPECT_NE(report.find("pixel refinement: held-out error"), std::string::npos) << report;
  // The scene gives the geometry: each reconstruction on the object plane,
  // its size near the truth's through the same map.
  for (const char* f : {"rectified_hio.tiff", "rectified_dip.tiff", "rectified.png"})
    EXPECT_TRUE(fs::exists(d / ("run/" + std::string(f)))) << f;
  EXPECT_NE(report.find("| rectify | yes |"), std::string::npos) << report;
  const auto& rect = j["rectified"];
  for (const char* axis : {"x", "y"}) {
    const double truth = rect["truth_extent_mm"][axis].get<double>();
    EXPECT_GT(truth, 1.0) << axis;
    EXPECT_NEAR(rect["dip"]["extent_mm"][axis].get<double>(), truth, 0.25 * truth) << axis;
  }
}

TEST(Run, WithoutAConfigItRunsTheBundledDefaultSceneFromAnyFolder) {
  TempDir d;
  const iic::test::CommandResult r = iic::test::run_iic_command("cd " + d.str() + " && " + std::string(IIC_BINARY) +
                                                                " run --set 'reconstruct.methods=[hio]' --quiet --out run");
  ASSERT_EQ(r.code, 0) << r.out;
  const auto j = read_json(d / "run/summary.json");
  EXPECT_EQ(j["config_file"].get<std::string>(), std::string(IIC_SOURCE_DIR) + "/configs/default.yaml");
  EXPECT_TRUE(j["reconstruction"]["methods"]["hio"].contains("registered_error"));
  // The terminal says the result, not only where the report is.
  EXPECT_NE(r.out.find("hio: registered error "), std::string::npos) << r.out;
}

TEST(Run, AutocorrelationInputSkipsTheFrontEndAndGlintSceneIsReadOut) {
  TempDir d;
  const cv::Mat obj = render_glyph("N-glint", 32);
  write_tiff_f32(d / "ac.tiff", autocorrelation(obj));
  const std::string cfg = scene_file(d, "input:\n  autocorr: " + (d / "ac.tiff") +
                                            "\nglint:\n  position: [1, 1]\nreconstruct:\n  methods: [hio]\nhio:\n  starts: 1\n");
  const Result r = iic_cmd("run --config " + cfg + " --out " + (d / "o"));
  ASSERT_EQ(r.code, 0) << r.out;
  const std::string report = iic::test::read_file(d / "o/report.md");
  EXPECT_NE(report.find("| front end | no | the input is already an autocorrelation |"), std::string::npos) << report;
  EXPECT_NE(report.find("| glint readout | yes |"), std::string::npos) << report;
  EXPECT_TRUE(fs::exists(d / "o/glint_readout.tiff"));
}

// A holographic scene: a 13 px letter and a glint of half its albedo 45 px
// away on a 64 px grid. The exact autocorrelation's readout is the letter,
// scored against the letter without its glint (0.0045 measured outside the
// tool), not against the truth with it (which the glint dominates). The
// bundled N-glint (glints within one object width) is said to be too close.
TEST(Run, AGlintReadoutIsScoredAgainstTheObjectWithoutItsGlint) {
  TempDir d;
  cv::Mat obj = cv::Mat::zeros(64, 64, CV_64F);
  render_glyph("latin-F", 13).copyTo(obj(cv::Rect(48, 48, 13, 13)));
  obj.at<double>(3, 3) = 0.5 * cv::sum(render_glyph("latin-F", 13))[0] / cv::countNonZero(render_glyph("latin-F", 13) > 0);
  write_tiff_f32(d / "ac.tiff", autocorrelation(obj));
  write_tiff_f32(d / "truth.tiff", obj);
  const std::string cfg = scene_file(d, "input:\n  autocorr: " + (d / "ac.tiff") + "\n  truth: " + (d / "truth.tiff") +
                                            "\nglint:\n  position: [3, 3]\nreconstruct:\n  methods: []\n");
  const Result r = iic_cmd("run --config " + cfg + " --out " + (d / "o"));
  ASSERT_EQ(r.code, 0) << r.out;
  const auto g = read_json(d / "o/summary.json")["glint_readout"];
  EXPECT_LT(g["registered_error"].get<double>(), 0.01) << g.dump();
  EXPECT_NE(g["scored_against"].get<std::string>().find("without the glint"), std::string::npos);
  EXPECT_FALSE(g.contains("note")) << g.dump();
  // N-glint: its glints lie within one object width of the letter.
  const cv::Mat n = render_glyph("N-glint", 32);
  write_tiff_f32(d / "acn.tiff", autocorrelation(n));
  write_tiff_f32(d / "truthn.tiff", n);
  const std::string cfgn = scene_file(d, "input:\n  autocorr: " + (d / "acn.tiff") + "\n  truth: " + (d / "truthn.tiff") +
                                             "\nglint:\n  position: [1, 1]\nreconstruct:\n  methods: []\n");
  ASSERT_EQ(iic_cmd("run --config " + cfgn + " --out " + (d / "n")).code, 0);
  const auto gn = read_json(d / "n/summary.json")["glint_readout"];
  ASSERT_TRUE(gn.contains("note")) << gn.dump();
  EXPECT_NE(gn["note"].get<std::string>().find("too close"), std::string::npos) << gn.dump();
}

TEST(RealData, MetzlerPngReadsThroughRoi) {
  const std::string f = std::string(IIC_SHARED_DIR) + "/data/metzler/SubsampledData/F_n50_corr_x100_nzero1.png";
  if (!fs::exists(f)) GTEST_SKIP() << "shared data not found at " << f;
  TempDir d;
  const Result r = iic_cmd("condition --autocorr " + f + " --roi 0,0,127,127 --out " + d.str());
  ASSERT_EQ(r.code, 0) << r.out;
  const auto j = read_json(d / "summary.json");
  EXPECT_EQ(j["conditioning"]["zero_lag"].get<std::string>(), "zeroed");
  EXPECT_GT(j["conditioning"]["snr"].get<double>(), 5.0);
}

// A two-panel Metzler PNG without its ROI, or a speckle frame, is not an
// autocorrelation: exit 2 naming the file and what to do, nothing written;
// the check can be turned off.
TEST(StiffInputs, AnImageThatIsNotAnAutocorrelationIsRefused) {
  TempDir d;
  const std::string f = std::string(IIC_SHARED_DIR) + "/data/metzler/SubsampledData/F_n50_corr_x100_nzero1.png";
  if (fs::exists(f)) {
    const Result r = iic_cmd("reconstruct --autocorr " + f + " --out " + (d / "o"));
    EXPECT_EQ(r.code, 2) << r.out;
    EXPECT_NE(r.out.find(f + ": not an autocorrelation"), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("--roi 0,0,127,127"), std::string::npos) << r.out;
    EXPECT_FALSE(fs::exists(d / "o"));
  } else {
    std::cout << "shared data not found at " << f << ": the two-panel case skipped\n";
  }
  cv::Mat frame(64, 64, CV_64F);
  cv::randu(frame, 0.0, 1.0);
  write_tiff_f32(d / "frame.tiff", frame);
  const Result r = iic_cmd("condition --autocorr " + (d / "frame.tiff") + " --out " + (d / "c"));
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("not centrosymmetric"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("check_input=false"), std::string::npos) << r.out;
  const Result forced = iic_cmd("condition --autocorr " + (d / "frame.tiff") + " --condition check_input=false --out " + (d / "c"));
  EXPECT_EQ(forced.code, 0) << forced.out;
}

// The self-supervised reconstruction's reason to exist: on noisy speckle
// data (a 20 px glyph, 32 realizations at 200 photons per pixel, through the
// front end) it beats HIO by a margin, median over five seeds.
TEST(Reconstruct, DipBeatsHioOnANoisyGlyphOverSeeds) {
  TempDir d;
  std::vector<double> hio, dip;
  for (int s = 0; s < 5; ++s) {
    const std::string sim = d / ("sim" + std::to_string(s)), fe = d / ("fe" + std::to_string(s)),
                      out = d / ("r" + std::to_string(s));
    ASSERT_EQ(iic_cmd("simulate --set simulate.object=latin-F --set simulate.size=20 --set simulate.subimage=80 "
                      "--set 'simulate.tiles=[4,4]' --set simulate.frames=2 --set simulate.photons=200 "
                      "--set simulate.read_noise=2 --set simulate.bit_depth=12 --set simulate.seed=" + std::to_string(s + 1) +
                      " --threads 1 --out " + sim).code, 0);
    ASSERT_EQ(iic_cmd("autocorr --frames " + sim + "/frames.tiff --subimage 80 --crop 79 --fft-plan estimate --threads 1 --out " + fe).code, 0);
    const Result r = iic_cmd("reconstruct --autocorr " + fe + "/autocorr.tiff --truth " + sim + "/truth.tiff --method both --seed " +
                             std::to_string(s) + " --threads 1 --out " + out);
    ASSERT_EQ(r.code, 0) << r.out;
    const auto j = read_json(out + "/summary.json")["methods"];
    hio.push_back(j["hio"]["registered_error"]), dip.push_back(j["dip"]["registered_error"]);
  }
  std::sort(hio.begin(), hio.end());
  std::sort(dip.begin(), dip.end());
  for (size_t i = 0; i < dip.size(); ++i) std::printf("sorted: DIP %.3f HIO %.3f\n", dip[i], hio[i]);
  // Measured (seeds 0-4, the defaults): DIP 0.21-0.32, median 0.260; HIO
  // 0.51-0.57, median 0.539 (HIO varies between runs with its machine-measured
  // FFT plans: 0.54-0.61 in another; DIP scaled to unit peak instead of by
  // least squares: median 0.353). The aim of docs/quality.md: DIP's median at
  // most 0.8 x HIO's.
  EXPECT_LT(dip[2], 0.45) << "DIP median";
  EXPECT_LT(dip[2], 0.8 * hio[2]) << "DIP median " << dip[2] << " against HIO median " << hio[2];
}
