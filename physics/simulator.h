#pragma once
// Speckle simulator: camera frames of a known object. Each sub-image is one
// speckle realization: the object's field sqrt(albedo) times a random phase
// per point, propagated to the VD (an FFT), detected as |field|^2, with
// optional shot noise, read noise and quantisation.
#include <cstdint>
#include <functional>

#include <opencv2/core.hpp>

namespace iic {

struct SimulatorOptions {
  int subimage = 128;     // S: must be >= 2N for an N x N object (no aliasing of lags)
  int tiles_x = 2;        // sub-images per frame, horizontally
  int tiles_y = 2;        //   and vertically
  int frames = 8;
  double photons = 0;     // mean photons per pixel; 0: noiseless (no shot noise)
  double read_noise = 0;  // Gaussian read noise, standard deviation in counts
  int bit_depth = 16;     // quantise and clip to [0, 2^bits - 1]; 0: keep floats
  uint64_t seed = 1;
  void validate() const;  // throws InputError
  // A frame: tiles_x x tiles_y sub-images (validate() first: it checks the sides fit an int).
  cv::Size frame_size() const { return {tiles_x * subimage, tiles_y * subimage}; }
};

// Calls `on_frame(frame_index, frame)` for each frame (CV_64FC1,
// tiles_y*S x tiles_x*S) as it is made, so frames can be streamed to disk or
// straight into the front end. `object`: the intensity albedo on the
// reconstruction grid (N x N, non-negative). Returns how many frames were
// made: opt.frames, or fewer after a Ctrl-C (io/interrupt.h; at least one).
int simulate_frames(const cv::Mat& object, const SimulatorOptions& opt,
                    const std::function<void(int, const cv::Mat&)>& on_frame);

}  // namespace iic
