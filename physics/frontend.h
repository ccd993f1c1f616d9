#pragma once
// The speckle front end (paper Sec. 3, Fig. 5): camera frames -> S x S
// sub-images -> ensemble statistics -> estimates of the hidden object's
// autocorrelation and power spectrum.
#include <functional>
#include <memory>
#include <optional>

#include <opencv2/core.hpp>

namespace iic {

struct FrontEndOptions {
  int subimage = 449;          // S; non-overlapping S x S tiles, leftover border dropped
  std::optional<cv::Mat> dark; // subtracted from every frame (same size as the frames)
  int threads = 0;             // 0: all cores
  // FFTW planning for the S x S transform: "patient" (the default: measured
  // once per machine and size, then read from the wisdom file; 449 is prime
  // and the measured plan is ~1.5x faster) or "estimate" (no file, no wait).
  std::string fft_plan = "patient";
};

struct FrontEndResult {
  // mean_k |F(I_k)|^2 - |F(mean_k I_k)|^2 / S^2, centred (zero lag at (S/2, S/2)).
  cv::Mat autocorr;
  // Circular autocovariance of the sub-images, mean_k(I_k * I_k) - (mean I)*(mean I)
  // (the inverse transform of the above), centred.
  cv::Mat power_spectrum;
  long frames = 0;
  long subimages = 0;
  int tiles_x = 0, tiles_y = 0;  // per frame
};

// Streaming accumulator: frames are added one at a time, accumulated in
// double precision; memory stays O(S^2) whatever the number of frames.
class FrontEnd {
 public:
  explicit FrontEnd(FrontEndOptions opt);
  ~FrontEnd();
  FrontEnd(const FrontEnd&) = delete;
  FrontEnd& operator=(const FrontEnd&) = delete;

  // `frame`: one channel of CV_8U, CV_16U, CV_16S, CV_32F or CV_64F (a view
  // is fine: the frame is read tile by tile and converted to double there).
  // The first frame fixes the size; a later frame of another size, or one
  // smaller than one sub-image, throws InputError naming `what`.
  void add_frame(const cv::Mat& frame, const std::string& what = "frame");
  // Reads frame i into (or as a view of) the buffer it is given, and returns it.
  using FrameReader = std::function<cv::Mat(size_t i, cv::Mat& buffer)>;
  // Frames 0..count-1 from `read`, in order, each named by `name`: the
  // calling thread reads (decodes) frame i + 1 into one of two buffers
  // while worker threads transform frame i, so reading overlaps the
  // transforms, and the workers do not wait for each other between
  // frames. Same result as calling add_frame on each in turn, bit for bit;
  // an exception from `read` propagates.
  void add_frames(size_t count, const FrameReader& read, const std::function<std::string(size_t)>& name);
  FrontEndResult finish() const;
  long subimages() const;

 private:
  struct Impl;
  struct Prepared;
  // Checks a frame against the first (size, type, dark frame) and counts it.
  Prepared prepare(const cv::Mat& frame, const std::string& what);
  void transform_share(int worker, const Prepared& frame);
  std::unique_ptr<Impl> impl_;
};

}  // namespace iic
