#pragma once
// Reading an object out of its autocorrelation without phase retrieval when
// it carries a glint (a point reflector): the cross term glint x object is a
// copy of the object, O(y) = A(y - g) / a_g, sitting directly in the
// autocorrelation (holography with a reference; the paper's Fig. 6).
#include <optional>

#include <opencv2/core.hpp>

namespace iic {

struct GlintReadout {
  cv::Mat image;       // N x N: A(y - g) over the object grid; lags |y - g| < N/2 (both axes) zeroed
  cv::Point glint;     // g (column, row) on the object grid
  bool detected = false;  // true: g was found from the autocorrelation
};

// `autocorr`: centred (2N-1) x (2N-1). With `glint` given (column, row on the
// N x N object grid), reads the copy there; otherwise finds the g whose
// readout window holds the most energy outside the central half
// (where the object's own autocorrelation dominates).
GlintReadout glint_readout(const cv::Mat& autocorr, std::optional<cv::Point> glint = std::nullopt);

}  // namespace iic
