#pragma once
// What every subcommand shares: option parsing with clear errors, the
// config (file + --set overrides), output folders and summary.json.
#include <chrono>
#include <optional>
#include <string>
#include <vector>

#include <cxxopts.hpp>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "io/config.h"
#include "physics/condition.h"

namespace iic::cli {

// Adds --config, --set, --threads, --quiet and --help.
void add_common_options(cxxopts::Options& o, bool with_config = true);
// Parses; cxxopts' errors become InputError (exit 2).
cxxopts::ParseResult parse(cxxopts::Options& o, int argc, char** argv);
// --threads (at least 1, at most the machine's cores; 0 where not given).
int threads_option(const cxxopts::ParseResult& r);
// Whether the subcommand about to run uses LibTorch (main sets it from its
// table): LibTorch's thread pool, sized to the cores (Debian's LibTorch
// starts with one thread), is started only then, because its threads spin
// for about 20 ms of CPU as they start, time a front end run on two cores
// pays for (docs/frames.md).
void set_command_uses_torch(bool uses);
// --threads and --quiet; --threads also sizes LibTorch's pool where the
// command uses LibTorch.
void apply_runtime_options(const cxxopts::ParseResult& r);
// --config FILE (or `fallback_config` if given and no --config) plus every --set.
Config load_config(const cxxopts::ParseResult& r, const std::string& fallback_config = "");
// The same from a file ("" for none) and KEY=VALUE assignments, in order.
Config load_config(const std::string& file, const std::vector<std::string>& sets);
// --condition KEY=VALUE... into the config's condition: section (an error
// naming --condition for a value without '=').
void condition_options_to_config(const cxxopts::ParseResult& r, Config& c);
// An error naming `path` when `a` is not shaped like an autocorrelation
// (not_an_autocorrelation) and opt.check_input is on.
void check_autocorrelation_input(const cv::Mat& a, const std::string& path, const ConditionOptions& opt);
// --threads, if given, for both solvers: dip.threads and hio.threads.
void threads_to_config(const cxxopts::ParseResult& r, Config& c);
std::optional<cv::Rect> roi_option(const cxxopts::ParseResult& r);

// Versions of iic, LibTorch, OpenCV, FFTW, and the thread count.
nlohmann::json version_info();

// An output folder and its summary.json / config.yaml.
class RunRecord {
 public:
  RunRecord(std::string command, int argc, char** argv);
  // A folder that open() created and that is still empty is removed again
  // if the command fails before finish(): a failed run leaves nothing.
  ~RunRecord();
  RunRecord(const RunRecord&) = delete;
  RunRecord& operator=(const RunRecord&) = delete;
  // Creates the folder; throws InputError if it cannot.
  void open(const std::string& dir);
  const std::string& dir() const { return dir_; }
  std::string path(const std::string& name) const { return dir_ + "/" + name; }
  nlohmann::json& summary() { return summary_; }
  // Writes config.yaml (resolved) and summary.json (with versions, argv,
  // wall time, and whatever the command put in summary()).
  void finish(const Config& resolved);
  double elapsed() const;

 private:
  std::string command_, dir_;
  std::vector<std::string> argv_;
  nlohmann::json summary_;
  std::chrono::steady_clock::time_point start_;
  bool created_ = false, finished_ = false;
};

}  // namespace iic::cli
