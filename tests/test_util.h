#pragma once
// Helpers shared by the tests: temporary folders, running the iic binary.
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <sys/wait.h>

#include <opencv2/core.hpp>

namespace iic::test {

struct CommandResult {
  int code;         // exit status (-1: did not exit normally)
  std::string out;  // stdout and stderr together
};

// Runs `iic ARGS` (the binary under test), stderr folded into the output.
inline CommandResult run_iic_command(const std::string& command) {
  const std::string cmd = command + " 2>&1";
  FILE* p = popen(cmd.c_str(), "r");
  std::string out;
  char buf[4096];
  while (p && fgets(buf, sizeof buf, p)) out += buf;
  const int st = p ? pclose(p) : -1;
  return {WIFEXITED(st) ? WEXITSTATUS(st) : -1, out};
}

inline CommandResult run_iic(const std::string& args) { return run_iic_command(std::string(IIC_BINARY) + " " + args); }

// The same with environment assignments before it ("A=1 B=").
inline CommandResult run_iic_env(const std::string& env, const std::string& args) {
  return run_iic_command("env " + env + " " + std::string(IIC_BINARY) + " " + args);
}

// A fresh folder under the system temp dir, removed at scope exit.
class TempDir {
 public:
  TempDir() {
    std::random_device rd;
    path_ = std::filesystem::temp_directory_path() / ("iic-test-" + std::to_string(rd()) + std::to_string(rd()));
    std::filesystem::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  std::string operator/(const std::string& name) const { return (path_ / name).string(); }
  std::string str() const { return path_.string(); }

 private:
  std::filesystem::path path_;
};

inline void write_file(const std::string& path, const std::string& text) {
  std::ofstream f(path, std::ios::binary);
  f << text;
}

inline std::string read_file(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

// n x n independent Gaussian values of standard deviation sigma.
inline cv::Mat gaussian_noise(int n, double sigma, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g(0, sigma);
  cv::Mat m(n, n, CV_64F);
  for (int r = 0; r < n; ++r)
    for (int c = 0; c < n; ++c) m.at<double>(r, c) = g(rng);
  return m;
}

// Centrosymmetric noise of per-pixel standard deviation `sigma` (as a
// symmetrized measurement carries), so its Fourier transform is real.
inline cv::Mat centrosymmetric_noise(int n, double sigma, uint64_t seed) {
  const cv::Mat g = gaussian_noise(n, sigma, seed);
  cv::Mat flipped;
  cv::flip(g, flipped, -1);
  return (g + flipped) / std::sqrt(2.0);
}

// The median of a few outcomes (the upper one of an even count).
// `a` plus centrosymmetric Gaussian noise of `fraction` times its peak.
inline cv::Mat with_noise_of_peak(const cv::Mat& a, double fraction, uint64_t seed) {
  double peak;
  cv::minMaxLoc(a, nullptr, &peak);
  return a + centrosymmetric_noise(a.rows, fraction * peak, seed);
}

inline double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

inline cv::Mat random_image(int rows, int cols, uint64_t seed, double lo = 0.0, double hi = 1.0) {
  cv::Mat m(rows, cols, CV_64F);
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(lo, hi);
  for (int r = 0; r < rows; ++r)
    for (int c = 0; c < cols; ++c) m.at<double>(r, c) = u(rng);
  return m;
}

inline double max_abs_diff(const cv::Mat& a, const cv::Mat& b) { return cv::norm(a, b, cv::NORM_INF); }

}  // namespace iic::test
