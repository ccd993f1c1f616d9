#include "cli/common.h"

#include <fftw3.h>

#include <algorithm>
#include <filesystem>
#include <iostream>
#include <thread>

#include <opencv2/core/version.hpp>

#include "cli/run_keys.h"
#include "io/atomic_file.h"
#include "io/config.h"
#include "io/error.h"
#include "io/progress.h"
#include "io/roi.h"
#include "net/unet_summary.h"
#include "physics/condition.h"
#include "recon/dip.h"

namespace iic::cli {

void add_common_options(cxxopts::Options& o, bool with_config) {
  if (with_config)
    o.add_options("config")("config", "scene/run file (YAML)", cxxopts::value<std::string>())(
        "set", "override a config value: KEY=VALUE (e.g. scene.t=[-0.78,0,0.86]); repeatable",
        cxxopts::value<std::vector<std::string>>());
  o.add_options("runtime")("threads", "threads to use (default, and at most: all cores)", cxxopts::value<int>())(
      "quiet", "no progress line")("h,help", "show this help");
}

namespace {

// cxxopts names the value it could not parse, not the option: find the
// option it was given to ("--iters abc" or "--iters=abc").
std::string option_of_bad_value(const std::string& what, int argc, char** argv) {
  const std::string open = "\xe2\x80\x98", close = "\xe2\x80\x99";  // cxxopts quotes it in ‘ ’
  const size_t a = what.find(open), b = what.find(close);
  if (a == std::string::npos || b == std::string::npos || b < a) return "";
  const std::string value = what.substr(a + open.size(), b - a - open.size());
  for (int k = 1; k < argc; ++k) {
    const std::string arg = argv[k];
    if (arg == value && k > 1 && argv[k - 1][0] == '-') return argv[k - 1];
    const size_t eq = arg.find('=');
    if (arg.rfind("--", 0) == 0 && eq != std::string::npos && arg.substr(eq + 1) == value) return arg.substr(0, eq);
  }
  return "";
}

}  // namespace

cxxopts::ParseResult parse(cxxopts::Options& o, int argc, char** argv) {
  try {
    return o.parse(argc, argv);
  } catch (const cxxopts::exceptions::exception& e) {
    const std::string option = option_of_bad_value(e.what(), argc, argv);
    throw InputError((option.empty() ? std::string() : option + ": ") + e.what() +
                     (option.empty() ? "" : " (not a value of the option's type)") + " (see 'iic " +
                     o.program().substr(4) + " --help')");
  }
}

int threads_option(const cxxopts::ParseResult& r) {
  if (!r.count("threads")) return 0;
  const int t = r["threads"].as<int>();
  if (t < 1) throw InputError("--threads: must be >= 1, got " + std::to_string(t));
  // More threads than the machine has only slow the run down (1000 made a
  // 0.7 s HIO run take 21 s here: LibTorch's thread pool), so they are capped.
  const int cores = int(std::thread::hardware_concurrency());
  if (cores <= 0 || t <= cores) return t;
  static bool said = false;
  if (!said) std::cerr << "iic: --threads " << t << " is more than the " << cores << " cores here; using " << cores << "\n";
  said = true;
  return cores;
}

namespace {
bool command_uses_torch = true;
int command_threads = 0;  // --threads, 0 where not given
int all_cores() { return int(std::max(1u, std::thread::hardware_concurrency())); }
}  // namespace

void set_command_uses_torch(bool uses) {
  command_uses_torch = uses;
  if (uses) set_torch_threads(all_cores());
}

void apply_runtime_options(const cxxopts::ParseResult& r) {
  if (r.count("quiet")) set_progress_quiet(true);
  command_threads = threads_option(r);
  if (command_threads && command_uses_torch) set_torch_threads(command_threads);
}

Config load_config(const std::string& file, const std::vector<std::string>& sets) {
  Config c;
  if (!file.empty()) c = Config::load(file);
  // A section no command knows (a typo: scnee.t.x) is an error, not ignored:
  // the file's, then each --set's, named where it was given.
  std::vector<std::string> sections;
  for (const auto& sec : run_file_sections()) sections.push_back(sec.name);
  c.root().check_keys(sections);
  for (const auto& s : sets) {
    const std::string section = s.substr(0, s.find_first_of(".="));
    if (std::find(sections.begin(), sections.end(), section) == sections.end()) {
      std::string closest = sections.front();
      for (const auto& name : sections)
        if (edit_distance(section, name) < edit_distance(section, closest)) closest = name;
      throw InputError("--set '" + s + "': unknown section '" + section + "'; did you mean '" + closest + "'?");
    }
    c.set(s);
  }
  return c;
}

Config load_config(const cxxopts::ParseResult& r, const std::string& fallback) {
  const std::string file = r.count("config") ? r["config"].as<std::string>() : fallback;
  return load_config(file, r.count("set") ? r["set"].as<std::vector<std::string>>() : std::vector<std::string>{});
}

void condition_options_to_config(const cxxopts::ParseResult& r, Config& c) {
  if (!r.count("condition")) return;
  for (const auto& kv : r["condition"].as<std::vector<std::string>>()) {
    if (kv.find('=') == std::string::npos)
      throw InputError("--condition '" + kv + "': expected KEY=VALUE, e.g. --condition lines=false");
    c.set("condition." + kv);
  }
}

void check_autocorrelation_input(const cv::Mat& a, const std::string& path, const ConditionOptions& opt) {
  require_autocorrelation(a, path, opt, "--condition check_input=false uses it anyway");
}

void threads_to_config(const cxxopts::ParseResult& r, Config& c) {
  if (!r.count("threads")) return;
  const std::string t = std::to_string(threads_option(r));
  c.set("dip.threads=" + t);
  c.set("hio.threads=" + t);
}

std::optional<cv::Rect> roi_option(const cxxopts::ParseResult& r) {
  if (!r.count("roi")) return std::nullopt;
  return parse_roi(r["roi"].as<std::string>());
}

nlohmann::json version_info() {
  return {{"iic", IIC_VERSION},
          {"libtorch", torch_version()},
          {"opencv", CV_VERSION},
          {"fftw", std::string(fftw_version)},
          {"onednn", onednn_version()},
          {"threads", command_uses_torch ? torch_threads() : command_threads ? command_threads : all_cores()},
          {"hardware_threads", std::thread::hardware_concurrency()}};
}

RunRecord::RunRecord(std::string command, int argc, char** argv)
    : command_(std::move(command)), argv_(argv, argv + argc), start_(std::chrono::steady_clock::now()) {}

RunRecord::~RunRecord() {
  if (!created_ || finished_) return;
  std::error_code ec;
  if (std::filesystem::is_empty(dir_, ec) && !ec) std::filesystem::remove(dir_, ec);
}

void RunRecord::open(const std::string& dir) {
  std::error_code ec;
  created_ = !std::filesystem::exists(dir, ec);
  ensure_directory(dir);
  dir_ = dir;
}

double RunRecord::elapsed() const {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
}

void RunRecord::finish(const Config& resolved) {
  if (dir_.empty()) return;
  finished_ = true;
  write_text_atomically(path("config.yaml"), resolved.dump());
  nlohmann::json j = summary_;
  j["command"] = command_;
  j["argv"] = argv_;
  j["versions"] = version_info();
  j["wall_seconds"] = elapsed();
  j["config_file"] = resolved.name();
  if (!j.contains("interrupted")) j["interrupted"] = false;
  write_text_atomically(path("summary.json"), j.dump(2) + "\n");
}

}  // namespace iic::cli
