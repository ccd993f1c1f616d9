#include "physics/simulator.h"

#include <algorithm>
#include <climits>
#include <cmath>
#include <iomanip>
#include <random>
#include <sstream>

#include "io/error.h"
#include "io/heap_reuse.h"
#include "io/interrupt.h"
#include "physics/fftw_plan.h"

namespace iic {

void SimulatorOptions::validate() const {
  if (subimage < 4) throw InputError("simulate.subimage: must be >= 4");
  if (tiles_x < 1 || tiles_y < 1) throw InputError("simulate.tiles: must be >= 1 per axis");
  if (frames < 1) throw InputError("simulate.frames: must be >= 1");
  if (photons < 0 || !std::isfinite(photons)) throw InputError("simulate.photons: must be >= 0 (0 = noiseless)");
  if (read_noise < 0 || !std::isfinite(read_noise)) throw InputError("simulate.read_noise: must be >= 0");
  if (bit_depth < 0 || bit_depth > 32) throw InputError("simulate.bit_depth: must be 0 (float) or 1..32");
  // One frame (doubles) and two S x S complex buffers are held at a time:
  // they must fit in memory (and the frame's sides in an int), or the run
  // would only fail to allocate them.
  const double rows = double(tiles_y) * subimage, cols = double(tiles_x) * subimage;
  std::ostringstream what;
  what << std::setprecision(3) << "simulate.subimage x simulate.tiles: a frame of " << int64_t(cols) << " x " << int64_t(rows) << " px";
  if (rows > INT_MAX || cols > INT_MAX) throw InputError(what.str() + " is larger than an image can be");
  require_fits_in_memory(8 * rows * cols + 32 * double(subimage) * subimage, what.str());
}

int simulate_frames(const cv::Mat& object, const SimulatorOptions& opt,
                    const std::function<void(int, const cv::Mat&)>& on_frame) {
  opt.validate();
  CV_Assert(object.type() == CV_64FC1);
  const int S = opt.subimage;
  if (2 * object.rows > S || 2 * object.cols > S)
    throw InputError("simulate: the sub-image (" + std::to_string(S) + " px) must be at least twice the object (" +
                     std::to_string(object.cols) + " x " + std::to_string(object.rows) +
                     " px) so the autocorrelation's lags do not wrap");
  double omin, omax;
  cv::minMaxLoc(object, &omin, &omax);
  if (omin < 0) throw InputError("simulate: the object albedo must be >= 0");
  if (omax <= 0) throw InputError("simulate: the object albedo is all zero");

  std::mt19937_64 rng(opt.seed);
  std::uniform_real_distribution<double> phase(0.0, 2 * M_PI);
  std::normal_distribution<double> gauss(0.0, 1.0);
  FftPlan2D plan(FftPlan2D::Kind::kForwardC2C, S, S);
  ComplexBuffer field(size_t(S) * S), out(size_t(S) * S);
  const double total = cv::sum(object)[0];
  const double max_count = opt.bit_depth > 0 ? std::ldexp(1.0, opt.bit_depth) - 1 : 0;
  // |F(field)|^2 has mean sum(albedo) per pixel: scale it to `photons`
  // (or to 1000 counts when noiseless, a level that quantises finely).
  const double level = opt.photons > 0 ? opt.photons : 1000.0;
  const double scale = level / total;

  int f = 0;
  for (; f < opt.frames; ++f) {
    if (f > 0 && interrupted()) break;  // Ctrl-C: the frames so far
    cv::Mat frame(opt.tiles_y * S, opt.tiles_x * S, CV_64F);
    for (int ty = 0; ty < opt.tiles_y; ++ty)
      for (int tx = 0; tx < opt.tiles_x; ++tx) {
        for (size_t i = 0; i < field.size(); ++i) field[i][0] = field[i][1] = 0.0;
        for (int r = 0; r < object.rows; ++r)
          for (int c = 0; c < object.cols; ++c) {
            const double a = std::sqrt(object.at<double>(r, c)), p = phase(rng);
            field[size_t(r) * S + c][0] = a * std::cos(p);
            field[size_t(r) * S + c][1] = a * std::sin(p);
          }
        plan.c2c(field.data(), out.data());
        for (int r = 0; r < S; ++r) {
          double* row = frame.ptr<double>(ty * S + r) + tx * S;
          for (int c = 0; c < S; ++c) {
            const auto& z = out[size_t(r) * S + c];
            double v = (z[0] * z[0] + z[1] * z[1]) * scale;
            if (opt.photons > 0) v = v > 0 ? double(std::poisson_distribution<long>(v)(rng)) : 0.0;
            if (opt.read_noise > 0) v += opt.read_noise * gauss(rng);
            if (opt.bit_depth > 0) v = std::clamp(std::round(v), 0.0, max_count);
            row[c] = v;
          }
        }
      }
    on_frame(f, frame);
  }
  return f;
}

}  // namespace iic
