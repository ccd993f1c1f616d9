#pragma once
// The speckle front end (paper Sec. 3, Fig. 5): camera frames -> S x S
// sub-images -> ensemble statistics -> estimates of the hidden object's
// autocorrelation and power spectrum.
#include <functional>
#include <memory>
#include <optional>
#include <string>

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

// What add_frames reads: each frame's size first, then its rows, top to
// bottom, band after band, from one thread.
struct FrameRows {
  // Frame i's size (columns x rows), before any of its rows are read.
  std::function<cv::Size(size_t i)> size;
  // Rows [row0, row0 + rows) of frame i, one channel of a type add_frame
  // takes: read into `buffer` (the front end keeps one per band of its
  // ring and passes it back for reuse) or a view of memory that outlives
  // the run.
  std::function<cv::Mat(size_t i, int row0, int rows, cv::Mat& buffer)> read;
  std::function<std::string(size_t i)> name;  // for error messages
};

// Throws InputError naming `what` where a frame of this size is smaller than
// one S x S sub-image or differs from the dark frame's. Callers check the
// first frame with it before making the FrontEnd, whose constructor plans
// the S x S transform (minutes for a large S with a patient plan), so that
// a wrong S or dark frame fails at once; add_frame(s) check every frame.
void require_frame_fits(const FrontEndOptions& opt, cv::Size frame, const std::string& what);

class FrameSource;
// The frames of `src` (io/image_io.h) as add_frames reads them, band by
// band, each band checked for NaN and Inf (InputError naming the frame and
// the pixel). `src` must outlive the result.
FrameRows frame_rows(const FrameSource& src);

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
  // Frames 0..count-1, handed over by bands of S rows (one row of tiles):
  // the calling thread reads band b + 1 (or the next frame's first) into a
  // small ring of band buffers while worker threads transform the tiles of
  // the bands already read, so reading overlaps the transforms from the
  // first band on, memory stays at a few bands whatever the frame size and
  // count, and rows below the last whole row of tiles are never read. The
  // workers take the pairs of tiles as they come free, without waiting for
  // each other between frames; the sums do not depend on which worker took
  // which (for a given thread count). Same result as calling add_frame on
  // each frame in turn, bit for bit; an exception from
  // the reader propagates. A Ctrl-C (io/interrupt.h) stops the reading at
  // the next frame: the sums then hold the frames before it (at least the
  // first), and finish() gives their estimate (FrontEndResult::frames says
  // how many).
  void add_frames(size_t count, const FrameRows& frames);
  FrontEndResult finish() const;
  long subimages() const;

 private:
  struct Impl;
  struct Layout;
  // Checks a frame's size against the first's and the dark frame's, counts
  // the frame, and returns where its tiles are.
  Layout layout(cv::Size frame, const std::string& what);
  std::unique_ptr<Impl> impl_;
};

}  // namespace iic
